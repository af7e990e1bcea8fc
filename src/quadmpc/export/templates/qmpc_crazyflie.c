/* qmpc_crazyflie.c: the exported quadmpc step as a crazyflie-firmware out-of-tree controller.
 *
 * Shipped unchanged by `quadmpc export SCENARIO --target crazyflie` (quadmpc, MIT). The
 * firmware's stabilizer calls controllerOutOfTree every 1 kHz tick; the step runs on the
 * ticks RATE_DO_EXECUTE(QMPC_CF_STEP_HZ, tick) selects and its position loop every
 * QMPC_CF_RATIO-th of them, started on a tick that both rates execute, so the position loop
 * runs on the firmware's POSITION_RATE ticks. Between steps control_t is left as it is (the
 * stabilizer keeps it). The output is control_t's force/torque mode: thrustSi (N) and
 * torque (N m, body x forward, y left, z up); the firmware's power distribution mixes it
 * onto M1..M4 with its own arm length and thrust-to-torque ratio.
 *
 * Units and frames in (README.md, "Frames and units"): state->attitudeQuaternion (w, x,
 * y, z fields, stored x, y, z, w; body to world, not the legacy inverted pitch) gives the
 * ZYX Euler angles and R; state->velocity (m/s, world) is rotated into the body frame;
 * state->position (m, world, z up); sensors->gyro (deg/s, body) the rates. The setpoint's
 * position, velocity, acceleration (m, m/s, m/s^2) and its yaw (deg), its yaw rate (deg/s)
 * extrapolating the yaws over the horizon. A setpoint with z disabled (the firmware's null
 * setpoint when it may not fly) stops the step: zero thrust, and the next setpoint with
 * absolute x, y and z starts a new flight. In flight, an axis whose mode is not absolute
 * holds the last absolute position setpoint of that axis at rest (the supervisor's level-out
 * disables x and y and keeps z: the vehicle hovers where it was told to be); a yaw that is
 * not absolute holds the last absolute yaw. Velocity-mode setpoints are not followed.
 */
#include <math.h>

#include "qmpc.h"
#include "qmpc_cf_types.h"

#if QMPC_SINGLE
#define CF_SQRT sqrtf
#define CF_ATAN2 atan2f
#define CF_ASIN asinf
#else
#define CF_SQRT sqrt
#define CF_ATAN2 atan2
#define CF_ASIN asin
#endif
#define CF_REAL(x) ((qmpc_real)(x))
#define CF_DEG CF_REAL(0.017453292519943295)   /* rad per degree */

static struct {
    int started;               /* a flight is on: qmpc_init ran */
    unsigned long steps;       /* qmpc_step calls since the flight started */
    int measured;              /* qmpcCfSetRotorSpeeds gave this tick's rotor speeds */
    qmpc_real omega[4];        /* rotor speeds the step gets (rad/s, qmpc.h's order) */
    qmpc_real hold[4];         /* the last absolute x, y, z (m) and yaw (rad) set */
    qmpc_output out;
} cf;

void qmpcCfSetRotorSpeeds(const float omega[4])
{
    int i;
    for (i = 0; i < 4; ++i)
        cf.omega[i] = (qmpc_real)omega[i];
    cf.measured = 1;
}

const void *qmpcCfLastOutput(void) { return &cf.out; }

unsigned long qmpcCfSteps(void) { return cf.steps; }

void controllerOutOfTreeInit(void)
{
    int i;
    cf.started = 0;
    cf.steps = 0;
    cf.measured = 0;
    for (i = 0; i < 4; ++i)
        cf.omega[i] = CF_REAL(QMPC_CF_HOVER);
}

bool controllerOutOfTreeTest(void) { return true; }

#ifdef QMPC_CF_FIRMWARE_HEADERS
/* app-config enables the app layer (as the firmware's examples/app_out_of_tree_controller
 * does), whose task calls appMain once; the controller needs no task of its own, and when
 * appMain returns the app task sleeps for ever. */
