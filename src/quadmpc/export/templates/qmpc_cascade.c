/* qmpc_cascade.c: the cascade around the MPC, and the API.
 * A part of the engine: `quadmpc export` joins qmpc_head.c, qmpc_qp.c, qmpc_mpc.c and
 * qmpc_cascade.c into the one exported qmpc.c. */
/* ---------- the cascade around it (quadmpc._cascade_kernel, position, observer) ---------- */

/* out = R(phi, theta, psi) v, body to earth (plant.rotate_to_earth) */
static void rotate_to_earth(const qmpc_real *s, qmpc_real vx, qmpc_real vy, qmpc_real vz,
                            qmpc_real *out)
{
    qmpc_real cf = COS(s[9]), sf = SIN(s[9]), ct = COS(s[10]), st = SIN(s[10]);
    qmpc_real cp = COS(s[11]), sp = SIN(s[11]);
    out[0] = ct * cp * vx + (sf * st * cp - cf * sp) * vy + (cf * st * cp + sf * sp) * vz;
    out[1] = ct * sp * vx + (sf * st * sp + cf * cp) * vy + (cf * st * sp - sf * cp) * vz;
    out[2] = -st * vx + sf * ct * vy + cf * ct * vz;
    FLOPS(6 + 42);
}

/* [earth acceleration, body angular acceleration] of eq 11 without disturbance
 * (observer.known_derivative) */
static void known_derivative(const qmpc_real *s, const qmpc_real *inputs, qmpc_real omega_net,
                             qmpc_real *out)
{
    const qmpc_params *p = W.p;
    qmpc_real u = s[0], v = s[1], w = s[2], pr = s[3], qr = s[4], rr = s[5];
    qmpc_real cf = COS(s[9]), sf = SIN(s[9]), ct = COS(s[10]), st = SIN(s[10]);
    qmpc_real d0 = v * rr - w * qr + p->gravity * st;
    qmpc_real d1 = w * pr - u * rr - p->gravity * ct * sf;
    qmpc_real d2 = u * qr - v * pr - p->gravity * ct * cf + inputs[0] / p->mass;
    rotate_to_earth(s, d0 + qr * w - rr * v, d1 + rr * u - pr * w, d2 + pr * v - qr * u, out);
    out[3] = ((p->iyy - p->izz) * qr * rr - p->jtp * qr * omega_net + inputs[1]) / p->ixx;
    out[4] = ((p->izz - p->ixx) * pr * rr + p->jtp * pr * omega_net + inputs[2]) / p->iyy;
    out[5] = ((p->ixx - p->iyy) * pr * qr + inputs[3]) / p->izz;
    FLOPS(4 + 17 + 12 + 30);
}

static void measured_outputs(const qmpc_real *s, qmpc_real *out)
{
    rotate_to_earth(s, s[0], s[1], s[2], out);
    out[3] = s[3];
    out[4] = s[4];
    out[5] = s[5];
}

/* the observer's step on `state` measured after a sample flown at `rotor_speeds`
 * (_flight_kernel.observe, observer.observer_update) */
static void observe(const qmpc_real *state, const qmpc_real *rotor_speeds)
{
    const qmpc_params *p = W.p;
    int i, row;
    if (W.tick == 0) {   /* the first measurement starts the observer */
        measured_outputs(state, W.y_hat);
        for (i = 0; i < 6; ++i)
            W.d_hat[i] = R(0.0);
    } else {
        qmpc_real inputs[4], k0[6], k1[6], y[6], net = R(0.0);
        for (row = 0; row < 4; ++row) {
            qmpc_real acc = R(0.0);
            for (i = 0; i < 4; ++i)
                acc += p->mix[row][i] * rotor_speeds[i] * rotor_speeds[i];
            inputs[row] = acc;
            net += p->spin[row] * rotor_speeds[row];
        }
        FLOPS(4 * 13);
        known_derivative(W.previous, inputs, net, k0);
        known_derivative(state, inputs, net, k1);
        measured_outputs(state, y);
        for (i = 0; i < 6; ++i) {
            qmpc_real predicted = W.y_hat[i] + p->period * (R(0.5) * (k0[i] + k1[i])
                                                           + p->obs_scale[i] * W.d_hat[i]);
            qmpc_real e = y[i] - predicted;
            W.y_hat[i] = predicted + p->obs_l1[i] * e;
            W.d_hat[i] += p->obs_l2[i] * e;
        }
        FLOPS(6 * 11);
    }
    for (i = 0; i < 12; ++i)
        W.previous[i] = state[i];
}

