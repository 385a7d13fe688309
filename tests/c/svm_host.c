/*
 * The host driver of svm.c (tests/cbuild.py svm_classify_host) on the model
 * header model.h the test writes.
 *
 * stdin: n, then n lines of FC_MODEL_N_FEATURES float bit patterns (hex);
 * stdout: per point the class index and the pair sums (C99 hex floats).
 */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include "svm.h"
#include "model.h"

int main(void)
{
    unsigned long n, i;
    unsigned f, p;
    fc_svm_acc_t sums[FC_MODEL_N_PAIRS];

    if (scanf("%lu", &n) != 1) {
        return 2;
    }
    for (i = 0; i < n; ++i) {
        float x[FC_MODEL_N_FEATURES];
        for (f = 0; f < FC_MODEL_N_FEATURES; ++f) {
            unsigned long bits;
            uint32_t b;
            if (scanf("%lx", &bits) != 1) {
                return 2;
            }
            b = (uint32_t)bits;
            memcpy(&x[f], &b, sizeof b);
        }
        printf("%u", (unsigned)fc_svm_classify(FC_MODEL, x, sums));
        for (p = 0; p < FC_MODEL_N_PAIRS; ++p) {
            printf(" %a", (double)sums[p]);
        }
        printf("\n");
    }
    return 0;
}
