/* A constant input, as mfsmc.controllers.law.constant_step. */
static inline mfsmc_real_t mfsmc_law_step(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                                   const mfsmc_real_t *ref, mfsmc_real_t t, mfsmc_real_t dt)
{
    mfsmc_real_t u = p[P_u];
    (void)meas;
    (void)ref;
    (void)t;
    (void)dt;
    memory[M_u_prev] = u;
    memory[M_u_cmd] = u;
    return u;
}
