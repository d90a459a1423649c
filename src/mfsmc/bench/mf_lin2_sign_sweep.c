/* The batched mf-lin2-sign sweep as plain C: the yardstick of `mfsmc bench --sweep`.
 *
 * The work of mfsmc's batched loop (src/mfsmc/simulation/_batch.py) for the
 * benchmark's cells, written the way one writes it in C for speed: cells with
 * λ spaced geometrically over [2, 200], η = K = 0.1, k_s = 0, b̄ = 1, plant
 * 2ẍ + 0.8ẋ + 2x = u with m, c, k and b = 1/m read per cell (f = −(c·ẋ + k·x)/m),
 * x_d = sin(πt/2), Ts = 1e-4 s, RK4 with the input held, the divergence bound
 * 1e10, and every metric streamed per cell and per sample: samples recorded,
 * per derivative order max |x̃| before settling (1 s) and Σx̃², Σ|x̃|, min x̃,
 * max x̃ after it, then max |u|, Σ|Δu| and the samples where s·ṡ ≤ −η|s| or
 * |s| ≤ 2·K·Ts. Blocks of 64 cells stored structure-of-arrays, the cell loops
 * innermost and marked for vectorisation (one for the sample, the law and the
 * metrics, one for the RK4 step: gcc vectorises the two apart better than
 * fused), blocks spread over threads.
 *
 * mfsmc's loop takes max |x̃| before settling from the running extrema at the
 * settling sample, which then restart: four columns streamed a sample, not five.
 * Written that way here, the loop ran 10-25 % slower under gcc 12 (either build);
 * the yardstick keeps the faster form, which gives the same numbers.
 *
 * Build: gcc -O3 -march=native -fopenmp-simd -pthread -ffp-contract=off -o sweep mf_lin2_sign_sweep.c -lm
 *        (mfsmc's arithmetic; `mfsmc bench --sweep` also builds it with -ffp-contract=fast)
 * Run:   ./sweep CELLS STEPS THREADS REPEATS
 * Prints the best wall time in seconds, then max |x̃| after settling and Σ|Δu| of
 * cell CELLS/2, a check that this loop and mfsmc's agree.
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define BLOCK 64
#define ORDERS 3               /* x̃, x̃', x̃'' */
#define NCOL (1 + 5 * ORDERS + 3)

typedef struct {
    int cells, samples, k_settle, first, stride;
    double ts;
    const double *ref, *lam; /* ref: samples × 3 */
    double *out;             /* cells × NCOL */
} Job;

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

#define DRIFT(x0, x1, j) (-(PC[j] * (x1) + PK[j] * (x0)) / PM[j])
#define MAX(a, b) ((a) > (b) ? (a) : (b))
#define MIN(a, b) ((a) < (b) ? (a) : (b))

