/* The PID on the tracking error, as mfsmc.controllers.pid.pid_step: the integral clamped to the limits. */
static inline mfsmc_real_t mfsmc_clamp(mfsmc_real_t v, mfsmc_real_t lo, mfsmc_real_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

static inline mfsmc_real_t mfsmc_law_step(const mfsmc_real_t *p, mfsmc_real_t *memory, const mfsmc_real_t *meas,
                                   const mfsmc_real_t *ref, mfsmc_real_t t, mfsmc_real_t dt)
{
    mfsmc_real_t lo = p[P_u_lo], hi = p[P_u_hi];
    mfsmc_real_t e = ref[0] - meas[0];
    mfsmc_real_t prop = p[P_kp] * e;
    mfsmc_real_t integral = mfsmc_clamp(memory[M_integral] + p[P_ki] * e * dt, lo, hi); /* anti-windup */
    mfsmc_real_t d, u;
    mfsmc_real_t cutoff = p[P_cutoff];
    (void)t;
    if (p[P_measured] > MFSMC_R(0.0)) {
        d = p[P_kd] * (ref[1] - meas[1]);
    } else {
        mfsmc_real_t d_input = memory[M_started] > MFSMC_R(0.0) ? meas[0] - memory[M_x_last] : MFSMC_R(0.0);
        d = dt > MFSMC_R(0.0) ? -p[P_kd] * d_input / dt : MFSMC_R(0.0);
    }
    if (cutoff > MFSMC_R(0.0) && dt > MFSMC_R(0.0)) { /* first-order low-pass on D; its first value passes */
        mfsmc_real_t a = dt / (dt + MFSMC_R(1.0) / (MFSMC_R(2.0) * MFSMC_PI * cutoff));
        if (memory[M_started] > MFSMC_R(0.0)) {
            d = memory[M_d_filtered] + a * (d - memory[M_d_filtered]);
        }
    }
    u = mfsmc_clamp(prop + integral + d + p[P_feedforward] * ref[(int)p[P_order]], lo, hi);
    memory[M_integral] = integral;
    memory[M_x_last] = meas[0];
    memory[M_started] = MFSMC_R(1.0);
    memory[M_d_filtered] = d;
    memory[M_p] = prop;
    memory[M_i] = integral;
    memory[M_d] = d;
    memory[M_u_prev] = u;
    return u;
}
