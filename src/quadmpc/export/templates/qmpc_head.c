/* qmpc.c: the lpv-mpc-of controller step (quadmpc), generic in its sizes (qmpc.h).
 *
 * Joined from the package's templates qmpc_head.c, qmpc_qp.c, qmpc_mpc.c, qmpc_cascade.c and
 * shipped unchanged by `quadmpc export`; the numbers are in the generated qmpc_params.c.
 * Each function mirrors a compiled function of the package (named in its comment), loop
 * for loop, so float64 builds fly the package's numbers to rounding; `quadmpc sil` and
 * tests/export/test_export.py check that in the loop (1e-9 relative on the rotor commands).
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
    qmpc_real A[QMPC_NX][QMPC_NX], G[QMPC_NX][QMPC_NG];
    qmpc_real disc[QMPC_NX][QMPC_NW];     /* [Phi, Gamma] at the prediction step */
    qmpc_real blocks[QMPC_N][QMPC_NQ][QMPC_NG], free_resp[QMPC_N][QMPC_NQ];
    qmpc_real prow[QMPC_NQ][QMPC_NX], pnext[QMPC_NQ][QMPC_NX];
    qmpc_real err[QMPC_NY * QMPC_N], refs[QMPC_N][3];
    qmpc_real qb[QMPC_N][QMPC_NY][QMPC_NU], sb[QMPC_N][QMPC_NY][QMPC_NU];   /* Q B_j, S B_j */
    /* QP */
    qmpc_real H[QMPC_NV][QMPC_NV], f[QMPC_NV], Ac[QMPC_NC][QMPC_NV];
    qmpc_real lower[QMPC_NC], upper[QMPC_NC];
    qmpc_real L[QMPC_NV][QMPC_NV], x[QMPC_NV], y[QMPC_NV];
    qmpc_real hinv_rows[QMPC_NC][QMPC_NV];
    qmpc_real S[QMPC_NV][QMPC_NV], Gq[QMPC_NV][QMPC_NV], col[QMPC_NV];
    qmpc_real r[QMPC_NV], z[QMPC_NV];
    qmpc_real a_p[QMPC_NV], hinv_np[QMPC_NV], lam[QMPC_NV], signs[QMPC_NV], rs[QMPC_NV];
    qmpc_real cum[QMPC_N][QMPC_NU], x_free[QMPC_NU];   /* cumulative moves; the unconstrained first move */
    int active[QMPC_NC], rows[QMPC_NV];
    unsigned char known[QMPC_NC];
} W;
