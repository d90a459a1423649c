/* The model-free law (eq. 40-56), as mfsmc.controllers.law.model_free_step: one sample, u_k returned. */

/* The bracket of eq. 43 for one channel, sdot + k_s s + w(s), and its record in the memory. */
static inline mfsmc_real_t mfsmc_sliding_correction(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                                                    const mfsmc_real_t *ref, mfsmc_real_t dt, int n)
{
    mfsmc_real_t s, sdot, w, phidot, phi_next;
    mfsmc_real_t phi = memory[M_phi_next];
    mfsmc_real_t mode = p[P_mode];
    mfsmc_surface(p + P_SIZE, meas, ref, n, &s, &sdot); /* eq. 41 */
    if (mode == MFSMC_SUPER_TWISTING) { /* a second-order sliding mode on the same estimate (Levant 1993) */
        mfsmc_real_t v = memory[M_v];
        w = p[P_K] * MFSMC_SQRT(MFSMC_FABS(s)) * mfsmc_sgn(s) + v;
        phidot = MFSMC_R(0.0);
        phi_next = phi;
        memory[M_v] = v + dt * p[P_k2] * mfsmc_sgn(s);
    } else {
        w = mfsmc_switching_term(mode, s, p[P_K], p[P_lam], p[P_eta], phi, dt, &phidot, &phi_next); /* drive eta */
    }
    memory[M_phi_next] = phi_next;
    memory[M_s] = s;
    memory[M_sdot] = sdot;
    memory[M_phi] = phi;
    memory[M_phidot] = phidot;
    memory[M_w] = w;
    return sdot + p[P_k_s] * s + w;
}

static inline mfsmc_real_t mfsmc_law_step(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                                   const mfsmc_real_t *ref, mfsmc_real_t t, mfsmc_real_t dt)
{
    mfsmc_real_t correction = mfsmc_sliding_correction(p, memory, meas, ref, dt, (int)p[P_order]);
    mfsmc_real_t u_cmd = memory[M_u_prev] - correction * p[P_inv_bbar]; /* eq. 43 */
    mfsmc_real_t u = mfsmc_apply_limits(u_cmd, p[P_u_lo], p[P_u_hi]);
    (void)t;
    memory[M_u_prev] = u;
    memory[M_u_cmd] = u_cmd;
    return u;
}
