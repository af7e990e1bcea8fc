/* qmpc.c: the lpv-mpc-of controller step (quadmpc), generic in its sizes (qmpc.h).
 *
 * Shipped unchanged by `quadmpc export`; the numbers are in the generated qmpc_params.c.
 * Each function mirrors a compiled function of the package (named in its comment), loop
 * for loop, so float64 builds fly the package's numbers to rounding; `quadmpc sil` and
 * tests/test_export.py check that in the loop (1e-9 relative on the rotor commands).
 * C99, static memory only, libm only. QMPC_COUNT_FLOPS builds count floating-point
 * operations (docs/export.md).
 */
#include <math.h>
#include <stddef.h>

#include "qmpc.h"

#define R(x) ((qmpc_real)(x))
#if QMPC_SINGLE
#define SQRT sqrtf
#define SIN sinf
#define COS cosf
#define TAN tanf
#define ATAN atanf
#define FABS fabsf
#define FMOD fmodf
#define NEARBYINT nearbyintf
#define COPYSIGN copysignf
#else
#define SQRT sqrt
#define SIN sin
#define COS cos
#define TAN tan
#define ATAN atan
#define FABS fabs
#define FMOD fmod
#define NEARBYINT nearbyint
#define COPYSIGN copysign
#endif
#define PI R(3.14159265358979323846)

#ifdef QMPC_COUNT_FLOPS
unsigned long qmpc_flops;
#define FLOPS(n) (qmpc_flops += (unsigned long)(n))
#else
#define FLOPS(n) ((void)0)
#endif

enum { U1 = 0, PHI_REF, THETA_REF, PHI_PREV, THETA_PREV, OUTER_TIME };

/* everything the controller keeps: in .bss, nothing on the heap */
static struct {
    const qmpc_params *p;
    long tick;
    qmpc_real memory[6], u_prev[QMPC_NU];
    qmpc_real previous[12], y_hat[6], d_hat[6];
    /* model and condensing */
    qmpc_real A[QMPC_NX][QMPC_NX], B[QMPC_NX][QMPC_NU], Ad[QMPC_NX][QMPC_NX];
    qmpc_real Bd[QMPC_NX][QMPC_NU], term[QMPC_NX][QMPC_NX], nxt[QMPC_NX][QMPC_NX];
    qmpc_real s1[QMPC_NX][QMPC_NX];
    qmpc_real blocks[QMPC_N][QMPC_NQ][QMPC_NU], free_resp[QMPC_N][QMPC_NQ];
    qmpc_real prow[QMPC_NQ][QMPC_NX], pnext[QMPC_NQ][QMPC_NX];
    qmpc_real err[QMPC_NY * QMPC_N], refs[QMPC_N][3];
    /* QP */
    qmpc_real H[QMPC_NV][QMPC_NV], f[QMPC_NV], Ac[QMPC_NC][QMPC_NV];
    qmpc_real lower[QMPC_NC], upper[QMPC_NC];
    qmpc_real L[QMPC_NV][QMPC_NV], x[QMPC_NV], y[QMPC_NV];
    qmpc_real hinv_rows[QMPC_NC][QMPC_NV];
    qmpc_real S[QMPC_NV][QMPC_NV], G[QMPC_NV][QMPC_NV], col[QMPC_NV];
    qmpc_real r[QMPC_NV], z[QMPC_NV];
    qmpc_real n_p[QMPC_NV], hinv_np[QMPC_NV], lam[QMPC_NV], signs[QMPC_NV];
    int active[QMPC_NC], rows[QMPC_NV];
    unsigned char known[QMPC_NC];
} W;

/* ---------- small dense algebra (quadmpc._linalg) ---------- */

static qmpc_real dot(const qmpc_real *a, const qmpc_real *b, int n)
{
    qmpc_real acc = R(0.0);
    int k;
    for (k = 0; k < n; ++k)
        acc += a[k] * b[k];
    FLOPS(2 * n);
    return acc;
}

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
            FLOPS(2 * j + 1);
            if (i == j) {
                if (!(acc > R(0.0)))
                    return 0;
                L[i][i] = SQRT(acc);
            } else {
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

static int most_violated(qmpc_real *sp)
{
    qmpc_real worst = W.p->qp_tolerance;
    int i, p = -1;
    *sp = R(0.0);
    for (i = 0; i < QMPC_NC; ++i) {
        qmpc_real ax;
        if (W.active[i] != 0)
            continue;
        ax = dot(W.Ac[i], W.x, QMPC_NV);
        FLOPS(2);
        if (W.lower[i] - ax > worst) {
            worst = W.lower[i] - ax;
            p = i;
            *sp = R(1.0);
        } else if (ax - W.upper[i] > worst) {
            worst = ax - W.upper[i];
            p = i;
            *sp = R(-1.0);
        }
    }
    return p;
}

/* The small systems of an active-set step, r = (N' H^-1 N)^-1 N' H^-1 n_p (into W.r) and
 * z = H^-1 n_p - H^-1 N r (into W.z), for the q active constraints; 0 when singular.
 * The package forms N' H^-1 N and N' H^-1 n_p afresh at every pass; their entries only
 * change when a constraint joins or leaves, so they are kept (W.G, W.col: the same dot
 * products, so the same numbers) and only copied here. */
static int directions(int q)
{
    int a, b, k, j;
    for (a = 0; a < q; ++a) {
        W.r[a] = W.col[a];
        for (b = 0; b < q; ++b)
            W.S[a][b] = W.G[a][b];
    }
    if (q > 0 && !lu_solve(W.S, W.r, q))
        return 0;
    for (k = 0; k < QMPC_NV; ++k) {
        qmpc_real acc = W.hinv_np[k];
        for (j = 0; j < q; ++j)
            acc -= W.signs[j] * W.hinv_rows[W.rows[j]][k] * W.r[j];
        W.z[k] = acc;
        FLOPS(3 * q);
    }
    return 1;
}

/* constraint p (side sp, multiplier lam_p) joins the q active ones: its row and column of
 * N' H^-1 N */
static void join_active(int q, int p, qmpc_real sp, qmpc_real lam_p)
{
    int a;
    W.rows[q] = p;
    W.signs[q] = sp;
    W.lam[q] = lam_p;
    W.active[p] = sp > R(0.0) ? 1 : -1;
    for (a = 0; a <= q; ++a) {
        W.G[q][a] = sp * W.signs[a] * dot(W.Ac[p], W.hinv_rows[W.rows[a]], QMPC_NV);
        W.G[a][q] = W.signs[a] * sp * dot(W.Ac[W.rows[a]], W.hinv_rows[p], QMPC_NV);
    }
    FLOPS(4 * (q + 1));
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
            W.G[j][a] = W.G[j + 1][a];
    }
    for (a = 0; a < q - 1; ++a)
        for (j = k_drop; j < q - 1; ++j)
            W.G[a][j] = W.G[a][j + 1];
}

