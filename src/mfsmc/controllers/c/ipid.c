/* The intelligent PID of Fliess & Join, as mfsmc.controllers.ipid.ipid_step: y^(n) = F + alpha u, n = 1 or 2. */
static inline mfsmc_real_t mfsmc_law_step(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                                   const mfsmc_real_t *ref, mfsmc_real_t t, mfsmc_real_t dt)
{
    int n = (int)p[P_order];
    mfsmc_real_t alpha = p[P_alpha];
    mfsmc_real_t f_hat = meas[n] - alpha * memory[M_u_prev]; /* F_k = y^(n)_meas - alpha u_{k-1} */
    mfsmc_real_t e = meas[0] - ref[0];
    mfsmc_real_t feedback = p[P_kp] * e + p[P_ki] * memory[M_integral];
    mfsmc_real_t u_cmd, u;
    (void)t;
    if (n == 2) {
        feedback += p[P_kd] * (meas[1] - ref[1]);
    }
    u_cmd = (-f_hat + ref[n] - feedback) / alpha;
    u = mfsmc_apply_limits(u_cmd, p[P_u_lo], p[P_u_hi]);
    memory[M_integral] += dt * e; /* I_{k+1} = I_k + Ts e_k, after the sample */
    memory[M_F_hat] = f_hat;
    memory[M_u_cmd] = u_cmd;
    memory[M_u_prev] = u;
    return u;
}
