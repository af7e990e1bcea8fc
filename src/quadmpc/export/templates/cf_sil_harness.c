/* Firmware-in-the-loop harness of `quadmpc sil --target crazyflie` (not part of the app):
 * fills the firmware's state_t, sensorData_t and setpoint_t (floats, the firmware's units)
 * from float64 arrays and calls controllerOutOfTree as the stabilizer does, once per 1 kHz
 * tick, with one control_t kept between ticks (stabilizer.c's). Built with the app's
 * sources and quadmpc's declarations (with -fshort-enums: the firmware's enum layout).
 */
#define _POSIX_C_SOURCE 199309L
#include <string.h>
#include <time.h>

#include "qmpc.h"
#include "qmpc_cf_types.h"

static control_t control;

int qmpc_cf_sil_horizon(void) { return QMPC_N; }
int qmpc_cf_sil_single(void) { return QMPC_SINGLE; }

void qmpc_cf_sil_init(void)
{
    memset(&control, 0, sizeof control);
    controllerOutOfTreeInit();
}

static void vec3(struct qmpc_cf_vec3 *v, const double *x)
{
    v->x = (float)x[0];
    v->y = (float)x[1];
    v->z = (float)x[2];
}

/* in: tick, quaternion w x y z, position (3), world velocity (3), Euler roll pitch yaw (deg,
 * the legacy inverted pitch), gyro (3, deg/s), acc (3, g), setpoint position, velocity,
 * acceleration (3 each), yaw (deg), yaw rate (deg/s), rotor speeds (4, rad/s), 1 if they
 * are measured, the setpoint's kind (1: a position setpoint, modes absolute; 0: the null
 * setpoint, every mode disabled; 2: the supervisor's level-out of it, x and y disabled, roll
 * and pitch absolute at 0, yaw rate 0, z kept); out: thrustSi, torque (3), control mode,
 * steps so far, qp iterations, fallback, attitude ref (3), disturbance (6), u1 limited,
 * elapsed ns */
int qmpc_cf_sil_tick(const double *in, double *out)
{
    state_t state;
    sensorData_t sensors;
    setpoint_t setpoint;
    const qmpc_output *o;
    struct timespec a, b;
    float omega[4];
    int i;
    memset(&state, 0, sizeof state);
    memset(&sensors, 0, sizeof sensors);
    memset(&setpoint, 0, sizeof setpoint);
    state.attitudeQuaternion.w = (float)in[1];
    state.attitudeQuaternion.x = (float)in[2];
    state.attitudeQuaternion.y = (float)in[3];
    state.attitudeQuaternion.z = (float)in[4];
    vec3(&state.position, &in[5]);
    vec3(&state.velocity, &in[8]);
    state.attitude.roll = (float)in[11];
    state.attitude.pitch = (float)in[12];
    state.attitude.yaw = (float)in[13];
    sensors.gyro.x = (float)in[14];
    sensors.gyro.y = (float)in[15];
    sensors.gyro.z = (float)in[16];
    sensors.acc.x = (float)in[17];
    sensors.acc.y = (float)in[18];
    sensors.acc.z = (float)in[19];
    vec3(&setpoint.position, &in[20]);
    vec3(&setpoint.velocity, &in[23]);
    vec3(&setpoint.acceleration, &in[26]);
    setpoint.attitude.yaw = (float)in[29];
    setpoint.attitudeRate.yaw = (float)in[30];
    if (in[36] != 0.0)
        setpoint.mode.x = setpoint.mode.y = setpoint.mode.z = setpoint.mode.yaw = QMPC_CF_ABS;
    if (in[36] == 2.0) {   /* supervisor.c's supervisorStateWarningLevelOut */
        setpoint.mode.x = setpoint.mode.y = QMPC_CF_DISABLE;
        setpoint.mode.roll = setpoint.mode.pitch = QMPC_CF_ABS;
        setpoint.mode.yaw = QMPC_CF_VELOCITY;
        setpoint.attitude.roll = setpoint.attitude.pitch = 0.0f;
        setpoint.attitudeRate.yaw = 0.0f;
    }
    for (i = 0; i < 4; ++i)
        omega[i] = (float)in[31 + i];
    if (in[35] != 0.0)
        qmpcCfSetRotorSpeeds(omega);
    clock_gettime(CLOCK_MONOTONIC, &a);
    controllerOutOfTree(&control, &setpoint, &sensors, &state, (stabilizerStep_t)in[0]);
    clock_gettime(CLOCK_MONOTONIC, &b);
    o = (const qmpc_output *)qmpcCfLastOutput();
    out[0] = control.thrustSi;
    for (i = 0; i < 3; ++i)
        out[1 + i] = control.torque[i];
    out[4] = control.controlMode;
    out[5] = (double)qmpcCfSteps();
    out[6] = o->qp_iterations;
    out[7] = o->fallback;
    for (i = 0; i < 3; ++i)
        out[8 + i] = o->attitude_ref[i];
    for (i = 0; i < 6; ++i)
        out[11 + i] = o->disturbance[i];
    out[17] = o->u1_limited;
    out[18] = (double)(b.tv_sec - a.tv_sec) * 1e9 + (double)(b.tv_nsec - a.tv_nsec);
    return 0;
}
