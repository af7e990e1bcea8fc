"""The README.md written into an exported folder: how firmware calls the step, and its sizes."""

from __future__ import annotations

from quadmpc import __version__
from quadmpc.export.build import CORTEX_M4F, STRICT_FLAGS
from quadmpc.export.data import ExportData
from quadmpc.export.flops import CYCLES_PER_FLOP


def budget_sentence(cap: int, rate_hz: float = 500.0) -> str:
    """What :func:`quadmpc.export.flops.budget_cap` says, in words, at the step's own
    ``rate_hz`` (the scenario's: one over the exported step's period)."""
    loop = f"the scenario's {rate_hz:g} Hz loop on a 168 MHz Cortex-M4F"
    if cap < 0:
        return (f"{loop} does not keep half its cycles at any QP cap: the step without QP "
                f"iterations, with its fallback, already takes more")
    return f"{loop} keeps half its cycles with a QP cap of at most {cap} iterations"


def _certified(figures: dict, sizes: dict) -> str:
    """The certificate's sentence (``--certificate``), or nothing."""
    from quadmpc.export.certify_export import certificate_sentence

    return certificate_sentence(figures.get("certificate"), sizes["MAX_ITERATIONS"])


def readme_text(data: ExportData, precision: str, figures: dict) -> str:
    s, memory = data.sizes, figures["memory"]
    nv, nc = s["NU"] * s["N"], s["NR"] * s["N"]
    sizes = ("not measured (arm-none-eabi-gcc was not installed at export)" if memory is None
             else f"text {memory['text']} B, data {memory['data']} B, bss {memory['bss']} B "
                  f"(`arm-none-eabi-gcc {' '.join(STRICT_FLAGS + CORTEX_M4F)}`, "
                  f"`arm-none-eabi-size`; the parameters are `const`, in text)")
    a = data.arrays
    period, step, stride = a["period"], a["model_period"], a["stride"]
    model = (f"the actuator-aware model: {s['NX']} states, the last {s['NL']} the moments the "
             f"rotors give now, which start from `rotor_speeds`" if s["NL"] else
             f"eq 25-26's {s['NX']}-state model (no motor lag)")
    return f"""# Exported {data.controller} step: {data.scenario} ({precision})

Written by `quadmpc export` (quadmpc {__version__}). Do not edit: export again.

- `qmpc.h`: sizes (horizon N = {s['N']} prediction steps of {step:g} s, {s['NX']} model
  states, {nv} QP variables, {nc} rotor-limit rows, QP iteration cap {s['MAX_ITERATIONS']}),
  types and the API. The attitude MPC predicts with {model}.
- `qmpc.c`: the engine (the same file for every export).
- `qmpc_params.c`: every number (`qmpc_exported_params`), generated from the package.

C99, static memory only (no malloc), no library but libm. Cortex-M4F: {sizes}.
Worst-case floating-point operations per step: {figures['worst_flops']:,} (QP cap
{s['MAX_ITERATIONS']}); {budget_sentence(figures['budget_cap'], figures['rate_hz'])} (an estimate at
{CYCLES_PER_FLOP:g} cycles per operation; the cap is the scenario's `mpc.qp_max_iterations`,
`quadmpc export --max-iterations` overrides it, `--certificate` takes a certified one).
{_certified(figures, s)}
## Calling it

```c
#include "qmpc.h"

qmpc_init(NULL, state);          /* every flight: the exported parameters, the first state */
/* then every {period:g} s, at t = k * {period:g} s: */
qmpc_output out;
int status = qmpc_step(t, state, rotor_speeds, reference, yaw_now, horizon_yaws, &out);
/* out.rotor_speeds (rad/s) to the motors; status QMPC_OK, QMPC_FALLBACK (the QP failed and
   the unconstrained move scaled into the rotor limits flew) or QMPC_NUMERICAL_ERROR */
```

- `state`: [u v w p q r x y z phi theta psi]: body velocity (m/s), body rates (rad/s),
  earth position (m, z up), ZYX Euler angles (rad): the estimator's output.
- `rotor_speeds`: the four rotor speeds now spinning, measured (rad/s), rotor order of the
  package: the observer's known inputs, the model's net rotor speed{
      " and the lag states' start" if s["NL"] else ""}.
- `reference`: position, velocity, acceleration (m, m/s, m/s^2, earth) at t; `yaw_now` the yaw
  reference at t; `horizon_yaws[i]` the yaw reference at the prediction instant
  t + (i + 1) {step:g} s (= (k + (i + 1) {stride}) {period:g} s).
- The position loop runs inside every {data.arrays['ratio']}th call (the first call is one).
- One instance (its state in .bss); not reentrant. Pass another `qmpc_params` (same sizes)
  to `qmpc_init` to change weights or limits without exporting again.

Build: add both `.c` files; `-std=c99 -O2` and `-lm` (with the FPU flags of your MCU). The
package checks this code in the loop: `quadmpc sil SCENARIO --exported THIS_FOLDER`.
"""


