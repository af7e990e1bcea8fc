/* SIL harness of `quadmpc sil` (not part of the exported firmware code): a float64 interface
 * around qmpc_step for ctypes, whatever the exported precision, timing each call with the
 * host's monotonic clock. Compiled with the exported folder's sources into a shared library.
 */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "qmpc.h"

#define SIL_IN (1 + 12 + 4 + 9 + 1 + QMPC_N)
#define SIL_OUT (4 + 4 + 3 + 6 + 4 + 2)

int qmpc_sil_horizon(void) { return QMPC_N; }
int qmpc_sil_single(void) { return QMPC_SINGLE; }

void qmpc_sil_init(const double *state)
{
    qmpc_real s[12];
    int i;
    for (i = 0; i < 12; ++i)
        s[i] = (qmpc_real)state[i];
    qmpc_init(0, s);
}

/* in: t, state (12), rotor speeds (4), reference (9), yaw now, horizon yaws (N);
 * out: rotor speeds (4), inputs (4), attitude ref (3), disturbance (6), qp status,
 * iterations, fallback, u1 limited, elapsed ns, flops (0 unless counting) */
int qmpc_sil_step(const double *in, double *out)
{
    qmpc_real t = (qmpc_real)in[0], state[12], rotors[4], ref[9], yaw_now, yaws[QMPC_N];
    qmpc_output o;
    struct timespec a, b;
    int i, ret;
    for (i = 0; i < 12; ++i)
        state[i] = (qmpc_real)in[1 + i];
    for (i = 0; i < 4; ++i)
        rotors[i] = (qmpc_real)in[13 + i];
    for (i = 0; i < 9; ++i)
        ref[i] = (qmpc_real)in[17 + i];
    yaw_now = (qmpc_real)in[26];
    for (i = 0; i < QMPC_N; ++i)
        yaws[i] = (qmpc_real)in[27 + i];
#ifdef QMPC_COUNT_FLOPS
    qmpc_flops = 0;
#endif
    clock_gettime(CLOCK_MONOTONIC, &a);
    ret = qmpc_step(t, state, rotors, ref, yaw_now, yaws, &o);
    clock_gettime(CLOCK_MONOTONIC, &b);
    for (i = 0; i < 4; ++i) {
        out[i] = o.rotor_speeds[i];
        out[4 + i] = o.inputs[i];
    }
    for (i = 0; i < 3; ++i)
        out[8 + i] = o.attitude_ref[i];
    for (i = 0; i < 6; ++i)
        out[11 + i] = o.disturbance[i];
    out[17] = o.qp_status;
    out[18] = o.qp_iterations;
    out[19] = o.fallback;
    out[20] = o.u1_limited;
    out[21] = (double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec);
#ifdef QMPC_COUNT_FLOPS
    out[22] = (double)qmpc_flops;
#else
    out[22] = 0.0;
#endif
    return ret;
}