static void block(const Job *job, int blk) {
    double X0[BLOCK], X1[BLOCK], U[BLOCK], L[BLOCK], KG[BLOCK], ETA[BLOCK], IB[BLOCK], BB[BLOCK], BAND[BLOCK];
    double PM[BLOCK], PC[BLOCK], PK[BLOCK], M[NCOL][BLOCK], F0[BLOCK];
    const int c0 = blk * BLOCK;
    const double ts = job->ts, h = ts, bound = 1e10;
    for (int j = 0; j < BLOCK; j++) {
        int c = MIN(c0 + j, job->cells - 1);
        X0[j] = job->ref[0]; X1[j] = job->ref[1]; U[j] = 0.0;
        L[j] = job->lam[c]; KG[j] = 0.1; ETA[j] = 0.1; IB[j] = 1.0; BB[j] = 1.0 / 2.0; BAND[j] = 2.0 * 0.1 * ts;
        PM[j] = 2.0; PC[j] = 0.8; PK[j] = 2.0;
        for (int i = 0; i < NCOL; i++) M[i][j] = 0.0;
        for (int i = 0; i < ORDERS; i++) { M[1 + 5 * i + 3][j] = INFINITY; M[1 + 5 * i + 4][j] = -INFINITY; }
    }
    for (int k = 0; k < job->samples; k++) {
        const double *r = job->ref + 3 * k;
        const int after = k >= job->k_settle;
        int alive = 0;
#pragma omp simd reduction(+ : alive)
        for (int j = 0; j < BLOCK; j++) {
            double x0 = X0[j], x1 = X1[j], up = U[j], b = BB[j];
            double f0 = DRIFT(x0, x1, j);
            double m2 = f0 + b * up;
            double s = (x1 - r[1]) + L[j] * (x0 - r[0]);
            double sd = (m2 - r[2]) + L[j] * (x1 - r[1]);
            double w = KG[j] * (s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0));
            double u = up - (sd + 0.0 * s + w) * IB[j];
            double hd = f0 + b * u;
            int ok = (fabs(hd) <= bound) & (fabs(u) <= bound) & (fabs(x0) <= bound) & (fabs(x1) <= bound);
            int live = (M[0][j] == k) & ok, rec = live & after;
            alive += live;
            M[0][j] += live ? 1.0 : 0.0;
            double e[ORDERS] = {x0 - r[0], x1 - r[1], hd - r[2]};
            for (int i = 0; i < ORDERS; i++) {
                double a = fabs(e[i]);
                int c = 1 + 5 * i;
                M[c][j] = MAX(M[c][j], (live & !after) ? a : 0.0);
                M[c + 1][j] += rec ? e[i] * e[i] : 0.0;
                M[c + 2][j] += rec ? a : 0.0;
                M[c + 3][j] = MIN(M[c + 3][j], rec ? e[i] : INFINITY);
                M[c + 4][j] = MAX(M[c + 4][j], rec ? e[i] : -INFINITY);
            }
            double st = e[1] + L[j] * e[0], sdt = e[2] + L[j] * e[1]; /* the true s and ṡ */
            M[NCOL - 3][j] = MAX(M[NCOL - 3][j], live ? fabs(u) : 0.0);
            M[NCOL - 2][j] += (live & (k > 0)) ? fabs(u - up) : 0.0;
            int held = (fabs(st) <= BAND[j]) | (st * sdt <= -ETA[j] * fabs(st));
            M[NCOL - 1][j] += (live & held) ? 1.0 : 0.0;
            U[j] = u; F0[j] = f0;
        }
#pragma omp simd
        for (int j = 0; j < BLOCK; j++) {
            double x0 = X0[j], x1 = X1[j], b = BB[j], u = U[j], f0 = F0[j];
            double bu = b * u;
            double k10 = x1, k11 = f0 + bu;
            double t0 = x0 + 0.5 * h * k10, t1 = x1 + 0.5 * h * k11;
            double k20 = t1, k21 = DRIFT(t0, t1, j) + bu;
            t0 = x0 + 0.5 * h * k20; t1 = x1 + 0.5 * h * k21;
            double k30 = t1, k31 = DRIFT(t0, t1, j) + bu;
            t0 = x0 + h * k30; t1 = x1 + h * k31;
            double k40 = t1, k41 = DRIFT(t0, t1, j) + bu;
            X0[j] = x0 + h / 6.0 * (k10 + 2.0 * k20 + 2.0 * k30 + k40);
            X1[j] = x1 + h / 6.0 * (k11 + 2.0 * k21 + 2.0 * k31 + k41);
        }
        if (alive == 0) break;
    }
    for (int j = 0; j < BLOCK && c0 + j < job->cells; j++)
        for (int i = 0; i < NCOL; i++) job->out[(c0 + j) * NCOL + i] = M[i][j];
}

static void *worker(void *arg) {
    const Job *job = arg;
    int blocks = (job->cells + BLOCK - 1) / BLOCK;
    for (int blk = job->first; blk < blocks; blk += job->stride) block(job, blk);
    return NULL;
}

int main(int argc, char **argv) {
    if (argc < 5) { fprintf(stderr, "usage: %s CELLS STEPS THREADS REPEATS\n", argv[0]); return 2; }
    int cells = atoi(argv[1]), steps = atoi(argv[2]), threads = atoi(argv[3]), repeats = atoi(argv[4]);
    int samples = steps + 1;
    double ts = 1e-4, w = M_PI / 2.0, best = 1e30;
    double *ref = malloc(sizeof(double) * 3 * samples), *lam = malloc(sizeof(double) * cells);
    double *out = malloc(sizeof(double) * cells * NCOL);
    pthread_t *tid = malloc(sizeof(pthread_t) * threads);
    Job *jobs = malloc(sizeof(Job) * threads);
    if (!ref || !lam || !out || !tid || !jobs) { fprintf(stderr, "out of memory\n"); return 1; }
    for (int c = 0; c < cells; c++) lam[c] = cells > 1 ? 2.0 * pow(100.0, c / (cells - 1.0)) : 2.0;
    for (int r = 0; r < repeats; r++) {
        double t0 = now();
        for (int k = 0; k < samples; k++) {
            double t = k * ts, sn = sin(w * t), cs = cos(w * t);
            ref[3 * k] = sn; ref[3 * k + 1] = w * cs; ref[3 * k + 2] = -w * w * sn;
        }
        for (int i = 0; i < threads; i++) {
            jobs[i] = (Job){cells, samples, (int)lround(1.0 / ts), i, threads, ts, ref, lam, out};
            pthread_create(&tid[i], NULL, worker, &jobs[i]);
        }
        for (int i = 0; i < threads; i++) pthread_join(tid[i], NULL);
        double dt = now() - t0;
        if (dt < best) best = dt;
    }
    const double *row = out + (cells / 2) * NCOL;
    printf("%.6f %.17g %.17g\n", best, MAX(-row[1 + 3], row[1 + 4]), row[NCOL - 2]);
    return 0;
}
