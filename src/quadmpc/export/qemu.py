"""The exported step on an emulated STM32F405 (``qemu-system-arm -M netduinoplus2``).

A SIL flight records every call's inputs and the host build's rotor commands; a bare-metal
program (templates/qemu_*: vector table, FPU enable, newlib's semihosting start) replays
them through the Cortex-M4F build of the same folder and prints the largest relative
difference of its rotor commands from the host's.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from quadmpc.export.build import ARM_GCC, CORTEX_M4F, sources
from quadmpc.export.codegen import template
from quadmpc.export.sil import fly_exported

QEMU = "qemu-system-arm"
_RESULT = re.compile(r"qemu: (\d+) steps, QP iterations max (\d+), largest relative "
                     r"difference from the host ([0-9.eE+-]+|nan|inf)")


def available() -> bool:
    """Whether the cross-compiler and the emulator are installed."""
    return shutil.which(ARM_GCC) is not None and shutil.which(QEMU) is not None


def _numbers(rows) -> str:
    return ",\n".join("{" + ", ".join(repr(float(x)) for x in row) + "}" for row in rows)


def recorded_header(initial_state, calls) -> str:
    """qmpc_recorded.h: the initial state, each call's inputs and the host's commands."""
    inputs = np.array([c[0] for c in calls])
    commands = np.array([c[1][:4] for c in calls])
    start = ", ".join(repr(float(x)) for x in initial_state)
    return (f"#define REC_STEPS {inputs.shape[0]}\n#define REC_IN {inputs.shape[1]}\n"
            f"static const double rec_init[12] = {{{start}}};\n"
            f"static const double rec_in[REC_STEPS][REC_IN] = {{\n{_numbers(inputs)}}};\n"
            f"static const double rec_out[REC_STEPS][4] = {{\n{_numbers(commands)}}};\n")


def replay_on_qemu(scenario, folder: Path, timeout: float = 120.0) -> dict:
    """Fly ``scenario`` in the SIL with ``folder``'s C, replay its inputs on the emulated
    STM32F405: {steps, iterations, relative difference}."""
    result, controller = fly_exported(scenario, folder, record=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        (work / "qmpc_recorded.h").write_text(
            recorded_header(result.log.state[0], controller.recorded), encoding="utf-8")
        for name in ("qemu_startup.c", "qemu_main.c", "qemu_link.ld"):
            (work / name).write_text(template(name), encoding="utf-8")
        elf = work / "replay.elf"
        subprocess.run([ARM_GCC, "-std=c99", "-O2", *CORTEX_M4F, f"-I{folder}", f"-I{work}",
                        str(work / "qemu_startup.c"), str(work / "qemu_main.c"),
                        *map(str, sources(folder)), "-T", str(work / "qemu_link.ld"),
                        "--specs=rdimon.specs", "-lm", "-o", str(elf)],
                       check=True, capture_output=True, text=True)
        done = subprocess.run([QEMU, "-M", "netduinoplus2", "-nographic", "-semihosting-config",
                               "enable=on,target=native", "-kernel", str(elf)],
                              capture_output=True, text=True, timeout=timeout, check=False)
    found = _RESULT.search(done.stdout)
    if found is None:
        raise RuntimeError(f"the qemu replay printed no result:\n{done.stdout}{done.stderr}")
    return {"steps": int(found[1]), "iterations": int(found[2]), "difference": float(found[3])}
