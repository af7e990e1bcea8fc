/* qmpc_mpc.c: the attitude MPC: LPV model, discretization, condensing, rows.
 * A part of the engine: `quadmpc export` joins qmpc_head.c, qmpc_qp.c, qmpc_mpc.c and
 * qmpc_cascade.c into the one exported qmpc.c. */
/* ---------- the attitude MPC (quadmpc._mpc_kernel) ---------- */

/* A, B of the LPV model at z = [x, Omega] (lpv_model, as its affine basis) */
static void lpv_model(const qmpc_real *x, qmpc_real omega_net)
{
    const qmpc_params *p = W.p;
    int i, j, k;
    for (i = 0; i < QMPC_NX; ++i) {
        for (j = 0; j < QMPC_NX; ++j)
            W.A[i][j] = p->A0[i][j];
        for (j = 0; j < QMPC_NU; ++j)
            W.B[i][j] = p->B0[i][j];
    }
    for (k = 0; k < QMPC_NP; ++k) {
        qmpc_real rho = p->sched[k] < QMPC_NX ? x[p->sched[k]] : omega_net;
        for (i = 0; i < QMPC_NX; ++i) {
            for (j = 0; j < QMPC_NX; ++j)
                W.A[i][j] += rho * p->Ap[k][i][j];
            for (j = 0; j < QMPC_NU; ++j)
                W.B[i][j] += rho * p->Bp[k][i][j];
        }
        FLOPS(2 * QMPC_NX * (QMPC_NX + QMPC_NU));
    }
}

/* (Ad, Bd) by zero-order hold, A_d = sum (AT)^k / k!, B_d = T sum (AT)^k / (k+1)! B until
 * the terms fall below the tolerance; or forward Euler (discretize) */
static void discretize(void)
{
    const qmpc_real T = W.p->period;
    int i, j, c, k, e;
    if (W.p->euler) {
        for (i = 0; i < QMPC_NX; ++i) {
            for (j = 0; j < QMPC_NX; ++j)
                W.Ad[i][j] = (i == j ? R(1.0) : R(0.0)) + T * W.A[i][j];
            for (j = 0; j < QMPC_NU; ++j)
                W.Bd[i][j] = T * W.B[i][j];
        }
        FLOPS(QMPC_NX * (2 * QMPC_NX + QMPC_NU));
        return;
    }
    for (i = 0; i < QMPC_NX; ++i)
        for (j = 0; j < QMPC_NX; ++j) {
            W.term[i][j] = i == j ? R(1.0) : R(0.0);
            W.Ad[i][j] = W.term[i][j];
            W.s1[i][j] = W.term[i][j];
        }
    for (k = 1; k < QMPC_SERIES_TERMS; ++k) {
        qmpc_real largest = R(0.0);
        for (i = 0; i < QMPC_NX; ++i) {
            /* term A over the entries of A that can be nonzero (a_row, a_col: the model's
               pattern, column by column, rows ascending: the full loop's order) */
            for (j = 0; j < QMPC_NX; ++j)
                W.nxt[i][j] = R(0.0);
            for (e = 0; e < QMPC_NNZ; ++e) {
                c = W.p->a_row[e];
                j = W.p->a_col[e];
                W.nxt[i][j] += W.term[i][c] * W.A[c][j];
            }
            for (j = 0; j < QMPC_NX; ++j) {
                W.nxt[i][j] = W.nxt[i][j] * T / R(k);
                if (FABS(W.nxt[i][j]) > largest)
                    largest = FABS(W.nxt[i][j]);
            }
        }
        for (i = 0; i < QMPC_NX; ++i)
            for (j = 0; j < QMPC_NX; ++j) {
                W.term[i][j] = W.nxt[i][j];
                W.Ad[i][j] += W.term[i][j];
                W.s1[i][j] += W.term[i][j] / R(k + 1);
            }
        FLOPS(2 * QMPC_NX * QMPC_NNZ + 6 * QMPC_NX * QMPC_NX);
        if (largest < W.p->series_tolerance)
            break;
    }
    for (i = 0; i < QMPC_NX; ++i)
        for (j = 0; j < QMPC_NU; ++j) {
            qmpc_real acc = R(0.0);
            for (c = 0; c < QMPC_NX; ++c)
                acc += W.s1[i][c] * W.B[c][j];
            W.Bd[i][j] = T * acc;
        }
    FLOPS(QMPC_NX * QMPC_NU * (2 * QMPC_NX + 1));
}

/* H, f of eq 32-34 in output space, the free response of the constraints' state rows
 * (condense): P_i = Cq A_d^i, blocks B_i = sum_{j<=i} P_j B_d, free P_(i+1) x + B_i u_free */
static void condense(const qmpc_real *x, const qmpc_real *u_free)
{
    const qmpc_params *p = W.p;
    int i, r, k, c, s, a, b, m;
    for (r = 0; r < QMPC_NQ; ++r)
        for (c = 0; c < QMPC_NX; ++c)
            W.prow[r][c] = p->Cq[r][c];
    for (i = 0; i < QMPC_N; ++i) {
        for (r = 0; r < QMPC_NQ; ++r) {
            for (k = 0; k < QMPC_NU; ++k) {
                qmpc_real acc = i > 0 ? W.blocks[i - 1][r][k] : R(0.0);
                for (c = 0; c < QMPC_NX; ++c)
                    acc += W.prow[r][c] * W.Bd[c][k];
                W.blocks[i][r][k] = acc;
            }
            for (c = 0; c < QMPC_NX; ++c) {
                qmpc_real acc = R(0.0);
                for (s = 0; s < QMPC_NX; ++s)
                    acc += W.prow[r][s] * W.Ad[s][c];
                W.pnext[r][c] = acc;
            }
        }
        for (r = 0; r < QMPC_NQ; ++r) {
            qmpc_real acc = R(0.0);
            for (c = 0; c < QMPC_NX; ++c) {
                W.prow[r][c] = W.pnext[r][c];
                acc += W.pnext[r][c] * x[c];
            }
            for (k = 0; k < QMPC_NU; ++k)
                acc += W.blocks[i][r][k] * u_free[k];
            W.free_resp[i][r] = acc;
            if (r < QMPC_NY)
                W.err[QMPC_NY * i + r] = acc - W.refs[i][r];
        }
        FLOPS(QMPC_NQ * (2 * QMPC_NU * QMPC_NX + 2 * QMPC_NX * QMPC_NX + 2 * QMPC_NX
                         + 2 * QMPC_NU + 1));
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

/* the whole MPC step (mpc_step): u (3,) into `u`; the QP status (-3: numerical failure) */
static int mpc_step(const qmpc_real *x, const qmpc_real *moment, qmpc_real omega_net,
                    qmpc_real u1, qmpc_real *u, int *iterations)
{
    qmpc_real u_free[QMPC_NU];
    int k, a, b, status;
    for (k = 0; k < QMPC_NU; ++k)
        u_free[k] = W.u_prev[k] + (k < 3 ? moment[k] : R(0.0));
    FLOPS(QMPC_NU);
    lpv_model(x, omega_net);
    discretize();
    condense(x, u_free);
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
