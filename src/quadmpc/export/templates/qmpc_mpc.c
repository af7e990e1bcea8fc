/* qmpc_mpc.c: the attitude MPC: LPV model, discretization, condensing, rows.
 * A part of the engine: `quadmpc export` joins qmpc_head.c, qmpc_qp.c, qmpc_mpc.c and
 * qmpc_cascade.c into the one exported qmpc.c. */
/* ---------- the attitude MPC (quadmpc._mpc_kernel) ---------- */

/* A, G of the LPV model at z = [x, Omega] (lpv_model, or lag_model with the motor lag, as
 * their affine basis) */
static void lpv_model(const qmpc_real *x, qmpc_real omega_net)
{
    const qmpc_params *p = W.p;
    int i, j, k;
    for (i = 0; i < QMPC_NX; ++i) {
        for (j = 0; j < QMPC_NX; ++j)
            W.A[i][j] = p->A0[i][j];
        for (j = 0; j < QMPC_NG; ++j)
            W.G[i][j] = p->G0[i][j];
    }
    for (k = 0; k < QMPC_NP; ++k) {
        qmpc_real rho = p->sched[k] < QMPC_NX ? x[p->sched[k]] : omega_net;
        for (i = 0; i < QMPC_NX; ++i) {
            for (j = 0; j < QMPC_NX; ++j)
                W.A[i][j] += rho * p->Ap[k][i][j];
            for (j = 0; j < QMPC_NG; ++j)
                W.G[i][j] += rho * p->Gp[k][i][j];
        }
        FLOPS(2 * QMPC_NX * (QMPC_NX + QMPC_NG));
    }
}

/* [Phi, Gamma] = [e^(A T), int_0^T e^(A s) ds G] with T the prediction step into W.disc:
 * exp([[A, G], [0, 0]] T) by scaling and squaring a Taylor series of its top block row
 * (zoh_block: A T halved below zoh_norm, zoh_terms terms, the squarings), or forward Euler
 * for the paper's model when it asks for it (discretize_attitude) */
static void discretize(void)
{
    const qmpc_real T = W.p->model_period;
    qmpc_real (*total)[QMPC_NW] = W.zoh[0], (*term)[QMPC_NW] = W.zoh[1];
    qmpc_real (*nxt)[QMPC_NW] = W.zoh[2], (*swap)[QMPC_NW];
    qmpc_real norm = R(0.0), h = T;
    int i, j, c, k, e, squarings = 0;
    if (W.p->euler) {
        for (i = 0; i < QMPC_NX; ++i) {
            for (j = 0; j < QMPC_NX; ++j)
                total[i][j] = (i == j ? R(1.0) : R(0.0)) + T * W.A[i][j];
            for (j = 0; j < QMPC_NG; ++j)
                total[i][QMPC_NX + j] = T * W.G[i][j];
        }
        FLOPS(QMPC_NX * (2 * QMPC_NX + QMPC_NG));
        W.disc = total;
        return;
    }
    for (i = 0; i < QMPC_NX; ++i) {
        qmpc_real row = R(0.0);
        for (j = 0; j < QMPC_NX; ++j)
            row += FABS(W.A[i][j]);
        if (row * T > norm)
            norm = row * T;
    }
    FLOPS(QMPC_NX * (2 * QMPC_NX + 2));
    while (norm > W.p->zoh_norm) {
        norm *= R(0.5);
        h *= R(0.5);   /* T / 2^squarings, exactly */
        squarings += 1;
        FLOPS(3);
    }
    FLOPS(1);
    for (i = 0; i < QMPC_NX; ++i)
        for (j = 0; j < QMPC_NW; ++j) {
            total[i][j] = i == j ? R(1.0) : R(0.0);
            term[i][j] = (j < QMPC_NX ? W.A[i][j] : W.G[i][j - QMPC_NX]) * h;
        }
    FLOPS(QMPC_NX * QMPC_NW);
    for (k = 2; k < W.p->zoh_terms + 2; ++k) {
        for (i = 0; i < QMPC_NX; ++i)
            for (j = 0; j < QMPC_NW; ++j) {
                total[i][j] += term[i][j];
                nxt[i][j] = R(0.0);
            }
        /* A term over the entries of A that can be nonzero (row by row, columns ascending:
           the package's sums without their zero products) */
        for (e = 0; e < QMPC_NNZ; ++e) {
            i = W.p->a_row[e];
            c = W.p->a_col[e];
            for (j = 0; j < QMPC_NW; ++j)
                nxt[i][j] += W.A[i][c] * term[c][j];
        }
        for (i = 0; i < QMPC_NX; ++i)
            for (j = 0; j < QMPC_NW; ++j)
                nxt[i][j] = nxt[i][j] * h / R(k);
        swap = term;
        term = nxt;
        nxt = swap;
        FLOPS(3 * QMPC_NX * QMPC_NW + 2 * QMPC_NNZ * QMPC_NW);
    }
    for (k = 0; k < squarings; ++k) {   /* [[Phi, Gamma], [0, I]]^2 */
        for (i = 0; i < QMPC_NX; ++i)
            for (j = 0; j < QMPC_NW; ++j) {
                qmpc_real acc = j >= QMPC_NX ? total[i][j] : R(0.0);
                for (c = 0; c < QMPC_NX; ++c)
                    acc += total[i][c] * total[c][j];
                nxt[i][j] = acc;
            }
        swap = total;
        total = nxt;
        nxt = swap;
        FLOPS(2 * QMPC_NX * QMPC_NX * QMPC_NW);
    }
    W.disc = total;
}

