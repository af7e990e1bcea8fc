/* qmpc_qp.c: small dense algebra and the dual active-set QP.
 * A part of the engine: `quadmpc export` joins qmpc_head.c, qmpc_qp.c, qmpc_mpc.c and
 * qmpc_cascade.c into the one exported qmpc.c. */
/* ---------- small dense algebra (quadmpc._linalg) ---------- */

#if QMPC_STATE_CONSTRAINTS
static qmpc_real dot(const qmpc_real *a, const qmpc_real *b, int n)
{
    qmpc_real acc = R(0.0);
    int k;
    for (k = 0; k < n; ++k)
        acc += a[k] * b[k];
    FLOPS(2 * n);
    return acc;
}
#endif

/* lower Cholesky factor of H into L; 0 when H is not positive definite */
static int cholesky(qmpc_real H[QMPC_NV][QMPC_NV], qmpc_real L[QMPC_NV][QMPC_NV])
{
    int i, j, k;
    for (i = 0; i < QMPC_NV; ++i)
        for (j = 0; j < QMPC_NV; ++j)
            L[i][j] = R(0.0);
    for (i = 0; i < QMPC_NV; ++i) {
        for (j = 0; j <= i; ++j) {
            qmpc_real acc = H[i][j];
            for (k = 0; k < j; ++k)
                acc -= L[i][k] * L[j][k];
            if (i == j) {
                FLOPS(2 * j + 11);   /* the comparison and the square root (10) */
                if (!(acc > R(0.0)))
                    return 0;
                L[i][i] = SQRT(acc);
            } else {
                FLOPS(2 * j + 1);
                L[i][j] = acc / L[j][j];
            }
        }
    }
    return 1;
}

/* x = H^-1 b with H = L L' (x may not be b) */
static void chol_solve(qmpc_real L[QMPC_NV][QMPC_NV], const qmpc_real *b, qmpc_real *x)
{
    int i, k;
    for (i = 0; i < QMPC_NV; ++i) {
        qmpc_real acc = b[i];
        for (k = 0; k < i; ++k)
            acc -= L[i][k] * W.y[k];
        W.y[i] = acc / L[i][i];
        FLOPS(2 * i + 1);
    }
    for (i = QMPC_NV - 1; i >= 0; --i) {
        qmpc_real acc = W.y[i];
        for (k = i + 1; k < QMPC_NV; ++k)
            acc -= L[k][i] * x[k];
        x[i] = acc / L[i][i];
        FLOPS(2 * (QMPC_NV - 1 - i) + 1);
    }
}

/* b := M^-1 b by Gaussian elimination with partial pivoting, M (n x n, row stride
 * QMPC_NV) overwritten; 0 when singular (quadmpc._linalg.lu_solve) */
static int lu_solve(qmpc_real M[QMPC_NV][QMPC_NV], qmpc_real *b, int n)
{
    int c, i, k;
    for (c = 0; c < n; ++c) {
        int pivot = c;
        for (i = c + 1; i < n; ++i)
            if (FABS(M[i][c]) > FABS(M[pivot][c]))
                pivot = i;
        FLOPS(n - c);   /* the pivot's comparisons and its test against zero */
        if (M[pivot][c] == R(0.0))
            return 0;
        if (pivot != c) {
            qmpc_real t;
            for (k = 0; k < n; ++k) {
                t = M[c][k];
                M[c][k] = M[pivot][k];
                M[pivot][k] = t;
            }
            t = b[c];
            b[c] = b[pivot];
            b[pivot] = t;
        }
        for (i = c + 1; i < n; ++i) {
            qmpc_real factor = M[i][c] / M[c][c];
            for (k = c; k < n; ++k)
                M[i][k] -= factor * M[c][k];
            b[i] -= factor * b[c];
            FLOPS(2 * (n - c) + 3);
        }
    }
    for (i = n - 1; i >= 0; --i) {
        qmpc_real acc = b[i];
        for (k = i + 1; k < n; ++k)
            acc -= M[i][k] * b[k];
        b[i] = acc / M[i][i];
        FLOPS(2 * (n - 1 - i) + 1);
    }
    return 1;
}

/* ---------- the QP (quadmpc.qp_kernel.solve_qp: dual active set, Goldfarb-Idnani) ---------- */

/* Products a_i'v with the constraint rows. The rotor rows have Ac's cumulative pattern (row
 * (j, r) is Eu_r on the moves 0..j, zero after), so a_i'v = Eu_r (v_0 + ... + v_j): `prepare`
 * sums v's moves cumulatively once (into cum), `row_value` is then 2 NU - 1 operations a
 * row where the package's dot product takes 2 NV. Only rounding differs (the same terms,
 * regrouped). Rows that see the predicted state (QMPC_STATE_CONSTRAINTS) are dense: dot. */