/* (U1, phi_ref, theta_ref) of eq 18-24 (position.position_law) */
static void position_law(const qmpc_real *position, const qmpc_real *velocity,
                         const qmpc_real *ref, qmpc_real yaw_ref, const qmpc_real *disturbance,
                         qmpc_real *u1, qmpc_real *phi_out, qmpc_real *theta_out)
{
    const qmpc_params *p = W.p;
    qmpc_real error[3], v[3], closing = R(0.0), denom, a, b, c, s, theta, phi, wrapped, dist;
    int i;
    for (i = 0; i < 3; ++i) {
        qmpc_real cl;
        error[i] = ref[i] - position[i];
        cl = p->k1[i] / p->k2[i] * error[i];
        closing += cl * cl;
    }
    closing = SQRT(closing);
    FLOPS(3 * 5 + 1);
    if (!(closing <= p->max_closing_speed)) {
        for (i = 0; i < 3; ++i)
            error[i] = error[i] * (p->max_closing_speed / closing);
        FLOPS(6);
    }
    for (i = 0; i < 3; ++i)
        v[i] = ref[6 + i] - p->k1[i] * error[i] - p->k2[i] * (ref[3 + i] - velocity[i])
               - disturbance[i];
    FLOPS(3 * 6);
    if (v[2] < R(-0.9) * p->gravity)
        v[2] = R(-0.9) * p->gravity;
    denom = v[2] + p->gravity;
    a = v[0] / denom;
    b = v[1] / denom;
    c = COS(yaw_ref);
    s = SIN(yaw_ref);
    theta = ATAN(a * c + b * s);                                          /* eq 22 */
    wrapped = FMOD(yaw_ref, R(2.0) * PI);
    if (wrapped != R(0.0) && wrapped < R(0.0))
        wrapped += R(2.0) * PI;
    dist = FABS(wrapped);
    if (FABS(wrapped - PI) < dist)
        dist = FABS(wrapped - PI);
    if (FABS(wrapped - R(2.0) * PI) < dist)
        dist = FABS(wrapped - R(2.0) * PI);
    if (dist <= PI / R(4.0))
        phi = ATAN(COS(theta) * (TAN(theta) * s - b) / c);              /* eq 23 */
    else
        phi = ATAN(COS(theta) * (a - TAN(theta) * c) / s);              /* eq 24 */
    FLOPS(30 + 5 * 10);   /* the trigonometric calls counted as 10 each */
    if (phi > p->max_tilt)
        phi = p->max_tilt;
    if (phi < -p->max_tilt)
        phi = -p->max_tilt;
    if (theta > p->max_tilt)
        theta = p->max_tilt;
    if (theta < -p->max_tilt)
        theta = -p->max_tilt;
    *u1 = p->mass * (v[2] + p->gravity) / (COS(phi) * COS(theta));     /* eq 21 */
    *phi_out = phi;
    *theta_out = theta;
    FLOPS(4 + 20);
}