FRAMES = (
    ("firmware field", "unit, frame", "step input"),
    ("`state->attitudeQuaternion` (w, x, y, z; stored x, y, z, w)", "body to world, z up",
     "ZYX Euler angles (rad), R"),
    ("`state->velocity`", "m/s, world", "body velocity R' v"),
    ("`state->position`", "m, world, z up", "x, y, z"),
    ("`sensors->gyro`", "deg/s, body (x forward, y left, z up)", "p, q, r (rad/s)"),
    ("`setpoint->position`, `velocity`, `acceleration`", "m, m/s, m/s², world", "reference"),
    ("`setpoint->attitude.yaw`, `attitudeRate.yaw`", "deg, deg/s",
     "yaw now; the horizon's yaws at that rate"),
    ("rotor speeds", "none in the firmware", "`qmpcCfSetRotorSpeeds` (rad/s, qmpc.h's rotor "
     "order) or modelled: the commands through the vehicle's motor time constant"),
    ("`control_t` (`controlModeForceTorque`)", "N; N m, body", "U1; U2, U3, U4"),
)
"""The adapter's units and frames (README.md of a crazyflie export, docs/export.md)."""


def frames_table() -> str:
    """:data:`FRAMES` as a Markdown table."""
    rows = ["| " + " | ".join(row) + " |" for row in FRAMES]
    return "\n".join([rows[0], "|---|---|---|", *rows[1:]])


def _sizes(memory: dict | None) -> str:
    if memory is None:
        return "not built (arm-none-eabi-gcc was not installed at export)"
    return f"text {memory['text']} B, data {memory['data']} B, bss {memory['bss']} B"


def crazyflie_lines(out, figures: dict) -> list[str]:
    """What ``quadmpc export --target crazyflie`` prints about the app."""
    lines = [f"crazyflie-firmware app in {out} (controllerOutOfTree, force/torque control_t); "
             f"Cortex-M4F, own declarations: {_sizes(figures['app_memory'])}"]
    if figures["firmware"] is not None:
        lines.append(f"  against {figures['firmware']}'s headers (QUADMPC_CF_FIRMWARE): "
                     f"{_sizes(figures['firmware_memory'])}")
    return lines


def crazyflie_readme(data: ExportData, precision: str, figures: dict) -> str:
    """README.md of a ``--target crazyflie`` export: how to build and fly it."""
    a = data.arrays
    step_hz, outer_hz = round(1.0 / a["period"]), round(1.0 / a["outer_period"])
    firmware = ("" if figures["firmware"] is None else
                f"\nAgainst `{figures['firmware']}`'s own headers (`QUADMPC_CF_FIRMWARE`): "
                f"{_sizes(figures['firmware_memory'])}.\n")
    return f"""# {data.controller} for the Crazyflie: {data.scenario} ({precision})

Written by `quadmpc export --target crazyflie` (quadmpc {__version__}). Do not edit: export
again. An out-of-tree controller app for bitcraze/crazyflie-firmware (its
`examples/app_out_of_tree_controller` layout). quadmpc's files are MIT; no firmware code is in
this folder (`src/qmpc_cf_types.h` declares the few firmware types it touches, in their
layout, and checks them against the firmware's headers when built there).

## Build and flash

```
make CRAZYFLIE_BASE=/path/to/crazyflie-firmware    # the firmware with this app
make CRAZYFLIE_BASE=/path/to/crazyflie-firmware cload
```

`app-config` enables the app layer (the adapter defines its `appMain`, empty) and
`CONFIG_CONTROLLER_OOT`; select the controller at run time with the parameter
`stabilizer.controller` = `ControllerTypeOot` (6 in the firmware's `controller.h` at
2a18fc2) and fly with position setpoints (the high-level commander's take-off, go-to and
trajectories). The adapter needs x and y in `state_t`: use the Kalman estimator (or another
full-state one) with a positioning system; the complementary estimator gives no x, y.
`src/Kbuild` builds `qmpc.c`, `qmpc_params.c` and the adapter `qmpc_crazyflie.c` with
`QMPC_CF_FIRMWARE_HEADERS`.

Cortex-M4F (`arm-none-eabi-gcc {' '.join(STRICT_FLAGS + CORTEX_M4F)}`), the three
sources against quadmpc's own declarations: {_sizes(figures['app_memory'])}.
{firmware}
## What runs when

The stabilizer calls `controllerOutOfTree` every 1 kHz tick. `qmpc_step` runs on the ticks
`RATE_DO_EXECUTE({step_hz}, tick)` selects, its position loop every {a['ratio']}th step
({outer_hz} Hz), a flight starting on a tick both execute. Between steps `control_t` keeps the
last command. Output: `control_t` in `controlModeForceTorque` (`thrustSi` N, `torque` N m).
The QP cap is {data.sizes['MAX_ITERATIONS']} iterations ({figures['worst_flops']:,} operations
at most per step, {budget_sentence(figures['budget_cap'])}; an estimate).
{_certified(figures, data.sizes)}
## Frames and units

{frames_table()}

`state->attitude` (Euler, degrees, pitch inverted in the legacy CF2 frame) is not read. A
setpoint with z disabled (the null setpoint) gives zero thrust and ends the flight; in flight
an axis not absolute (the supervisor's level-out disables x and y) holds its last absolute
position, and velocity-mode setpoints are not followed. The preset's rotors spin opposite to
the firmware's M1..M4 at the same places; force/torque mode lets the firmware's own power
distribution mix (its arm length and thrust-to-torque ratio, not the preset's), but the
step's gyroscopic term keeps the preset's spins (its sign on the vehicle is not checked).

Checked on the host by `quadmpc sil SCENARIO --exported THIS_FOLDER --target crazyflie`; not
flown on a vehicle.
"""