/* x (W.x) of min 0.5 x'Hx + f'x, lower <= Ac x <= upper: 1 optimal, -1 infeasible, -2 cap;
 * -3: H not positive definite or a singular system (the package raises there) */
static int solve_qp(int *iterations)
{
    int k, j, a, q = 0, iteration;
    if (!cholesky(W.H, W.L))
        return -3;
    chol_solve(W.L, W.f, W.x);
    for (k = 0; k < QMPC_NV; ++k)
        W.x[k] = -W.x[k];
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
            chol_solve(W.L, W.Ac[p], W.hinv_rows[p]);
            W.known[p] = 1;
        }
        for (k = 0; k < QMPC_NV; ++k) {
            W.n_p[k] = sp * W.Ac[p][k];
            W.hinv_np[k] = sp * W.hinv_rows[p][k];
        }
        FLOPS(2 * QMPC_NV);
        for (a = 0; a < q; ++a)   /* N' H^-1 n_p: fixed while p is tried */
            W.col[a] = W.signs[a] * dot(W.Ac[W.rows[a]], W.hinv_np, QMPC_NV);
        FLOPS(q);
        np_hinv_np = dot(W.hinv_np, W.n_p, QMPC_NV);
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
                FLOPS(1);
            }
            /* n_p'z relative to n_p' H^-1 n_p: the part of n_p outside span(N) */
            zn = dot(W.z, W.n_p, QMPC_NV);
            step_primal = q < QMPC_NV && zn > W.p->qp_dependence * np_hinv_np;
            FLOPS(1);
            if (step_primal) {
                t2 = (b_p - dot(W.n_p, W.x, QMPC_NV)) / zn;
                FLOPS(2);
            }
            inf1 = k_drop < 0;
            inf2 = !step_primal;
            if (inf1 && inf2)
                return -1;
            t = inf1 ? t2 : (inf2 ? t1 : (t1 < t2 ? t1 : t2));
            if (step_primal)
                for (k = 0; k < QMPC_NV; ++k)
                    W.x[k] += t * W.z[k];
            for (j = 0; j < q; ++j)
                W.lam[j] -= t * W.r[j];
            lam_p += t;
            FLOPS((step_primal ? 2 * QMPC_NV : 0) + 2 * q + 1);
            if (step_primal && !inf2 && (inf1 || t2 <= t1)) {   /* p joins the active set */
                join_active(q++, p, sp, lam_p);
                break;
            }
            drop_active(q--, k_drop);   /* k_drop leaves; try p again with the smaller set */
        }
    }
    *iterations = QMPC_MAX_ITERATIONS;
    return -2;
}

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

/* [phi, theta, psi] references over the horizon, held or ramped (horizon_references) */
static void horizon_references(qmpc_real t, const qmpc_real *horizon_yaws)
{
    const qmpc_params *p = W.p;
    long tick_index = (long)NEARBYINT(t / p->period);
    int i;
    for (i = 0; i < QMPC_N; ++i) {
        qmpc_real frac = R(0.0);
        if (p->ramp)
            frac = ((qmpc_real)(tick_index + i + 1) * p->period - W.memory[OUTER_TIME])
                   / p->outer_period;
        W.refs[i][0] = W.memory[PHI_REF] + frac * (W.memory[PHI_REF] - W.memory[PHI_PREV]);
        W.refs[i][1] = W.memory[THETA_REF] + frac * (W.memory[THETA_REF] - W.memory[THETA_PREV]);
        W.refs[i][2] = horizon_yaws[i];
        FLOPS(9);
    }
}

/* [phi, phi_dot, theta, theta_dot, psi, psi_dot] of the state (mpc_state, eq 3); the
 * model's further states, if any, zero */
static void model_state(const qmpc_real *state, qmpc_real *x)
{
    qmpc_real cf = COS(state[9]), sf = SIN(state[9]);
    qmpc_real lateral = sf * state[4] + cf * state[5];
    int i;
    for (i = 0; i < QMPC_NX; ++i)
        x[i] = R(0.0);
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
    model_state(state, x);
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