#ifdef QMPC_SIL
/* the last step's QP data, for the SIL's checks (defined in SIL builds only) */
void qmpc_sil_qp_data(double *H, double *f, double *Ac, double *lower, double *upper);
void qmpc_sil_qp_data(double *H, double *f, double *Ac, double *lower, double *upper)
{
    int a, b;
    for (a = 0; a < QMPC_NV; ++a) {
        f[a] = W.f[a];
        for (b = 0; b < QMPC_NV; ++b)
            H[a * QMPC_NV + b] = W.H[a][b];
    }
    for (a = 0; a < QMPC_NC; ++a) {
        lower[a] = W.lower[a];
        upper[a] = W.upper[a];
        for (b = 0; b < QMPC_NV; ++b)
            Ac[a * QMPC_NV + b] = W.Ac[a][b];
    }
}
#endif

void qmpc_init(const qmpc_params *params, const qmpc_real state[12])
{
    int i;
    W.p = params != NULL ? params : &qmpc_exported_params;
    W.tick = 0;
    for (i = 0; i < QMPC_NU; ++i)
        W.u_prev[i] = R(0.0);
    for (i = 0; i < 6; ++i) {
        W.y_hat[i] = R(0.0);
        W.d_hat[i] = R(0.0);
    }
    /* U1 at the weight, the references at the state's roll and pitch (the first sample is
       an outer one and sets them; the previous ones matter to a ramp) */
    W.memory[U1] = W.p->mass * W.p->gravity;
    for (i = 1; i < 6; ++i)
        W.memory[i] = R(0.0);
    if (state != NULL) {
        W.memory[PHI_REF] = W.memory[PHI_PREV] = state[9];
        W.memory[THETA_REF] = W.memory[THETA_PREV] = state[10];
    }
}

/* the position loop's sample: U1 and the roll/pitch references (record_outer_step) */
static void outer_step(qmpc_real t, const qmpc_real *state, const qmpc_real *reference,
                       qmpc_real yaw_now)
{
    qmpc_real velocity[3], u1, phi_ref, theta_ref;
    rotate_to_earth(state, state[0], state[1], state[2], velocity);
    position_law(&state[6], velocity, reference, yaw_now, W.d_hat, &u1, &phi_ref, &theta_ref);
    W.memory[PHI_PREV] = W.memory[PHI_REF];
    W.memory[THETA_PREV] = W.memory[THETA_REF];
    W.memory[U1] = u1;
    W.memory[PHI_REF] = phi_ref;
    W.memory[THETA_REF] = theta_ref;
    W.memory[OUTER_TIME] = t;
}

/* [phi, theta, psi] references at the prediction instants (k + i stride) period, i = 1..N,
 * held or ramped (horizon_references, fly_cascade's horizon_times) */
static void horizon_references(qmpc_real t, const qmpc_real *horizon_yaws)
{
    const qmpc_params *p = W.p;
    long tick_index = (long)NEARBYINT(t / p->period);
    int i;
    for (i = 0; i < QMPC_N; ++i) {
        qmpc_real frac = R(0.0);
        if (p->ramp)
            frac = ((qmpc_real)(tick_index + (long)(i + 1) * p->stride) * p->period
                    - W.memory[OUTER_TIME])
                   / p->outer_period;
        W.refs[i][0] = W.memory[PHI_REF] + frac * (W.memory[PHI_REF] - W.memory[PHI_PREV]);
        W.refs[i][1] = W.memory[THETA_REF] + frac * (W.memory[THETA_REF] - W.memory[THETA_PREV]);
        W.refs[i][2] = horizon_yaws[i];
        FLOPS(9);
    }
}

/* [phi, phi_dot, theta, theta_dot, psi, psi_dot] of the state (mpc_state, eq 3); then the
 * lag states, the moments the rotors spinning give per unit inertia (lag_qp_data) */
