/*
 * The AVR driver of svm.c (tests/cbuild.py svm_classify_avr), run in simavr on
 * the model header model.h and the points.h the test writes: per point "R",
 * the class index and the pair sums, as hex (the sums' float bit patterns).
 */
#include <stdint.h>
#include <string.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include "svm.h"
#include "model.h"
#include "points.h"
#include "avr_uart_print.h"

static fc_svm_acc_t sums[FC_MODEL_N_PAIRS];

int main(void)
{
    uint16_t i;
    uint8_t f;
    uint8_t p;

    UBRR0 = 0u;
    UCSR0B = (uint8_t)(1u << TXEN0);
    for (i = 0u; i < N_POINTS; ++i) {
        float x[FC_MODEL_N_FEATURES];
        uint8_t c;
        for (f = 0u; f < FC_MODEL_N_FEATURES; ++f) {
            uint32_t b = pgm_read_dword(&points[i][f]);
            memcpy(&x[f], &b, sizeof b);
        }
        c = fc_svm_classify(FC_MODEL, x, sums);
        put('R');
        put_hex32(c);
        for (p = 0u; p < FC_MODEL_N_PAIRS; ++p) {
            uint32_t b;
            memcpy(&b, &sums[p], sizeof b);
            put(' ');
            put_hex32(b);
        }
        put('\n');
    }
    finish();
    return 0;
}
