"""``quadmpc export`` and ``quadmpc sil``: the command-line side of :mod:`quadmpc.export`."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

from quadmpc.export.build import ARM_GCC, cortex_m4f_sizes
from quadmpc.export.codegen import write_folder
from quadmpc.export.data import DEFAULT_CONTROLLER, controller_data
from quadmpc.export.flops import CYCLES_PER_FLOP, budget_cap, worst_case_flops
from quadmpc.export.crazyflie import (arm_build, check_rates, firmware_from_environment,
                                      write_app)
from quadmpc.export.readme import (budget_sentence, crazyflie_lines, crazyflie_readme,
                                   readme_text)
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


TARGETS = ("c", "crazyflie")


def export(scenario, out: Path, precision: str | None = None,
           max_iterations: int | None = None, target: str = "c",
           certificate: str | None = None) -> dict:
    """Write ``scenario``'s lpv-mpc-of step as C into ``out``.

    Parameters
    ----------
    scenario : Scenario
        The scenario whose controller is exported.
    out : Path
        The folder to write (created; it must be empty or absent).
    precision : str, optional
        "float64" or "float32" (default: float64; float32 for ``target`` "crazyflie").
    max_iterations : int, optional
        The QP's iteration cap (default: the scenario's).
    target : str
        "c" (the step alone) or "crazyflie" (a crazyflie-firmware app, the step in
        ``out/src``).
    certificate : str, optional
        ``quadmpc certify --json``'s output for this scenario: its bound + 1 becomes the cap
        when that fits the budget and ``max_iterations`` is not given.

    Returns
    -------
    dict
        The sizes, precision, target, worst-case FLOPs, budget cap and memory figures
        (bytes) reported.

    Raises
    ------
    ConfigError
        On a bad target, precision or rate (before ``out`` is written), or a failing
        Cortex-M4F build of the app (one line).
    """
    if target not in TARGETS:
        raise ConfigError(f"--target: {target!r} is not one of {', '.join(TARGETS)}")
    precision = precision or ("float32" if target == "crazyflie" else "float64")
    if precision not in PRECISIONS:
        raise ConfigError(f"--precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    cert = None
    if certificate is not None:
        from quadmpc.export.certify_export import read_certificate

        cert = read_certificate(certificate, scenario,
                                controller_data(scenario, precision).flop_sizes)
        if max_iterations is None and cert["fits"]:
            max_iterations = cert["cap"]
    data = controller_data(scenario, precision, max_iterations)
    if target == "crazyflie":
        check_rates(data)   # before anything is written to ``out``
    out = prepare_out(out)
    step_dir = out
    if target == "crazyflie":
        step_dir = out / "src"
        step_dir.mkdir(exist_ok=True)
    write_folder(data, step_dir, precision)
    rate_hz = 1.0 / data.arrays["period"]  # the scenario's own loop rate
    figures = {"sizes": data.sizes, "precision": precision, "target": target,
               "worst_flops": worst_case_flops(data.flop_sizes), "rate_hz": rate_hz,
               "budget_cap": budget_cap(data.flop_sizes, rate_hz=rate_hz),
               "certificate": cert}
    if target == "crazyflie":
        figures.update(_crazyflie(data, scenario, out))
    figures["memory"] = cortex_m4f_sizes(step_dir)
    (step_dir / "README.md").write_text(readme_text(data, precision, figures), encoding="utf-8")
    if target == "crazyflie":
        (out / "README.md").write_text(crazyflie_readme(data, precision, figures),
                                       encoding="utf-8")
    return figures


def _crazyflie(data, scenario, out: Path) -> dict:
    """The app's files, and its Cortex-M4F builds (own declarations; with
    ``QUADMPC_CF_FIRMWARE``, also the checkout's headers)."""
    write_app(data, scenario, out)
    figures = {"firmware": firmware_from_environment(), "firmware_memory": None}
    try:
        figures["app_memory"] = arm_build(out)
    except RuntimeError as exc:
        raise ConfigError(f"--target crazyflie: the app does not build for the Cortex-M4F: "
                          f"{_first_error(str(exc))}") from None
    if figures["firmware"] is not None:
        try:
            figures["firmware_memory"] = arm_build(out, figures["firmware"])
        except RuntimeError as exc:
            raise ConfigError(f"QUADMPC_CF_FIRMWARE: the app does not build against "
                              f"{figures['firmware']}'s headers: "
                              f"{_first_error(str(exc))}") from None
    return figures


def _first_error(log: str) -> str:
    """The first line of a compiler's log that reports an error, stripped (else its last
    line): what a one-line ConfigError quotes of a failed build."""
    errors = [line.strip() for line in log.splitlines() if "error:" in line]
    lines = log.strip().splitlines()
    return errors[0] if errors else (lines[-1].strip() if lines else "no output")