/* H, f of eq 32-34 in output space, the free response of the constraints' state rows
 * (condense, lag_predictions): P_i = Cq Phi^i, blocks B_i = sum_{j<=i} P_j Gamma, free
 * P_(i+1) x + B_i g_free (g_free: the held inputs, then the disturbance) */
static void condense(const qmpc_real *x, const qmpc_real *g_free)
{
    const qmpc_params *p = W.p;
    int i, r, k, c, s, a, b, m;
    for (r = 0; r < QMPC_NQ; ++r)
        for (c = 0; c < QMPC_NX; ++c)
            W.prow[r][c] = p->Cq[r][c];
    for (i = 0; i < QMPC_N; ++i) {
        for (r = 0; r < QMPC_NQ; ++r) {
            for (k = 0; k < QMPC_NG; ++k) {
                qmpc_real acc = i > 0 ? W.blocks[i - 1][r][k] : R(0.0);
                for (c = 0; c < QMPC_NX; ++c)
                    acc += W.prow[r][c] * W.disc[c][QMPC_NX + k];
                W.blocks[i][r][k] = acc;
            }
            for (c = 0; c < QMPC_NX; ++c) {
                qmpc_real acc = R(0.0);
                for (s = 0; s < QMPC_NX; ++s)
                    acc += W.prow[r][s] * W.disc[s][c];
                W.pnext[r][c] = acc;
            }
        }
        for (r = 0; r < QMPC_NQ; ++r) {
            qmpc_real acc = R(0.0);
            for (c = 0; c < QMPC_NX; ++c) {
                W.prow[r][c] = W.pnext[r][c];
                acc += W.pnext[r][c] * x[c];
            }
            for (k = 0; k < QMPC_NG; ++k)
                acc += W.blocks[i][r][k] * g_free[k];
            W.free_resp[i][r] = acc;
            if (r < QMPC_NY)
                W.err[QMPC_NY * i + r] = acc - W.refs[i][r];
        }
        FLOPS(QMPC_NQ * (2 * QMPC_NG * QMPC_NX + 2 * QMPC_NX * QMPC_NX + 2 * QMPC_NX
                         + 2 * QMPC_NG + 1));
    }
    for (a = 0; a < QMPC_NV; ++a) {
        W.f[a] = R(0.0);
        for (b = 0; b < QMPC_NV; ++b)
            W.H[a][b] = R(0.0);
    }
    for (a = 0; a < QMPC_N; ++a)
        for (i = a; i < QMPC_N; ++i)            /* G[i, a] = B_(i-a) meets row block i */
            for (r = 0; r < QMPC_NY; ++r) {
                qmpc_real wr = p->w_y[QMPC_NY * i + r];
                for (k = 0; k < QMPC_NU; ++k) {
                    qmpc_real wg = wr * W.blocks[i - a][r][k];
                    W.f[QMPC_NU * a + k] += wg * W.err[QMPC_NY * i + r];
                    for (b = 0; b <= a; ++b)
                        for (m = 0; m < QMPC_NU; ++m)
                            W.H[QMPC_NU * a + k][QMPC_NU * b + m] += wg * W.blocks[i - b][r][m];
                    FLOPS(3 + 2 * QMPC_NU * (a + 1));
                }
            }
    for (a = 0; a < QMPC_NV; ++a) {
        for (b = 0; b < a; ++b)
            W.H[b][a] = W.H[a][b];
        W.H[a][a] += p->w_u[a];
    }
    FLOPS(QMPC_NV);
}

