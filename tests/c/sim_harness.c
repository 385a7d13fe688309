/*
 * tests/test_firmware.py's simavr harness: the firmware ELF on a simulated
 * ATmega328P at 16 MHz, its UART driven by a script in simulated time.
 *
 * Why this is not hil/harness.c: the tests here assert *when* things happen in
 * simulated time (HELLO within 10 ms of reset, a PING sent at 80 ms answered
 * with a board time >= 80 ms, a command at 130 ms refused BUSY because START
 * came at 120 ms, 195-201 RAW sets between START at 120 ms and STOP at
 * 2130 ms), so bytes must enter the UART at given simulated milliseconds and
 * every byte out must carry its simulated time. hil/harness.c talks to a host
 * over a pseudo-terminal while simulating as fast as it can: when a host byte
 * arrives in simulated time depends on wall-clock scheduling, and what it sends
 * is not time-stamped. Its sensor model is richer (a timeline file, S0/S1
 * scaling, OE, a random phase on every pin change; a one-sample timeline gives
 * this file's constant frequencies), but its I/O cannot be scripted. To share
 * one file, hil/harness.c would need a scripted mode in place of the pty:
 * "--uart-script FILE" (lines "T_MS HEX..": bytes injected at T_MS of
 * simulated time) and "--uart-log FILE" (one "T_US HEX" line per byte sent).
 *
 * Usage: harness ELF MS [8 frequencies]: run MS simulated milliseconds; stdin
 * lines "T_MS HEX.." are bytes sent to USART0 at T_MS; stdout "T_US HEX" per
 * byte the board sends. With the frequencies (Hz: red, green, blue, clear with
 * the LEDs on, then the same with them off), a square wave of the frequency the
 * pins S2/S3 (PD6/PD7) and the LED enable (PD4) select drives TCS230 OUT (PD5,
 * T1). Sleeping is skipped, so the simulation runs faster than real time.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
#include <string.h>
#include "sim_avr.h"
#include "sim_elf.h"
#include "avr_uart.h"
#include "avr_ioport.h"
#include "sim_cycle_timers.h"

static avr_t *avr;
static double freq_hz[8];
static avr_irq_t *out_pin;
static uint32_t out_level;

#define PORTD_DATA 0x2Bu /* PORTD's data-space address */

/* The output's phase (periods) is integrated at the frequency the pins select,
 * re-read at least every 5 us (a filter or LED change shows within 5 us: the
 * TCS230 itself follows within one period of the new frequency). */
static avr_cycle_count_t toggle(avr_t *a, avr_cycle_count_t when, void *param)
{
    static double phase;
    static avr_cycle_count_t last;
    const uint8_t portd = a->data[PORTD_DATA];
    /* S2 S3: L L red, H H green, L H blue, H L clear. */
    static const int filter[4] = {0, 2, 3, 1}; /* index s2 * 2 + s3 */
    const int s2 = (portd >> 6) & 1, s3 = (portd >> 7) & 1, led = (portd >> 4) & 1;
    const double f = freq_hz[filter[s2 * 2 + s3] + (led ? 0 : 4)];
    const double cps = (double)a->frequency;
    uint32_t level;
    double step;

    (void)param;
    if (last != 0) {
        phase += f * (double)(when - last) / cps;
    }
    last = when;
    level = (phase - floor(phase)) < 0.5 ? 1u : 0u; /* rising edge at each whole period */
    if (level != out_level) {
        out_level = level;
        avr_raise_irq(out_pin, out_level);
    }
    step = f > 0.0 ? ceil((0.5 - fmod(phase, 0.5)) / f * cps) : 80.0;
    if (step < 1.0) {
        step = 1.0;
    }
    if (step > 80.0) {
        step = 80.0;
    }
    return when + (avr_cycle_count_t)step;
}
/* simavr's UART input FIFO is small: bytes wait here while it signals XOFF. */
static uint8_t queue[65536];
static unsigned q_head, q_tail;
static int xoff;

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    xoff = 0;
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    (void)param;
    xoff = 1;
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    (void)a;
    (void)how_long; /* skip idle time: faster than real time */
}

static void on_tx(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    printf("%llu %02x\n", (unsigned long long)(avr->cycle / 16u), (unsigned)(value & 0xFFu));
}

int main(int argc, char **argv)
{
    static struct { unsigned long long at; uint8_t b[512]; int n; } ev[64];
    elf_firmware_t fw;
    uint32_t flags = 0;
    avr_irq_t *in;
    unsigned long long end;
    char line[2048];
    int nev = 0, e = 0;

    memset(&fw, 0, sizeof fw);
    if (argc < 3 || elf_read_firmware(argv[1], &fw) != 0) return 2;
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) return 2;
    avr_init(avr);
    avr->frequency = 16000000;
    avr_load_firmware(avr, &fw);
    avr->sleep = no_sleep;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~AVR_UART_FLAG_STDIO;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_tx, NULL);
    in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    while (nev < 64 && fgets(line, sizeof line, stdin)) {
        char *p = line;
        unsigned v;
        ev[nev].at = strtoull(p, &p, 10) * 16000ull;
        ev[nev].n = 0;
        while (ev[nev].n < 512 && sscanf(p, " %2x", &v) == 1) {
            ev[nev].b[ev[nev].n++] = (uint8_t)v;
            p += 3;
        }
        ++nev;
    }
    end = strtoull(argv[2], NULL, 10) * 16000ull;
    if (argc >= 11) {
        int k;
        for (k = 0; k < 8; ++k) freq_hz[k] = strtod(argv[3 + k], NULL);
        out_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 5);
        avr_cycle_timer_register(avr, 100, toggle, NULL);
    }
    while (avr->cycle < end) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "simavr state %d at cycle %llu\n", state,
                    (unsigned long long)avr->cycle);
            return 3;
        }
        while (e < nev && avr->cycle >= ev[e].at) {
            int i;
            for (i = 0; i < ev[e].n; ++i) queue[(q_tail++) & 0xFFFFu] = ev[e].b[i];
            ++e;
        }
        while (!xoff && q_head != q_tail) {
            avr_raise_irq(in, queue[(q_head++) & 0xFFFFu]);
        }
    }
    return 0;
}
