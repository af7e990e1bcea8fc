/* qmpc_mpc.c: the attitude MPC: LPV model, discretization, condensing, rows.
 * A part of the engine: `quadmpc export` joins qmpc_head.c, qmpc_qp.c, qmpc_mpc.c and
 * qmpc_cascade.c into the one exported qmpc.c. */
/* ---------- the attitude MPC (quadmpc._mpc_kernel) ---------- */

/* A, G of the LPV model at z = [x, Omega] (lpv_model, or lag_model with the motor lag, as
 * their affine basis: G is constant, A changes in its scheduled entries only) */
static void lpv_model(const qmpc_real *x, qmpc_real omega_net)
{
    const qmpc_params *p = W.p;
    int i, j, e;
    for (i = 0; i < QMPC_NX; ++i) {
        for (j = 0; j < QMPC_NX; ++j)
            W.A[i][j] = p->A0[i][j];
        for (j = 0; j < QMPC_NG; ++j)
            W.G[i][j] = p->G0[i][j];
    }
    for (e = 0; e < QMPC_NAFF; ++e) {
        int k = p->aff_p[e];
        qmpc_real rho = p->sched[k] < QMPC_NX ? x[p->sched[k]] : omega_net;
        if (p->aff_v[e] != R(0.0)) {
            W.A[p->aff_i[e]][p->aff_j[e]] += rho * p->aff_v[e];
            FLOPS(2);
        }
    }
}

/* the blocks of [Phi, Gamma] into W.disc: pl_scale times a series' sum (or I), the input
 * and disturbance columns scaled by du and dd (zoh.py's placements) */
static void place_blocks(qmpc_real sums[QMPC_ZS][3][3])
{
    const qmpc_params *p = W.p;
    int i, j, e;
    for (i = 0; i < QMPC_NX; ++i)
        for (j = 0; j < QMPC_NW; ++j)
            W.disc[i][j] = R(0.0);
    for (e = 0; e < QMPC_NPL; ++e) {
        int rb = p->pl_row[e], cb = p->pl_col[e];
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) {
                qmpc_real v = p->pl_sum[e] < 0 ? (i == j ? p->pl_scale[e] : R(0.0))
                                               : p->pl_scale[e] * sums[p->pl_sum[e]][i][j];
                int col;
                if (cb < QMPC_NB) {
                    col = p->zidx[cb][j];
                } else if (cb == QMPC_NB) {
                    col = QMPC_NX + j;
                    v *= p->du[j];
                } else {
                    col = QMPC_NX + QMPC_NU + j;
                    v *= p->dd[j % (QMPC_ND > 0 ? QMPC_ND : 1)];
                }
                W.disc[p->zidx[rb][i]][col] = v;
            }
        FLOPS(18);
    }
}

/* [Phi, Gamma] = [e^(A T), int_0^T e^(A s) ds G] with T the prediction step into W.disc,
 * on the model's blocks (quadmpc/export/zoh.py: every block a power series in W T, W the
 * rate block; the package's zoh_block sums the dense series of [[A, G], [0, 0]] T, the
 * same matrix to rounding), or forward Euler for the paper's model when it asks for it
 * (discretize_attitude) */
static void discretize(void)
{
    const qmpc_params *p = W.p;
    const qmpc_real T = p->model_period;
    qmpc_real wt[3][3], term[3][3], nxt[3][3], sums[QMPC_ZS][3][3];
    int i, j, c, k, s;
    if (p->euler) {
        for (i = 0; i < QMPC_NX; ++i) {
            for (j = 0; j < QMPC_NX; ++j)
                W.disc[i][j] = (i == j ? R(1.0) : R(0.0)) + T * W.A[i][j];
            for (j = 0; j < QMPC_NG; ++j)
                W.disc[i][QMPC_NX + j] = T * W.G[i][j];
        }
        FLOPS(QMPC_NX * (2 * QMPC_NX + QMPC_NG));
        return;
    }
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j) {
            wt[i][j] = W.A[p->zidx[1][i]][p->zidx[1][j]] * T;
            term[i][j] = i == j ? R(1.0) : R(0.0);
            for (s = 0; s < QMPC_ZS; ++s)
                sums[s][i][j] = i == j ? p->zc[0][s] : R(0.0);
        }
    FLOPS(9);
    for (k = 1; k < p->zoh_terms; ++k) {   /* term = (W T)^k / k! */
        qmpc_real largest = R(0.0);
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) {
                qmpc_real acc = R(0.0);
                for (c = 0; c < 3; ++c)
                    acc += term[i][c] * wt[c][j];
                nxt[i][j] = acc / (qmpc_real)k;
                if (FABS(nxt[i][j]) > largest)
                    largest = FABS(nxt[i][j]);
            }
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) {
                term[i][j] = nxt[i][j];
                for (s = 0; s < QMPC_ZS; ++s)
                    sums[s][i][j] += p->zc[k][s] * term[i][j];
            }
        FLOPS(2 * 27 + 9 + 9 + 18 * QMPC_ZS + 1);
        if (largest < p->zoh_tolerance)
            break;
    }
    place_blocks(sums);
}

/* The step responses and the free response of eq 33 (condense, lag_predictions): P_i =
 * Cq Phi^i, blocks B_i = sum_{j<=i} P_j Gamma, free P_(i+1) x + B_i g_free (g_free: the held
 * inputs, then the disturbance). The products run over the entries of [Phi, Gamma] that can
 * be nonzero (dz_start, dz_row: column by column, rows ascending), the package's sums
 * without their zero terms. */
