/* The model-free law over m channels, as mfsmc.controllers.law.model_free_vector_step:
   u_k = u_{k-1} - inv(Bbar) [sdot + K_s s + w(s)], each channel's bracket the single-channel law's. */
static void mfsmc_vector_step(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                              const mfsmc_real_t *ref, mfsmc_real_t t, mfsmc_real_t dt, mfsmc_real_t *u)
{
    int c, i, j;
    int o = 0;
    const mfsmc_real_t *inv = p + V_BLOCKS + MFSMC_M * MFSMC_STRIDE;
    (void)t;
    for (c = 0; c < MFSMC_M; c++) { /* the brackets, held in u until the inputs are mixed */
        int n = MFSMC_ORDERS[c];
        u[c] = mfsmc_sliding_correction(p + V_BLOCKS + c * MFSMC_STRIDE, memory + c * M_SIZE, meas + o, ref + o, dt, n);
        o += n + 1;
    }
    for (j = 0; j < MFSMC_M; j++) {
        mfsmc_real_t acc = inv[j * MFSMC_M] * u[0];
        for (i = 1; i < MFSMC_M; i++) {
            acc += inv[j * MFSMC_M + i] * u[i];
        }
        memory[j * M_SIZE + M_u_cmd] = memory[j * M_SIZE + M_u_prev] - acc;
    }
    for (j = 0; j < MFSMC_M; j++) {
        const mfsmc_real_t *block = p + V_BLOCKS + j * MFSMC_STRIDE;
        mfsmc_real_t uj = mfsmc_apply_limits(memory[j * M_SIZE + M_u_cmd], block[P_u_lo], block[P_u_hi]);
        memory[j * M_SIZE + M_u_prev] = uj;
        u[j] = uj;
    }
}
