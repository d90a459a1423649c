/* The helpers of the laws, as mfsmc.controllers.law has them (sgn, sat, surface, switching_term, apply_limits). */

static inline mfsmc_real_t mfsmc_sgn(mfsmc_real_t y)
{
    if (y > MFSMC_R(0.0)) {
        return MFSMC_R(1.0);
    }
    if (y < MFSMC_R(0.0)) {
        return MFSMC_R(-1.0);
    }
    return MFSMC_R(0.0);
}

/* Saturation: y for |y| <= 1, sgn(y) otherwise (eq. 52). */
static inline mfsmc_real_t mfsmc_sat(mfsmc_real_t y)
{
    if (y > MFSMC_R(1.0)) {
        return MFSMC_R(1.0);
    }
    if (y < MFSMC_R(-1.0)) {
        return MFSMC_R(-1.0);
    }
    return y;
}

/* Clip u to the actuator range [lo, hi] (+-INFINITY when unlimited). */
static inline mfsmc_real_t mfsmc_apply_limits(mfsmc_real_t u, mfsmc_real_t lo, mfsmc_real_t hi)
{
    if (u < lo) {
        return lo;
    }
    if (u > hi) {
        return hi;
    }
    return u;
}

/* s and its derivative from the measured and desired x, ..., x^(n) (eq. 41), coef[i] = C(n-1, i) lam^i. */
static inline void mfsmc_surface(const mfsmc_real_t *coef, const mfsmc_real_t *meas, const mfsmc_real_t *ref, int n,
                                 mfsmc_real_t *s, mfsmc_real_t *sdot)
{
    int i;
    *s = MFSMC_R(0.0);
    *sdot = MFSMC_R(0.0);
    for (i = 0; i < n; i++) {
        mfsmc_real_t c = coef[i];
        *s += c * (meas[n - 1 - i] - ref[n - 1 - i]);
        *sdot += c * (meas[n - i] - ref[n - i]);
    }
}

/* The switching term w(s); writes the layer rate and the next width (eq. 47, 54-56); the layer's decay over the
   sample is the file's constant (mfsmc_layer_decay). */
static inline mfsmc_real_t mfsmc_switching_term(mfsmc_real_t mode, mfsmc_real_t s, mfsmc_real_t K, mfsmc_real_t lam,
                                                mfsmc_real_t drive, mfsmc_real_t phi, mfsmc_real_t dt,
                                                mfsmc_real_t *phidot, mfsmc_real_t *phi_next)
{
    mfsmc_real_t w, phi_inf;
    *phidot = MFSMC_R(0.0);
    *phi_next = phi;
    if (mode == MFSMC_SIGN) {
        return K * mfsmc_sgn(s);
    }
    if (mode == MFSMC_NO_SWITCHING) {
        return MFSMC_R(0.0);
    }
    if (mode == MFSMC_SAT) {
        return K * mfsmc_sat(s / phi);
    }
    *phidot = -lam * phi + drive; /* eq. 55 */
    w = (K - *phidot) * mfsmc_sat(s / phi); /* eq. 54 */
    phi_inf = drive / lam;
    *phi_next = phi_inf + (phi - phi_inf) * mfsmc_layer_decay(lam, dt);
    return w;
}
