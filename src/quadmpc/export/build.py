"""Compiling an exported folder: the host's shared library for the SIL, the strict warning
builds, and the Cortex-M4F cross-compile with its text/data/bss.

Every compiler is an outside tool found on PATH; a missing one is reported, never fatal
(the SIL needs ``cc``; the size report needs ``arm-none-eabi-gcc``).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from quadmpc.export.codegen import SOURCES, template
from quadmpc.validation import ConfigError

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
"""The flags the exported C compiles cleanly with on gcc and clang."""
CORTEX_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
"""The Crazyflie 2.1's STM32F405: Cortex-M4 with its single-precision FPU."""
ARM_GCC, ARM_SIZE = "arm-none-eabi-gcc", "arm-none-eabi-size"


def sources(folder: Path) -> list[Path]:
    """The exported C sources in ``folder``; a ConfigError when it holds no export."""
    paths = [folder / name for name in SOURCES]
    missing = [p.name for p in paths + [folder / "qmpc.h"] if not p.is_file()]
    if missing:
        raise ConfigError(f"--exported: {folder} holds no quadmpc export "
                          f"(missing {', '.join(missing)}); run 'quadmpc export' first")
    return paths


def _run(command: list[str]) -> None:
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr.strip()}")


def shared_library(folder: Path, work: Path, compiler: str = "cc",
                   count_flops: bool = False) -> Path:
    """``folder``'s C and the SIL harness as a shared library in ``work`` (for ctypes)."""
    if shutil.which(compiler) is None:
        raise ConfigError(f"--exported: the SIL needs a C compiler ({compiler!r} not found)")
    harness = work / "sil_harness.c"
    harness.write_text(template("sil_harness.c"), encoding="utf-8")
    name = "libqmpc_flops.so" if count_flops else "libqmpc.so"
    out = work / name
    flags = ["-DQMPC_SIL"] + (["-DQMPC_COUNT_FLOPS"] if count_flops else [])
    _run([compiler, *STRICT_FLAGS, "-fPIC", "-shared", *flags, f"-I{folder}",
          *map(str, sources(folder)), str(harness), "-o", str(out), "-lm"])
    return out


def strict_compile(folder: Path, compiler: str) -> None:
    """Compile ``folder``'s sources with :data:`STRICT_FLAGS` (raises with the warnings)."""
    with tempfile.TemporaryDirectory() as work:
        for src in sources(folder):
            _run([compiler, *STRICT_FLAGS, f"-I{folder}", "-c", str(src), "-o",
                  str(Path(work) / (src.stem + ".o"))])


def cortex_m4f_sizes(folder: Path) -> dict | None:
    """text, data, bss (bytes) of ``folder``'s objects for the Cortex-M4F, summed; None
    without ``arm-none-eabi-gcc``."""
    if shutil.which(ARM_GCC) is None or shutil.which(ARM_SIZE) is None:
        return None
    with tempfile.TemporaryDirectory() as work:
        objects = []
        for src in sources(folder):
            obj = Path(work) / (src.stem + ".o")
            _run([ARM_GCC, *STRICT_FLAGS, *CORTEX_M4F, f"-I{folder}", "-c", str(src), "-o",
                  str(obj)])
            objects.append(str(obj))
        done = subprocess.run([ARM_SIZE, "-t", *objects], capture_output=True, text=True,
                              check=True)
    total = done.stdout.strip().splitlines()[-1].split()
    return {"text": int(total[0]), "data": int(total[1]), "bss": int(total[2])}