void appMain(void) {}
#endif

/* qmpc_step's state [u v w p q r x y z phi theta psi] from the firmware's estimate */
static void measured_state(const state_t *state, const sensorData_t *sensors, qmpc_real x[12])
{
    qmpc_real w = (qmpc_real)state->attitudeQuaternion.w;
    qmpc_real a = (qmpc_real)state->attitudeQuaternion.x;
    qmpc_real b = (qmpc_real)state->attitudeQuaternion.y;
    qmpc_real c = (qmpc_real)state->attitudeQuaternion.z;
    qmpc_real n = CF_SQRT(w * w + a * a + b * b + c * c), r[3][3], v[3], s;
    int i;
    w /= n;
    a /= n;
    b /= n;
    c /= n;
    r[0][0] = 1 - 2 * (b * b + c * c);
    r[0][1] = 2 * (a * b - w * c);
    r[0][2] = 2 * (a * c + w * b);
    r[1][0] = 2 * (a * b + w * c);
    r[1][1] = 1 - 2 * (a * a + c * c);
    r[1][2] = 2 * (b * c - w * a);
    r[2][0] = 2 * (a * c - w * b);
    r[2][1] = 2 * (b * c + w * a);
    r[2][2] = 1 - 2 * (a * a + b * b);
    v[0] = (qmpc_real)state->velocity.x;
    v[1] = (qmpc_real)state->velocity.y;
    v[2] = (qmpc_real)state->velocity.z;
    for (i = 0; i < 3; ++i)   /* body velocity R' v */
        x[i] = r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2];
    x[3] = (qmpc_real)sensors->gyro.x * CF_DEG;
    x[4] = (qmpc_real)sensors->gyro.y * CF_DEG;
    x[5] = (qmpc_real)sensors->gyro.z * CF_DEG;
    x[6] = (qmpc_real)state->position.x;
    x[7] = (qmpc_real)state->position.y;
    x[8] = (qmpc_real)state->position.z;
    s = -r[2][0];   /* rounding may leave it just outside [-1, 1] */
    if (s > 1)
        s = 1;
    if (s < -1)
        s = -1;
    x[9] = CF_ATAN2(r[2][1], r[2][2]);
    x[10] = CF_ASIN(s);
    x[11] = CF_ATAN2(r[1][0], r[0][0]);
}

/* reference [position, velocity, acceleration], the yaw now and at the prediction instants
 * (the setpoint's yaw rate held over the horizon); an axis not absolute holds cf.hold */
static void setpoint_reference(const setpoint_t *setpoint, qmpc_real reference[9],
                               qmpc_real *yaw_now, qmpc_real yaws[QMPC_N])
{
    const stab_mode_t modes[3] = {setpoint->mode.x, setpoint->mode.y, setpoint->mode.z};
    const float position[3] = {setpoint->position.x, setpoint->position.y, setpoint->position.z};
    const float velocity[3] = {setpoint->velocity.x, setpoint->velocity.y, setpoint->velocity.z};
    const float acceleration[3] = {setpoint->acceleration.x, setpoint->acceleration.y,
                                   setpoint->acceleration.z};
    qmpc_real rate = (qmpc_real)setpoint->attitudeRate.yaw * CF_DEG;
    int i;
    for (i = 0; i < 3; ++i) {
        if (modes[i] == (stab_mode_t)QMPC_CF_ABS) {
            cf.hold[i] = (qmpc_real)position[i];
            reference[3 + i] = (qmpc_real)velocity[i];
            reference[6 + i] = (qmpc_real)acceleration[i];
        } else {
            reference[3 + i] = reference[6 + i] = 0;
        }
        reference[i] = cf.hold[i];
    }
    if (setpoint->mode.yaw == (stab_mode_t)QMPC_CF_ABS)
        cf.hold[3] = (qmpc_real)setpoint->attitude.yaw * CF_DEG;
    else
        rate = 0;
    *yaw_now = cf.hold[3];
    for (i = 0; i < QMPC_N; ++i)
        yaws[i] = *yaw_now + rate * (qmpc_real)(i + 1) * CF_REAL(QMPC_CF_PREDICTION_PERIOD);
}