static void prepare(const qmpc_real *v, qmpc_real cum[QMPC_N][QMPC_NU])
{
#if QMPC_STATE_CONSTRAINTS
    (void)v;
    (void)cum;
#else
    int j, m;
    for (m = 0; m < QMPC_NU; ++m)
        cum[0][m] = v[m];
    for (j = 1; j < QMPC_N; ++j)
        for (m = 0; m < QMPC_NU; ++m)
            cum[j][m] = cum[j - 1][m] + v[QMPC_NU * j + m];
    FLOPS(QMPC_NU * (QMPC_N - 1));
#endif
}

static qmpc_real row_value(int i, const qmpc_real *v, qmpc_real cum[QMPC_N][QMPC_NU])
{
#if QMPC_STATE_CONSTRAINTS
    (void)cum;
    return dot(W.Ac[i], v, QMPC_NV);
#else
    const qmpc_real *eu = W.p->Eu[i % QMPC_NR], *c = cum[i / QMPC_NR];
    qmpc_real acc = eu[0] * c[0];
    int m;
    (void)v;
    for (m = 1; m < QMPC_NU; ++m)
        acc += eu[m] * c[m];
    FLOPS(2 * QMPC_NU - 1);
    return acc;
#endif
}

static int most_violated(qmpc_real *sp)
{
    qmpc_real worst = W.p->qp_tolerance;
    int i, p = -1;
    *sp = R(0.0);
    prepare(W.x, W.cum);
    for (i = 0; i < QMPC_NC; ++i) {
        qmpc_real ax, below, above;
        if (W.active[i] != 0)
            continue;
        ax = row_value(i, W.x, W.cum);
        below = W.lower[i] - ax;
        above = ax - W.upper[i];
        FLOPS(4);   /* two differences, two comparisons */
        if (below > worst) {
            worst = below;
            p = i;
            *sp = R(1.0);
        } else if (above > worst) {
            worst = above;
            p = i;
            *sp = R(-1.0);
        }
    }
    return p;
}

/* The small systems of an active-set step, r = (N' H^-1 N)^-1 N' H^-1 n_p (into W.r) and
 * z = H^-1 n_p - H^-1 N r (into W.z), for the q active constraints; 0 when singular.
 * The package forms N' H^-1 N and N' H^-1 n_p afresh at every pass; their entries only
 * change when a constraint joins or leaves, so they are kept (W.Gq, W.col: the same
 * products, so the same numbers to rounding) and only copied here. */
static int directions(int q)
{
    int a, b, k, j;
    for (a = 0; a < q; ++a) {
        W.r[a] = W.col[a];
        for (b = 0; b < q; ++b)
            W.S[a][b] = W.Gq[a][b];
    }
    if (q > 0 && !lu_solve(W.S, W.r, q))
        return 0;
    for (j = 0; j < q; ++j)
        W.rs[j] = W.signs[j] * W.r[j];   /* a sign: exact, so the package's products */
    FLOPS(q);
    for (k = 0; k < QMPC_NV; ++k) {
        qmpc_real acc = W.hinv_np[k];
        for (j = 0; j < q; ++j)
            acc -= W.hinv_rows[W.rows[j]][k] * W.rs[j];
        W.z[k] = acc;
        FLOPS(2 * q);
    }
    return 1;
}

/* constraint p (side sp, multiplier lam_p) joins the q active ones: its row and column of
 * N' H^-1 N are N' H^-1 n_p (W.col) and n_p' H^-1 n_p, already formed */
static void join_active(int q, int p, qmpc_real sp, qmpc_real lam_p, qmpc_real np_hinv_np)
{
    int a;
    W.rows[q] = p;
    W.signs[q] = sp;
    W.lam[q] = lam_p;
    W.active[p] = sp > R(0.0) ? 1 : -1;
    for (a = 0; a < q; ++a) {
        W.Gq[q][a] = W.col[a];
        W.Gq[a][q] = W.col[a];
    }
    W.Gq[q][q] = np_hinv_np;
}

/* active constraint k_drop of the q leaves: its entries leave every kept array */
static void drop_active(int q, int k_drop)
{
    int a, j;
    W.active[W.rows[k_drop]] = 0;
    for (j = k_drop; j < q - 1; ++j) {
        W.rows[j] = W.rows[j + 1];
        W.signs[j] = W.signs[j + 1];
        W.lam[j] = W.lam[j + 1];
        W.col[j] = W.col[j + 1];
        for (a = 0; a < q; ++a)
            W.Gq[j][a] = W.Gq[j + 1][a];
    }
    for (a = 0; a < q - 1; ++a)
        for (j = k_drop; j < q - 1; ++j)
            W.Gq[a][j] = W.Gq[a][j + 1];
}

