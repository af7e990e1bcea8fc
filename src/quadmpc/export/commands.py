"""``quadmpc export`` and ``quadmpc sil``: the command-line side of :mod:`quadmpc.export`."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from quadmpc.export.build import ARM_GCC, cortex_m4f_sizes
from quadmpc.export.codegen import write_folder
from quadmpc.export.data import controller_data
from quadmpc.export.flops import CYCLES_PER_FLOP, budget_cap, worst_case_flops
from quadmpc.export.readme import budget_sentence, readme_text
from quadmpc.controllers.lpv_mpc._qp_kernel import MAX_ITERATIONS
from quadmpc.outputs.folders import prepare_out
from quadmpc.scenarios import builtin, load_scenario
from quadmpc.validation import ConfigError

PRECISIONS = ("float64", "float32")


def _scenario(arg: str):
    """A built-in scenario's name or a .toml file (as every ``quadmpc`` command reads it;
    not imported from :mod:`quadmpc.cli`, which sits a layer above)."""
    if arg.endswith(".toml") or Path(arg).is_file():
        return load_scenario(arg)
    return builtin(arg)


def export(scenario, out: Path, precision: str = "float64",
           max_iterations: int | None = None) -> dict:
    """Write ``scenario``'s lpv-mpc-of step as C into ``out``; the sizes and figures reported."""
    if precision not in PRECISIONS:
        raise ConfigError(f"--precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    data = controller_data(scenario, precision, max_iterations)
    out = prepare_out(out)
    write_folder(data, out, precision)
    memory = cortex_m4f_sizes(out)
    rate_hz = 1.0 / data.arrays["period"]  # the scenario's own loop rate
    figures = {"sizes": data.sizes, "memory": memory,
               "worst_flops": worst_case_flops(data.flop_sizes), "rate_hz": rate_hz,
               "budget_cap": budget_cap(data.flop_sizes, rate_hz=rate_hz)}
    (out / "README.md").write_text(readme_text(data, precision, figures), encoding="utf-8")
    return figures


def cmd_export(args) -> int:
    scenario = _scenario(args.scenario).with_(controller=args.controller)
    figures = export(scenario, Path(args.out), args.precision, args.max_iterations)
    s = figures["sizes"]
    print(f"wrote {args.out}/qmpc.h, qmpc.c, qmpc_params.c, README.md ({args.precision}; "
          f"N = {s['N']}, {s['NX']} states, {s['NU'] * s['N']} QP variables, "
          f"{s['NR'] * s['N']} rows, QP cap {s['MAX_ITERATIONS']})")
    memory = figures["memory"]
    if memory is None:
        print(f"{ARM_GCC} not found: no Cortex-M4F sizes")
    else:
        print(f"Cortex-M4F ({ARM_GCC} -O2): text {memory['text']} B, data {memory['data']} B, "
              f"bss {memory['bss']} B")
    budget = budget_sentence(figures["budget_cap"], figures["rate_hz"])
    print(f"worst-case FLOPs per step: {figures['worst_flops']:,} (QP cap "
          f"{s['MAX_ITERATIONS']}); {budget} (estimate, {CYCLES_PER_FLOP:g} cycles/FLOP)")
    return 0


def cmd_sil(args) -> int:
    from quadmpc.export.sil import run_sil

    folder = Path(args.exported)
    if not folder.is_dir():
        raise ConfigError(f"--exported: {folder} is not a folder")
    if shutil.which("cc") is None:
        raise ConfigError("--exported: the SIL needs the system C compiler 'cc'")
    header = folder / "qmpc.h"
    found = re.search(r'#define QMPC_CONTROLLER "([^"]+)"', header.read_text()) \
        if header.is_file() else None
    controller = found[1] if found else "lpv-mpc-of"
    scenario = _scenario(args.scenario).with_(controller=controller)
    if args.duration is not None:
        scenario = scenario.with_(duration=args.duration, steady_from=None)
    report = run_sil(scenario, folder)
    print("\n".join(report.lines()))
    if args.qemu:
        from quadmpc.export.qemu import QEMU, available, replay_on_qemu

        if not available():
            raise ConfigError(f"--qemu: needs {ARM_GCC} and {QEMU} (apt-get install "
                              f"gcc-arm-none-eabi qemu-system-arm)")
        replay = replay_on_qemu(scenario, folder)
        print(f"  {QEMU} -M netduinoplus2 (STM32F405), the recorded inputs replayed: "
              f"{replay['steps']} steps, rotor commands within {replay['difference']:.3g} "
              f"relative of the host build")
    return 0


def add_export_commands(sub, whole_number) -> None:
    """The ``export`` and ``sil`` sub-commands."""
    p = sub.add_parser("export", help="write a scenario's lpv-mpc-of (or lpv-mpc) step as "
                       "C99 for an MCU")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--controller", default="lpv-mpc-of",
                   help="the controller to export: lpv-mpc-of (default) or lpv-mpc")
    p.add_argument("--out", required=True, help="folder for the C sources")
    p.add_argument("--precision", default="float64", help="float64 (default) or float32")
    p.add_argument("--max-iterations", type=whole_number(1, 100_000), default=None,
                   help="QP iteration cap (default: the scenario's mpc.qp_max_iterations, "
                        f"{MAX_ITERATIONS} unless set; sil flies the package at the same cap)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("sil", help="fly a scenario with exported C in the loop and compare")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--exported", required=True, help="a folder written by 'quadmpc export'")
    p.add_argument("--duration", type=float, default=None, help="fly this long (s)")
    p.add_argument("--qemu", action="store_true", help="also replay the flight's inputs on an "
                   "emulated STM32F405 (qemu-system-arm -M netduinoplus2) and compare")
    p.set_defaults(func=cmd_sil)
