/* The exported model-free law's step called in a loop: its cost per call, for `mfsmc bench`.
 *
 * The law is ModelFreeSMC(2, lam=20, eta=0.1) exported by mfsmc.export_c as
 * mfsmc_controller.{h,c}; the measurements change at every call, so that s
 * changes sign and nothing is folded away.
 *
 * Build: gcc -O2 -I DIR exported_step.c DIR/mfsmc_controller.c -lm
 * Run:   ./exported_step [repeats] [calls]   prints the best ns per call and the sum of the inputs of a run.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "mfsmc_controller.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv)
{
    const long calls = argc > 2 ? atol(argv[2]) : 10000000;
    int repeats = argc > 1 ? atoi(argv[1]) : 5;
    double best = 1e300, checksum = 0.0;
    int r;
    for (r = 0; r < repeats; r++) {
        mfsmc_controller_t c;
        double meas[3] = {0.0, 0.0, 0.0}, ref[3] = {0.0, 0.0, 0.0}, u[1], sum = 0.0, start;
        long k;
        mfsmc_controller_init(&c);
        start = now();
        for (k = 0; k < calls; k++) {
            meas[0] = 1e-4 * (double)(k % 2000 - 1000);
            meas[2] = -0.5 * meas[0];
            mfsmc_controller_step(&c, meas, ref, u);
            sum += u[0];
        }
        start = now() - start;
        if (start < best) {
            best = start;
        }
        checksum = sum;
    }
    printf("%.3f %.17g\n", best / calls * 1e9, checksum);
    return 0;
}
