/* Replays recorded samples through an exported law and prints each sample's status and inputs as the bits of their
   floating-point values (hex), then the ticks the steps took: the same file for the host and for an emulated core.
   Built with the law exported under the name "law" (law.h, law.c) and replay_data.h (REPLAY_STEPS samples of MEAS
   and REF). */
#include <math.h> /* NAN and INFINITY in the samples: macros, no libm */
#include <stdint.h>
#include <string.h>

#include "law.h"
#define LAW_T law_t
#define LAW_INIT law_init
#define LAW_STEP law_step
#define LAW_REAL law_real_t
#include "replay_data.h"

#ifdef REPLAY_HOST
#include <stdio.h>
static void emu_write(const char *text) { fputs(text, stdout); }
static uint32_t ticks(void) { return 0u; }
#define TICK_INSTRUCTIONS 0
#else
void emu_write(const char *text);
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static uint32_t ticks(void) { return SYST_CVR; } /* SysTick counts down, 24 bits */
#endif

static char line[256];

static char *hex(char *at, uint32_t v, int digits)
{
    static const char digit[] = "0123456789abcdef";
    int i;
    for (i = digits - 1; i >= 0; i--) {
        at[i] = digit[v & 0xFu];
        v >>= 4;
    }
    return at + digits;
}

static char *bits(char *at, LAW_REAL v)
{
    if (sizeof(LAW_REAL) == 4) {
        uint32_t w;
        memcpy(&w, &v, 4);
        return hex(at, w, 8);
    } else {
        uint32_t w[2];
        memcpy(w, &v, 8);
        return hex(hex(at, w[1], 8), w[0], 8); /* little-endian: the high word last in memory */
    }
}

/* A call of the same shape as the step's that does nothing: what the timed loop costs without the law. */
__attribute__((noinline)) static int idle(LAW_T *c, const LAW_REAL *meas, const LAW_REAL *ref, LAW_REAL *u)
{
    __asm__ volatile("" : : "r"(c), "r"(meas), "r"(ref), "r"(u) : "memory");
    return 0;
}

static uint32_t timed(int law)
{
    LAW_T c;
    LAW_REAL u[LAW_CHANNELS];
    uint32_t start, end;
    int k;
    LAW_INIT(&c);
    start = ticks();
    for (k = 0; k < REPLAY_STEPS; k++) {
        if (law) {
            LAW_STEP(&c, MEAS[k], REF[k], u);
        } else {
            idle(&c, MEAS[k], REF[k], u);
        }
    }
    end = ticks();
    return (start - end) & 0xFFFFFFu;
}

#ifndef REPLAY_HOST
static uint32_t calibration(void) /* 2 x 20000 instructions (subs, bne), in ticks: the tick's size in instructions */
{
    uint32_t start, end, n = 20000u;
    start = ticks();
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
    end = ticks();
    return (start - end) & 0xFFFFFFu;
}
#endif

int main(void)
{
    LAW_T c;
    LAW_REAL u[LAW_CHANNELS];
    int k, i;
#ifndef REPLAY_HOST
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enabled, the processor's clock, no interrupt */
#endif
    LAW_INIT(&c);
    for (k = 0; k < REPLAY_STEPS; k++) {
        char *at = line;
        int status = LAW_STEP(&c, MEAS[k], REF[k], u);
        *at++ = (char)('0' + status);
        for (i = 0; i < LAW_CHANNELS; i++) {
            *at++ = ' ';
            at = bits(at, u[i]);
        }
        *at++ = '\n';
        *at = '\0';
        emu_write(line);
    }
    {
        char *at = line;
        memcpy(at, "ticks ", 6);
        at = hex(at + 6, timed(1), 8);
        *at++ = ' ';
        at = hex(at, timed(0), 8);
        *at++ = ' ';
#ifdef REPLAY_HOST
        at = hex(at, 0u, 8);
#else
        at = hex(at, calibration(), 8);
#endif
        *at++ = '\n';
        *at = '\0';
        emu_write(line);
    }
    return 0;
}