static void model_state(const qmpc_real *state, const qmpc_real *rotor_speeds, qmpc_real *x)
{
    const qmpc_params *p = W.p;
    qmpc_real cf = COS(state[9]), sf = SIN(state[9]);
    qmpc_real lateral = sf * state[4] + cf * state[5];
    int i, k;
    for (i = 0; i < QMPC_NL; ++i) {   /* spinning_moments_of, then / I_k */
        qmpc_real acc = R(0.0);
        for (k = 0; k < 4; ++k)
            acc += p->lag_mix[i][k] * rotor_speeds[k] * rotor_speeds[k];
        x[QMPC_NX - QMPC_NL + i] = acc / p->lag_inertia[i];
        FLOPS(4 * 3 + 1);
    }
    x[0] = state[9];
    x[1] = state[3] + lateral * TAN(state[10]);
    x[2] = state[10];
    x[3] = cf * state[4] - sf * state[5];
    x[4] = state[11];
    x[5] = lateral / COS(state[10]);
    FLOPS(10 + 4 * 10);
}

/* the step's outputs: inputs, rotor-speed commands (plant_sample.commanded_speeds), ... */
static void write_output(qmpc_real u1, const qmpc_real *u, qmpc_real yaw_now, int status,
                         int iterations, qmpc_output *out)
{
    const qmpc_params *p = W.p;
    int i, k;
    out->inputs[0] = u1;
    for (k = 0; k < 3; ++k)
        out->inputs[1 + k] = k < QMPC_NU ? u[k] : R(0.0);
    for (i = 0; i < 4; ++i) {
        qmpc_real w = R(0.0);
        for (k = 0; k < 4; ++k)
            w += p->minv[i][k] * out->inputs[k];
        out->rotor_speeds[i] = COPYSIGN(SQRT(FABS(w)), w);
        FLOPS(8 + 10);
    }
    out->attitude_ref[0] = W.memory[PHI_REF];
    out->attitude_ref[1] = W.memory[THETA_REF];
    out->attitude_ref[2] = yaw_now;
    for (i = 0; i < 3; ++i) {
        out->disturbance[i] = p->mass * W.d_hat[i];
        out->disturbance[3 + i] = W.d_hat[3 + i];
    }
    FLOPS(3);
    out->qp_status = status;
    out->qp_iterations = iterations;
    out->fallback = status != 1;
    out->u1_limited = u1 != W.memory[U1];
}

int qmpc_step(qmpc_real t, const qmpc_real state_in[12], const qmpc_real rotor_speeds[4],
              const qmpc_real reference[9], qmpc_real yaw_now,
              const qmpc_real horizon_yaws[QMPC_N], qmpc_output *out)
{
    const qmpc_params *p = W.p;
    qmpc_real state[12], x[QMPC_NX], u[QMPC_NU], u1, omega_net = R(0.0), gap;
    int i, k, status, iterations = 0, ret = QMPC_OK;
    for (i = 0; i < 12; ++i)
        state[i] = state_in[i];
    gap = state[11] - yaw_now;   /* yaw on the reference's branch (yaw_on_reference_branch) */
    if (!(FABS(gap) <= PI)) {
        state[11] -= R(2.0) * PI * NEARBYINT(gap / (R(2.0) * PI));
        FLOPS(4);
    }
    observe(state, rotor_speeds);
    for (i = 0; i < 4; ++i)
        omega_net += p->spin[i] * rotor_speeds[i];
    FLOPS(8);
    if (W.tick % p->ratio == 0)   /* the position loop runs at this sample */
        outer_step(t, state, reference, yaw_now);
    u1 = W.memory[U1];
    if (u1 < p->thrust_min)
        u1 = p->thrust_min;
    if (u1 > p->thrust_max)
        u1 = p->thrust_max;
    horizon_references(t, horizon_yaws);
    model_state(state, rotor_speeds, x);
    status = mpc_step(x, &W.d_hat[3], omega_net, u1, u, &iterations);
    if (status == -3) {   /* a numerical failure (the package's flight stops there) */
        for (k = 0; k < QMPC_NU; ++k)
            u[k] = R(0.0);
        ret = QMPC_NUMERICAL_ERROR;
    } else if (status != 1) {
        ret = QMPC_FALLBACK;
    }
    for (k = 0; k < QMPC_NU; ++k)
        W.u_prev[k] = u[k];
    write_output(u1, u, yaw_now, status, iterations, out);
    W.tick += 1;
    return ret;
}