static void condense(const qmpc_real *x, const qmpc_real *g_free)
{
    const qmpc_params *p = W.p;
    int i, r, k, c, e;
    for (r = 0; r < QMPC_NQ; ++r)
        for (c = 0; c < QMPC_NX; ++c)
            W.prow[r][c] = p->Cq[r][c];
    for (i = 0; i < QMPC_N; ++i) {
        for (r = 0; r < QMPC_NQ; ++r) {
            for (k = 0; k < QMPC_NG; ++k) {
                qmpc_real acc = i > 0 ? W.blocks[i - 1][r][k] : R(0.0);
                for (e = p->dz_start[QMPC_NX + k]; e < p->dz_start[QMPC_NX + k + 1]; ++e)
                    acc += W.prow[r][p->dz_row[e]] * W.disc[p->dz_row[e]][QMPC_NX + k];
                W.blocks[i][r][k] = acc;
            }
            for (c = 0; c < QMPC_NX; ++c) {
                qmpc_real acc = R(0.0);
                for (e = p->dz_start[c]; e < p->dz_start[c + 1]; ++e)
                    acc += W.prow[r][p->dz_row[e]] * W.disc[p->dz_row[e]][c];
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
        FLOPS(QMPC_NQ * (2 * QMPC_NDZ + 2 * QMPC_NX + 2 * QMPC_NG + 1));
    }
}

/* H = G' W G + W_u and f = G' W err of eq 34 (cost_from_step_responses), G[i, a] =
 * B_(i-a). The output weights are Q at every step but the last, S there (checked at
 * export), so block (a, b), a >= b, d = a - b, of G' W G is
 *     sum_{j <= N-2-a} B_j' Q B_(j+d)  +  B_(N-1-a)' S B_(N-1-b):
 * a prefix sum along each block diagonal and one terminal product, where the package sums
 * over every row block i >= a (the same terms, regrouped). */
static void cost(void)
{
    const qmpc_params *p = W.p;
    const qmpc_real *q = p->w_y, *s = &p->w_y[QMPC_NY * (QMPC_N - 1)];
    qmpc_real acc[QMPC_NU][QMPC_NU];
    int i, j, r, k, m, a, d;
    for (j = 0; j < QMPC_N; ++j)
        for (r = 0; r < QMPC_NY; ++r)
            for (m = 0; m < QMPC_NU; ++m) {
                W.qb[j][r][m] = q[r] * W.blocks[j][r][m];
                W.sb[j][r][m] = s[r] * W.blocks[j][r][m];
            }
    FLOPS(2 * QMPC_N * QMPC_NY * QMPC_NU);
    for (d = 0; d < QMPC_N; ++d) {
        for (k = 0; k < QMPC_NU; ++k)
            for (m = 0; m < QMPC_NU; ++m)
                acc[k][m] = R(0.0);
        for (a = QMPC_N - 1; a >= d; --a) {
            int t = QMPC_N - 1 - a;
            for (k = 0; k < QMPC_NU; ++k)
                for (m = 0; m < QMPC_NU; ++m) {
                    qmpc_real h;
                    if (a < QMPC_N - 1)
                        for (r = 0; r < QMPC_NY; ++r)
                            acc[k][m] += W.blocks[t - 1][r][k] * W.qb[t - 1 + d][r][m];
                    h = acc[k][m];
                    for (r = 0; r < QMPC_NY; ++r)
                        h += W.blocks[t][r][k] * W.sb[t + d][r][m];
                    W.H[QMPC_NU * a + k][QMPC_NU * (a - d) + m] = h;
                    W.H[QMPC_NU * (a - d) + m][QMPC_NU * a + k] = h;
                }
            FLOPS((a < QMPC_N - 1 ? 4 : 2) * QMPC_NY * QMPC_NU * QMPC_NU);
        }
    }
    for (a = 0; a < QMPC_N; ++a)
        for (k = 0; k < QMPC_NU; ++k) {
            qmpc_real acc_f = R(0.0);
            for (i = a; i < QMPC_N; ++i)
                for (r = 0; r < QMPC_NY; ++r)
                    acc_f += (i < QMPC_N - 1 ? W.qb : W.sb)[i - a][r][k] * W.err[QMPC_NY * i + r];
            W.f[QMPC_NU * a + k] = acc_f;
            FLOPS(2 * QMPC_NY * (QMPC_N - a));
        }
    for (a = 0; a < QMPC_NV; ++a)
        W.H[a][a] += p->w_u[a];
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
        FLOPS(6 + 2 * QMPC_NU);   /* with the comparisons and the division */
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
    FLOPS(QMPC_NU + 1);
}

/* the whole MPC step (attitude_step: mpc_step, or the lag model's lag_qp_data): u (3,)
 * into `u`; the QP status (-3: numerical failure) */
static int mpc_step(const qmpc_real *x, const qmpc_real *moment, qmpc_real omega_net,
                    qmpc_real u1, qmpc_real *u, int *iterations)
{
    qmpc_real g_free[QMPC_NG];   /* the held inputs, then the disturbance (if apart) */
    int k, status;
    for (k = 0; k < QMPC_NU; ++k)
        g_free[k] = QMPC_ND > 0 ? W.u_prev[k] : W.u_prev[k] + moment[k];
    for (k = 0; k < QMPC_ND; ++k)
        g_free[QMPC_NU + k] = moment[k];
    FLOPS(QMPC_NU);
    lpv_model(x, omega_net);
    discretize();
    condense(x, g_free);
    cost();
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
    /* fallback: the unconstrained optimum's first move, scaled into the limits (the
       package solves H x = -f again by LU; the QP's start is that solution, to rounding) */
    for (k = 0; k < QMPC_NU; ++k)
        u[k] = W.u_prev[k] + W.x_free[k];
    FLOPS(QMPC_NU);
    safe_moments(u1, u);
    return status;
}
