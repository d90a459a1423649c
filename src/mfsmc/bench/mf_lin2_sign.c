/* The mf-lin2-sign case as a plain C loop: the speed yardstick of `mfsmc bench`.
 *
 * Plant 2ẍ + 0.8ẋ + 2x = u (b = 1/m = 0.5), model-free sign law with λ = 20,
 * η = K = 0.1, k_s = 0, b̄ = 1, x_d = sin(πt/2), Ts = 1e-4 s, 300,000 steps,
 * RK4 with the input held, every signal recorded: the algorithm of
 * mfsmc.simulate (docs/method.md §2), written the way one writes it in C.
 *
 * The plant's m, c and k are literals, which the compiler folds (the division by
 * m = 2 becomes a multiplication). Built with -DPARAMETERS_AT_RUN_TIME they are
 * read from the command line instead, as mfsmc's loop reads them from the plant's
 * parameter array: one compiled loop for every m, c and k.
 *
 * Build: gcc -O2 -o mf_lin2_sign mf_lin2_sign.c -lm
 * Run:   ./mf_lin2_sign [repeats] [fresh|reuse] [m c k]   prints the best ns per step and x(t_final).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#ifdef PARAMETERS_AT_RUN_TIME
static double PM = 2.0, PC = 0.8, PK = 2.0; /* m, c, k: set from the command line */
#else
#define PM 2.0
#define PC 0.8
#define PK 2.0
#endif

static double drift(double t, const double *x) { (void)t; return -(PC * x[1] + PK * x[0]) / PM; }

static double sgn(double y) { return y > 0.0 ? 1.0 : (y < 0.0 ? -1.0 : 0.0); }

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double run(long samples, double *X, double *XD, double *U, double *S, double *SD, double *PHI, double *W) {
    const double ts = 1e-4, lam = 20.0, K = 0.1 /* = η */, ks = 0.0, bbar = 1.0, b = 1.0 / PM;
    const double A = 1.0, w = M_PI / 2;
    double x[2] = {0.0, A * w}; /* matched to x_d(0), ẋ_d(0) */
    double u_prev = 0.0;
    for (long k = 0; k < samples; k++) {
        double t = k * ts;
        double sn = sin(w * t), cs = cos(w * t);
        double xd[3] = {A * sn, A * w * cs, -A * w * w * sn};
        double f0 = drift(t, x);
        double meas2 = f0 + b * u_prev;
        double s = (x[1] - xd[1]) + lam * (x[0] - xd[0]);
        double sdot = (meas2 - xd[2]) + lam * (x[1] - xd[1]);
        double sw = K * sgn(s);
        double u = u_prev - (sdot + ks * s + sw) / bbar;
        double hd = f0 + b * u;
        if (!(fabs(hd) <= 1e10 && fabs(u) <= 1e10 && fabs(x[0]) <= 1e10 && fabs(x[1]) <= 1e10)) return -1.0;
        X[3 * k] = x[0]; X[3 * k + 1] = x[1]; X[3 * k + 2] = hd;
        XD[3 * k] = xd[0]; XD[3 * k + 1] = xd[1]; XD[3 * k + 2] = xd[2];
        U[k] = u; S[k] = s; SD[k] = sdot + (hd - meas2); PHI[k] = 0.0; W[k] = sw;
        u_prev = u;
        if (k == samples - 1) break;
        double h = ts, xt[2], k1[2], k2[2], k3[2], k4[2];
        k1[0] = x[1]; k1[1] = f0 + b * u;
        xt[0] = x[0] + 0.5 * h * k1[0]; xt[1] = x[1] + 0.5 * h * k1[1];
        k2[0] = xt[1]; k2[1] = drift(t + 0.5 * h, xt) + b * u;
        xt[0] = x[0] + 0.5 * h * k2[0]; xt[1] = x[1] + 0.5 * h * k2[1];
        k3[0] = xt[1]; k3[1] = drift(t + 0.5 * h, xt) + b * u;
        xt[0] = x[0] + h * k3[0]; xt[1] = x[1] + h * k3[1];
        k4[0] = xt[1]; k4[1] = drift(t + h, xt) + b * u;
        x[0] += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
        x[1] += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
    }
    return X[3 * (samples - 1)];  /* x(t_final), a check that both loops agree */
}

static double *alloc(long n) {
    double *p = malloc(sizeof(double) * n);
    if (!p) { fprintf(stderr, "out of memory\n"); exit(1); }
    return p;
}

int main(int argc, char **argv) {
    const long steps = 300000, samples = steps + 1;
    int repeats = argc > 1 ? atoi(argv[1]) : 7;
    /* "fresh": new output arrays every run, as a simulator that hands back its
       results must; "reuse": the same arrays every run (no page faults). */
    int reuse = argc > 2 && argv[2][0] == 'r';
#ifdef PARAMETERS_AT_RUN_TIME
    if (argc > 5) { PM = atof(argv[3]); PC = atof(argv[4]); PK = atof(argv[5]); }
#endif
    double best = 1e30, check = 0.0;
    double *X = 0, *XD = 0, *U = 0, *S = 0, *SD = 0, *PHI = 0, *W = 0;
    for (int r = 0; r < repeats; r++) {
        double t0 = now();
        if (!reuse || r == 0) {
            X = alloc(3 * samples); XD = alloc(3 * samples); U = alloc(samples); S = alloc(samples);
            SD = alloc(samples); PHI = alloc(samples); W = alloc(samples);
        }
        check = run(samples, X, XD, U, S, SD, PHI, W);
        double dt = now() - t0;
        if (dt < best && (!reuse || r > 0)) best = dt;
        if (!reuse) { free(X); free(XD); free(U); free(S); free(SD); free(PHI); free(W); }
    }
    printf("%.3f %.17g\n", best / steps * 1e9, check);
    return 0;
}
