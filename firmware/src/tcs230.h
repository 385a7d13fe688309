/* TCS230 colour-to-frequency converter: output scaling (S0/S1), photodiode
 * filter (S2/S3), output enable (OE, active low) and the module's LEDs. */
#ifndef FW_TCS230_H
#define FW_TCS230_H

#include <stdbool.h>
#include <stdint.h>

/* Filters in the order a set reads them (docs/protocol.md). */
typedef enum {
    TCS230_RED = 0,
    TCS230_GREEN = 1,
    TCS230_BLUE = 2,
    TCS230_CLEAR = 3
} tcs230_filter_t;

/* Output scaling: the S0 (high bit) and S1 (low bit) levels. The protocol's
 * SETTINGS scaling codes are the same (main.c checks it). */
#define TCS230_SCALING_OFF 0u /* power-down */
#define TCS230_SCALING_2 1u   /* 2 % */
#define TCS230_SCALING_20 2u  /* 20 % */
#define TCS230_SCALING_100 3u /* 100 % */

void tcs230_init(void);
void tcs230_set_scaling(uint8_t scaling);
void tcs230_select(tcs230_filter_t filter);
void tcs230_output_enable(bool on);
void tcs230_leds(bool on);

#endif /* FW_TCS230_H */
