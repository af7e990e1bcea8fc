/* Bare-metal replay for qemu-system-arm -M netduinoplus2 (STM32F405): the exported step on
 * inputs recorded in a SIL flight, its rotor commands compared with the host build's
 * (quadmpc.export.qemu). Output through semihosting. */
#include <stdio.h>
#include <math.h>
#include "qmpc.h"
#include "qmpc_recorded.h"

int main(void)
{
    qmpc_real s[12], state[12], rotors[4], ref[9], yaws[QMPC_N];
    qmpc_output o;
    double worst = 0.0;
    int i, k, iters = 0;
    for (i = 0; i < 12; ++i)
        s[i] = (qmpc_real)rec_init[i];
    qmpc_init(0, s);
    for (k = 0; k < REC_STEPS; ++k) {
        const double *in = rec_in[k];
        for (i = 0; i < 12; ++i) state[i] = (qmpc_real)in[1 + i];
        for (i = 0; i < 4; ++i) rotors[i] = (qmpc_real)in[13 + i];
        for (i = 0; i < 9; ++i) ref[i] = (qmpc_real)in[17 + i];
        for (i = 0; i < QMPC_N; ++i) yaws[i] = (qmpc_real)in[27 + i];
        qmpc_step((qmpc_real)in[0], state, rotors, ref, (qmpc_real)in[26], yaws, &o);
        if (o.qp_iterations > iters) iters = o.qp_iterations;
        for (i = 0; i < 4; ++i) {
            double d = fabs((double)o.rotor_speeds[i] - rec_out[k][i]) / fabs(rec_out[k][i]);
            if (d > worst) worst = d;
        }
    }
    printf("qemu: %d steps, QP iterations max %d, largest relative difference from the host %.3e\n",
           REC_STEPS, iters, worst);
    return 0;
}
