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
`quadmpc export --max-iterations` overrides it).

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
