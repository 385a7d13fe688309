/*
 * Frequency counting in hardware (the FreqCount library's method): Timer1 is
 * clocked by the TCS230's output on T1 (PD5, rising edges) and counts freely;
 * Timer2 in CTC mode interrupts every 125 us and its ISR runs the slot
 * schedule of docs/protocol.md "Timing of a set":
 *
 *   a set is 4 slots of 2.5 ms (20 ticks): red, green, blue, clear.
 *   tick 0 of a slot     select the filter (alternate: LEDs on)
 *   tick 2 (250 us)      snapshot TCNT1: the gate opens
 *   tick 2 + gate/125    snapshot TCNT1: count = difference (16-bit, wrap-safe)
 *   alternate LED mode:  tick 10 LEDs off, tick 12 dark gate opens, closes
 *                        gate/125 ticks later; value = lit - dark, clamped at 0
 *
 * TCNT1 is read first thing in the ISR, so both snapshots of a gate carry the
 * same interrupt latency. A completed set is handed to the main loop through a
 * double buffer and a flag; nothing is computed in the ISR beyond the
 * subtraction.
 */
#ifndef FW_FREQ_H
#define FW_FREQ_H

#include <stdbool.h>
#include <stdint.h>

/* Timer2: 16 MHz / 8 = 2 MHz; compare at 249 -> 250 counts = 125 us. */
#define FREQ_TIMER2_TOP 249u
#define FREQ_TIMER2_COUNTS_PER_US 2u
#define FREQ_TICK_US 125u
#define FREQ_SLOT_TICKS 20u  /* 2.5 ms */
#define FREQ_SETTLE_TICKS 2u /* 250 us after a filter (or LED) change */
#define FREQ_HALF_TICKS 10u  /* 1.25 ms: lit and dark halves in alternate mode */
#define FREQ_CHANNELS 4u

typedef struct {
    uint16_t count[FREQ_CHANNELS]; /* edges per gate: red, green, blue, clear */
    uint32_t end_ticks;            /* clock tick at which the clear gate closed */
} freq_set_t;

/* Timer2 running (board time ticks from here on), schedule stopped. */
void freq_init(void);
/* Start the schedule at a set's first slot with these settings (gate_us a
 * multiple of 125 that fits its slot or half slot, checked by the caller;
 * led_mode a PROTO_LED_* mode of protocol_table.h). */
void freq_start(uint16_t gate_us, uint8_t led_mode);
void freq_stop(void);
/* The newest completed set, if one came since the last call. */
bool freq_take_set(freq_set_t *set);
/* Sets completed while the main loop still had the previous one (lost). */
uint16_t freq_sets_overrun(void);

#endif /* FW_FREQ_H */
