/*
 * tests/test_preprocess.py's host driver for preprocess.c.
 *
 * stdin: n_cases, then per case "window step n x0 x1 ...";
 * stdout: per case one line "OK y0 y1 ..." or "INVALID".
 */
#include <stdio.h>
#include <stdint.h>
#include "preprocess.h"

int main(void)
{
    unsigned long n_cases, c;
    if (scanf("%lu", &n_cases) != 1) {
        return 2;
    }
    for (c = 0; c < n_cases; ++c) {
        unsigned long window, step, n, i;
        fc_pre_t pre;
        bool ok;
        if (scanf("%lu %lu %lu", &window, &step, &n) != 3) {
            return 2;
        }
        ok = fc_pre_init(&pre, (uint8_t)window, (uint16_t)step);
        printf(ok ? "OK" : "INVALID");
        for (i = 0; i < n; ++i) {
            unsigned long v;
            uint32_t out = 0u;
            if (scanf("%lu", &v) != 1) {
                return 2;
            }
            if (fc_pre_push(&pre, (uint32_t)v, &out)) {
                printf(" %lu", (unsigned long)out);
            }
        }
        printf("\n");
    }
    return 0;
}