static int absolute_position(const setpoint_t *setpoint)
{
    return setpoint->mode.x == (stab_mode_t)QMPC_CF_ABS
        && setpoint->mode.y == (stab_mode_t)QMPC_CF_ABS
        && setpoint->mode.z == (stab_mode_t)QMPC_CF_ABS;
}

/* the rotor speeds the next step gets when none are measured: its commands through the
 * motors' first-order lag over one step, inside the rotors' range */
static void model_rotor_speeds(void)
{
    int i;
    for (i = 0; i < 4; ++i) {
        qmpc_real target = cf.out.rotor_speeds[i];
        if (target < CF_REAL(QMPC_CF_ROTOR_MIN))
            target = CF_REAL(QMPC_CF_ROTOR_MIN);
        if (target > CF_REAL(QMPC_CF_ROTOR_MAX))
            target = CF_REAL(QMPC_CF_ROTOR_MAX);
        cf.omega[i] += CF_REAL(QMPC_CF_LAG_GAIN) * (target - cf.omega[i]);
    }
}

static void stop(control_t *control)
{
    control->controlMode = (control_mode_t)QMPC_CF_FORCE_TORQUE;
    control->thrustSi = 0.0f;
    control->torque[0] = control->torque[1] = control->torque[2] = 0.0f;
    cf.started = 0;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep)
{
    qmpc_real x[12], reference[9], yaw_now, yaws[QMPC_N], t;
    int measured = cf.measured;
    cf.measured = 0;
    /* only the null setpoint (z disabled) cuts thrust: a flying vehicle is never dropped
     * for a setpoint that keeps z; a flight starts only on a full position setpoint */
    if (setpoint->mode.z == (stab_mode_t)QMPC_CF_DISABLE
        || (!cf.started && !absolute_position(setpoint))) {
        stop(control);
        return;
    }
    if (!QMPC_CF_EXECUTE(QMPC_CF_STEP_HZ, stabilizerStep))
        return;
    if (!cf.started && !QMPC_CF_EXECUTE(QMPC_CF_OUTER_HZ, stabilizerStep))
        return;   /* a flight starts on a position-loop tick */
    measured_state(state, sensors, x);
    if (!cf.started) {   /* a new flight: the rotor model starts from hover again */
        int i;
        qmpc_init(0, x);
        for (i = 0; i < 4 && !measured; ++i)
            cf.omega[i] = CF_REAL(QMPC_CF_HOVER);
        cf.started = 1;
        cf.steps = 0;
    }
    setpoint_reference(setpoint, reference, &yaw_now, yaws);
    /* t restarts at a position-loop sample every QMPC_CF_WRAP_STEPS steps (1000 of
     * them: 10 s at 100 Hz) so that float32 resolves it to ~1e-6 s, far below a step; it is not exact (0.002 is
     * not a float); the step uses t only rounded to its tick and as the time since its
     * position-loop sample */
    t = (qmpc_real)(cf.steps % QMPC_CF_WRAP_STEPS) / CF_REAL(QMPC_CF_STEP_HZ);
    if (qmpc_step(t, x, cf.omega, reference, yaw_now, yaws, &cf.out) == QMPC_NUMERICAL_ERROR)
        cf.out.inputs[1] = cf.out.inputs[2] = cf.out.inputs[3] = 0;
    cf.steps += 1;
    if (!measured)
        model_rotor_speeds();
    control->controlMode = (control_mode_t)QMPC_CF_FORCE_TORQUE;
    control->thrustSi = (float)cf.out.inputs[0];
    control->torque[0] = (float)cf.out.inputs[1];
    control->torque[1] = (float)cf.out.inputs[2];
    control->torque[2] = (float)cf.out.inputs[3];
}