def cmd_export(args) -> int:
    """``quadmpc export``: write the folder and print its figures; the exit status (0)."""
    scenario = _scenario(args.scenario).with_(controller=args.controller)
    figures = export(scenario, Path(args.out), args.precision, args.max_iterations,
                     args.target, args.certificate)
    s, precision = figures["sizes"], figures["precision"]
    where = f"{args.out}/src" if args.target == "crazyflie" else args.out
    print(f"wrote {where}/qmpc.h, qmpc.c, qmpc_params.c, README.md ({precision}; "
          f"N = {s['N']}, {s['NX']} states, {s['NU'] * s['N']} QP variables, "
          f"{s['NR'] * s['N']} rows, QP cap {s['MAX_ITERATIONS']})")
    memory = figures["memory"]
    if memory is None:
        print(f"{ARM_GCC} not found: no Cortex-M4F sizes")
    else:
        print(f"Cortex-M4F ({ARM_GCC} -O2): text {memory['text']} B, data {memory['data']} B, "
              f"bss {memory['bss']} B")
    if args.target == "crazyflie":
        print("\n".join(crazyflie_lines(args.out, figures)))
    if figures["certificate"] is not None:
        from quadmpc.export.certify_export import certificate_sentence

        print(certificate_sentence(figures["certificate"], s["MAX_ITERATIONS"]))
    budget = budget_sentence(figures["budget_cap"], figures["rate_hz"])
    print(f"worst-case FLOPs per step: {figures['worst_flops']:,} (QP cap "
          f"{s['MAX_ITERATIONS']}); {budget} (estimate, {CYCLES_PER_FLOP:g} cycles/FLOP)")
    return 0


def cmd_sil(args) -> int:
    """``quadmpc sil``: fly an exported folder in the loop and print the comparison; the
    exit status (0)."""
    folder = Path(args.exported)
    if not folder.is_dir():
        raise ConfigError(f"--exported: {folder} is not a folder")
    if args.target not in TARGETS:
        raise ConfigError(f"--target: {args.target!r} is not one of {', '.join(TARGETS)}")
    if shutil.which("cc") is None:
        raise ConfigError("--exported: the SIL needs the system C compiler 'cc'")
    step_dir = folder / "src" if args.target == "crazyflie" else folder
    if args.target == "c" and (folder / "src" / "qmpc_crazyflie.c").is_file():
        raise ConfigError(f"--exported: {folder} is a crazyflie app; fly it with "
                          f"--target crazyflie")
    header = step_dir / "qmpc.h"
    found = re.search(r'#define QMPC_CONTROLLER "([^"]+)"', header.read_text()) \
        if header.is_file() else None
    controller = found[1] if found else DEFAULT_CONTROLLER
    scenario = _scenario(args.scenario).with_(controller=controller)
    if args.duration is not None:
        scenario = scenario.with_(duration=args.duration, steady_from=None)
    if args.target == "crazyflie":
        from quadmpc.export.cf_sil import run_firmware_sil

        if args.qemu:
            raise ConfigError("--qemu: replays the plain export (--target c) only")
        print("\n".join(run_firmware_sil(scenario, folder).lines()))
        return 0
    from quadmpc.export.sil import run_sil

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


def cmd_certify(args) -> int:
    """``quadmpc certify``: print the certificate (text or ``--json``); exit status 0."""
    import json

    from quadmpc.export.certify import certify, report_lines

    out = certify(_scenario(args.scenario), args.box, args.seed, processes=args.jobs)
    print(json.dumps(out, indent=1) if args.json else "\n".join(report_lines(out)))
    return 0


def add_export_commands(sub, whole_number) -> None:
    """Add the ``export`` and ``sil`` sub-commands.

    Parameters
    ----------
    sub : argparse subparsers
        The ``quadmpc`` parser's sub-commands.
    whole_number : callable
        ``whole_number(low, high)``: the CLI's bounded integer argument type.
    """
    p = sub.add_parser("export", help="write a scenario's lpv-mpc-of (or lpv-mpc) step as "
                       "C99 for an MCU")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--controller", default=DEFAULT_CONTROLLER,
                   help="the controller to export: lpv-mpc-of (default) or lpv-mpc")
    p.add_argument("--out", required=True, help="folder for the C sources")
    p.add_argument("--precision", default=None,
                   help="float64 or float32 (default: float64; float32 for crazyflie)")
    p.add_argument("--target", default="c", help="c (default: the step alone) or crazyflie "
                   "(a crazyflie-firmware out-of-tree controller app, the step in DIR/src)")
    p.add_argument("--max-iterations", type=whole_number(1, 100_000), default=None,
                   help="QP iteration cap (default: the scenario's mpc.qp_max_iterations, "
                        f"{MAX_ITERATIONS} unless set; sil flies the package at the same cap)")
    p.add_argument("--certificate", default=None, help="the JSON 'quadmpc certify --json' "
                   "printed for this scenario: its certified bound + 1 is the QP cap when "
                   "it fits half of a 500 Hz loop at 168 MHz")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("sil", help="fly a scenario with exported C in the loop and compare")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--exported", required=True, help="a folder written by 'quadmpc export'")
    p.add_argument("--duration", type=float, default=None, help="fly this long (s)")
    p.add_argument("--target", default="c", help="c (default) or crazyflie: fly the app as "
                   "the firmware's stabilizer calls it (1 kHz ticks, firmware units)")
    p.add_argument("--qemu", action="store_true", help="also replay the flight's inputs on an "
                   "emulated STM32F405 (qemu-system-arm -M netduinoplus2) and compare")
    p.set_defaults(func=cmd_sil)

    p = sub.add_parser("certify", help="certify the exported QP's worst-case iterations over "
                       "an operating box (and the step's operations and cycles from them)")
    p.add_argument("scenario", help="a name from 'quadmpc scenarios' or a .toml file")
    p.add_argument("--box", default=None, help="a TOML file of the box (lower/upper per "
                   "parameter group, [schedule] grid; default: from the scenario, "
                   "docs/export.md)")
    p.add_argument("--jobs", type=whole_number(1, 64), default=1, help="worker processes "
                   "over the grid's points (default 1)")
    p.set_defaults(func=cmd_certify)