/* H^-1 a_p into W.hinv_rows[p], solved once per row (its dense row built when the rows
 * are the cumulative pattern) */
static void hinv_row(int p)
{
#if QMPC_STATE_CONSTRAINTS
    chol_solve(W.L, W.Ac[p], W.hinv_rows[p]);
#else
    int i, m;
    for (i = 0; i < QMPC_N; ++i)
        for (m = 0; m < QMPC_NU; ++m)
            W.a_p[QMPC_NU * i + m] = i <= p / QMPC_NR ? W.p->Eu[p % QMPC_NR][m] : R(0.0);
    chol_solve(W.L, W.a_p, W.hinv_rows[p]);
#endif
}

/* x (W.x) of min 0.5 x'Hx + f'x, lower <= Ac x <= upper: 1 optimal, -1 infeasible, -2 cap;
 * -3: H not positive definite or a singular system (the package raises there). The
 * unconstrained optimum's first move is kept in W.x_free: the fallback flies it. */
static int solve_qp(int *iterations)
{
    int k, j, a, q = 0, iteration;
    if (!cholesky(W.H, W.L))
        return -3;
    chol_solve(W.L, W.f, W.x);
    for (k = 0; k < QMPC_NV; ++k)
        W.x[k] = -W.x[k];
    for (k = 0; k < QMPC_NU; ++k)
        W.x_free[k] = W.x[k];
    for (k = 0; k < QMPC_NC; ++k) {
        W.active[k] = 0;
        W.known[k] = 0;
    }
    for (k = 0; k < QMPC_NV; ++k)
        W.lam[k] = R(0.0);
    for (iteration = 0; iteration < QMPC_MAX_ITERATIONS; ++iteration) {
        qmpc_real sp, b_p, lam_p = R(0.0), np_hinv_np;
        int p = most_violated(&sp);
        *iterations = iteration;
        if (p < 0)
            return 1;
        if (!W.known[p]) {
            hinv_row(p);
            W.known[p] = 1;
        }
        for (k = 0; k < QMPC_NV; ++k)
            W.hinv_np[k] = sp * W.hinv_rows[p][k];
        FLOPS(QMPC_NV);
        prepare(W.hinv_np, W.cum);   /* N' H^-1 n_p: fixed while p is tried */
        for (a = 0; a < q; ++a)
            W.col[a] = W.signs[a] * row_value(W.rows[a], W.hinv_np, W.cum);
        np_hinv_np = sp * row_value(p, W.hinv_np, W.cum);
        FLOPS(q + 1);
        b_p = sp > R(0.0) ? W.lower[p] : -W.upper[p];
        for (;;) {
            qmpc_real t1 = R(HUGE_VAL), t2 = R(HUGE_VAL), t, zn;
            int k_drop = -1, step_primal, inf1, inf2;
            if (!directions(q))
                return -3;
            for (j = 0; j < q; ++j) {
                if (W.r[j] > W.p->qp_tolerance && W.lam[j] / W.r[j] < t1) {
                    t1 = W.lam[j] / W.r[j];
                    k_drop = j;
                }
                FLOPS(4);   /* at most: a comparison, a division, a comparison, a division */
            }
            /* n_p'z relative to n_p' H^-1 n_p: the part of n_p outside span(N) */
            prepare(W.z, W.cum);
            zn = sp * row_value(p, W.z, W.cum);
            step_primal = q < QMPC_NV && zn > W.p->qp_dependence * np_hinv_np;
            FLOPS(3);
            if (step_primal) {
                prepare(W.x, W.cum);
                t2 = (b_p - sp * row_value(p, W.x, W.cum)) / zn;
                FLOPS(3);
            }
            inf1 = k_drop < 0;
            inf2 = !step_primal;
            if (inf1 && inf2)
                return -1;
            t = inf1 ? t2 : (inf2 ? t1 : (t1 < t2 ? t1 : t2));
            FLOPS(2);   /* t1 against t2, here and in the test that p joins */
            if (step_primal)
                for (k = 0; k < QMPC_NV; ++k)
                    W.x[k] += t * W.z[k];
            for (j = 0; j < q; ++j)
                W.lam[j] -= t * W.r[j];
            lam_p += t;
            FLOPS((step_primal ? 2 * QMPC_NV : 0) + 2 * q + 1);
            if (step_primal && !inf2 && (inf1 || t2 <= t1)) {   /* p joins the active set */
                join_active(q++, p, sp, lam_p, np_hinv_np);
                break;
            }
            drop_active(q--, k_drop);   /* k_drop leaves; try p again with the smaller set */
        }
    }
    *iterations = QMPC_MAX_ITERATIONS;
    return -2;
}
