/*
 * tests/test_features_c.py's AVR driver for features.c, run in simavr: for
 * each input set of points.h (written by the test), "R" and the features of
 * every definition in FEATURE_SETS order as float bit patterns.
 */
#include <stdint.h>
#include <string.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
#include "fc_features.h"
#include "feature_functions.h"
#include "points.h"
#include "avr_uart_print.h"

int main(void)
{
    uint16_t i;
    uint8_t d;
    uint8_t k;

    UBRR0 = 0u;
    UCSR0B = (uint8_t)(1u << TXEN0);
    for (i = 0u; i < N_POINTS; ++i) {
        float x[4];
        float o[FC_FEATURES_MAX];
        for (k = 0u; k < 4u; ++k) {
            uint32_t b = pgm_read_dword(&points[i][k]);
            memcpy(&x[k], &b, sizeof b);
        }
        put('R');
        for (d = 0u; d < N_DEFINITIONS; ++d) {
            uint8_t n = fns[d](x, o);
            for (k = 0u; k < n; ++k) {
                uint32_t b;
                memcpy(&b, &o[k], sizeof b);
                put(' ');
                put_hex32(b);
            }
        }
        put('\n');
    }
    finish();
    return 0;
}