/* the constraint rows and bounds (rotor_constraint_rows, rotor_bounds) */
static void constraint_rows(qmpc_real u1)
{
    const qmpc_params *p = W.p;
    int j, i, r, m;
    for (r = 0; r < QMPC_NR; ++r) {
        qmpc_real base = p->e1[r] * u1;
        for (m = 0; m < QMPC_NU; ++m)
            base += p->Eu[r][m] * W.u_prev[m];
        FLOPS(1 + 2 * QMPC_NU);
        for (j = 0; j < QMPC_N; ++j) {
            qmpc_real moved = base;
#if QMPC_STATE_CONSTRAINTS
            moved += W.free_resp[j][QMPC_NY + r];
            FLOPS(1);
#endif
            W.lower[QMPC_NR * j + r] = p->lo[r] - moved;
            W.upper[QMPC_NR * j + r] = p->hi[r] - moved;
            FLOPS(2);
            for (i = 0; i < QMPC_N; ++i)
                for (m = 0; m < QMPC_NU; ++m) {
                    qmpc_real v = R(0.0);
                    if (i <= j) {
                        v = p->Eu[r][m];
#if QMPC_STATE_CONSTRAINTS
                        v += W.blocks[j - i][QMPC_NY + r][m];
#endif
                    }
                    W.Ac[QMPC_NR * j + r][QMPC_NU * i + m] = v;
                }
        }
    }
}

/* alpha u (0 <= alpha <= 1), the largest inside every constraint row of the first step
 * (safe_moments_scaled) */
static void safe_moments(qmpc_real u1, qmpc_real *u)
{
    const qmpc_params *p = W.p;
    qmpc_real alpha = R(1.0);
    int r, k;
    for (r = 0; r < QMPC_NR; ++r) {
        qmpc_real base = p->e1[r] * u1, d = R(0.0);
        for (k = 0; k < QMPC_NU; ++k)
            d += p->Eu[r][k] * u[k];
        FLOPS(3 + 2 * QMPC_NU);
        if (d > R(0.0)) {
            qmpc_real a = (p->hi[r] - base) / d;
            alpha = a < alpha ? a : alpha;
        } else if (d < R(0.0)) {
            qmpc_real a = (p->lo[r] - base) / d;
            alpha = a < alpha ? a : alpha;
        }
    }
    if (alpha < R(0.0))
        alpha = R(0.0);
    for (k = 0; k < QMPC_NU; ++k)
        u[k] = alpha * u[k];
    FLOPS(QMPC_NU);
}

/* the whole MPC step (attitude_step: mpc_step, or the lag model's lag_qp_data): u (3,)
 * into `u`; the QP status (-3: numerical failure) */
static int mpc_step(const qmpc_real *x, const qmpc_real *moment, qmpc_real omega_net,
                    qmpc_real u1, qmpc_real *u, int *iterations)
{
    qmpc_real g_free[QMPC_NG];   /* the held inputs, then the disturbance (if apart) */
    int k, a, b, status;
    for (k = 0; k < QMPC_NU; ++k)
        g_free[k] = QMPC_ND > 0 ? W.u_prev[k] : W.u_prev[k] + moment[k];
    for (k = 0; k < QMPC_ND; ++k)
        g_free[QMPC_NU + k] = moment[k];
    FLOPS(QMPC_NU);
    lpv_model(x, omega_net);
    discretize();
    condense(x, g_free);
    constraint_rows(u1);
    *iterations = 0;
    status = solve_qp(iterations);
    if (status == 1) {
        for (k = 0; k < QMPC_NU; ++k)
            u[k] = W.u_prev[k] + W.x[k];                        /* eq 35 */
        FLOPS(QMPC_NU);
        return status;
    }
    if (status == -3)
        return status;
    /* fallback: the unconstrained optimum's first move, scaled into the limits */
    for (a = 0; a < QMPC_NV; ++a) {
        W.x[a] = -W.f[a];
        for (b = 0; b < QMPC_NV; ++b)
            W.S[a][b] = W.H[a][b];
    }
    if (!lu_solve(W.S, W.x, QMPC_NV))
        return -3;
    for (k = 0; k < QMPC_NU; ++k)
        u[k] = W.u_prev[k] + W.x[k];
    FLOPS(QMPC_NU);
    safe_moments(u1, u);
    return status;
}
