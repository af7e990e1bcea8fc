"""The firmware types' layout, measured: ``offsetof``/``sizeof`` probes compiled to assembly.

A probe defines one ``const unsigned long`` per measured figure (the fields of
:data:`quadmpc.export.crazyflie.LAYOUT`); compiled with ``-S``, each lands in the assembly
as a ``.word`` after its label, so the target's layout is read without running target code.
Against a crazyflie-firmware checkout's ``stabilizer_types.h`` it measures the firmware;
against an export's ``qmpc_cf_types.h`` it measures quadmpc's declarations.

Recording the firmware's layout (``tests/data/crazyflie_layout.json``)::

    python -m quadmpc.export.cf_layout FIRMWARE_DIR [OUT.json]
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from quadmpc.export.build import ARM_GCC, CORTEX_M4F
from quadmpc.export.crazyflie import LAYOUT, firmware_includes

VARIANTS = {"default": (), "LOG_SEC_IMU": ("-DLOG_SEC_IMU",)}
"""Builds that change the layout: sensorData_t grows two Axis3f with LOG_SEC_IMU."""


def _symbol(name: str, field: str | None) -> str:
    """The probe's C symbol for ``name``'s offset of ``field`` (None: its sizeof)."""
    return f"qmpc_probe__{name}__{field or 'sizeof'}"


def probe_source(header: str) -> str:
    """C defining every measured offset and size of :data:`LAYOUT`.

    Parameters
    ----------
    header : str
        The header declaring the types (``#include``-d).

    Returns
    -------
    str
        The probe's C source.
    """
    lines = [f'#include "{header}"', "#include <stddef.h>"]
    for name, fields in LAYOUT.items():
        lines.append(f"const unsigned long {_symbol(name, None)} = sizeof({name});")
        lines += [f"const unsigned long {_symbol(name, f)} = offsetof({name}, {f});"
                  for f in fields]
    return "\n".join(lines) + "\n"


def parse_assembly(text: str) -> dict:
    """The layout read off a compiled probe.

    Parameters
    ----------
    text : str
        The probe's assembly (``-S``; a zero is emitted as ``.space``/``.zero``).

    Returns
    -------
    dict
        ``{type: {"sizeof": n, field: offset, ...}}`` in bytes.
    """
    found = {name: 0 if kind in ("space", "zero") else int(value) for name, kind, value in
             re.findall(r"^(qmpc_probe__\w+):\s*\n\s*\.(word|long|4byte|quad|space|zero)\s+(\d+)",
                        text, flags=re.M)}
    layout = {}
    for name, fields in LAYOUT.items():
        layout[name] = {"sizeof": int(found[_symbol(name, None)])}
        layout[name].update({f: int(found[_symbol(name, f)]) for f in fields})
    return layout


def measure(include_flags: list[str], header: str, compiler: str = ARM_GCC,
            flags: tuple = CORTEX_M4F) -> dict:
    """Every variant's layout (:data:`VARIANTS`).

    Parameters
    ----------
    include_flags : list of str
        ``-I`` flags under which ``header`` is found.
    header : str
        The header declaring the types.
    compiler : str
        The C compiler (its target's layout is measured).
    flags : tuple of str
        Its CPU flags.

    Returns
    -------
    dict
        ``{variant: layout}``, each as :func:`parse_assembly` returns it (bytes).

    Raises
    ------
    RuntimeError
        When the probe does not compile.
    """
    out = {}
    with tempfile.TemporaryDirectory() as work:
        src = Path(work) / "probe.c"
        src.write_text(probe_source(header), encoding="utf-8")
        for variant, extra in VARIANTS.items():
            asm = Path(work) / f"probe_{variant}.s"
            done = subprocess.run([compiler, "-std=gnu11", "-O2", *flags, *extra,
                                   *include_flags, "-S", str(src), "-o", str(asm)],
                                  capture_output=True, text=True, check=False)
            if done.returncode != 0:
                raise RuntimeError(f"layout probe failed:\n{done.stderr.strip()}")
            out[variant] = parse_assembly(asm.read_text(encoding="utf-8"))
    return out


def measure_firmware(firmware: Path) -> dict:
    """The layout of a firmware checkout's own types (its ``stabilizer_types.h``).

    Parameters
    ----------
    firmware : Path
        A crazyflie-firmware checkout.

    Returns
    -------
    dict
        :func:`measure`'s ``{variant: layout}`` (bytes).
    """
    return measure(firmware_includes(firmware), "stabilizer_types.h")


def measure_export(src: Path, compiler: str = ARM_GCC, flags: tuple = CORTEX_M4F) -> dict:
    """The layout of an export's declarations.

    Parameters
    ----------
    src : Path
        An export's ``src`` folder (holding ``qmpc_cf_types.h``).
    compiler : str
        The C compiler.
    flags : tuple of str
        Its flags (the host's cc needs ``-fshort-enums`` for the firmware's enums).

    Returns
    -------
    dict
        :func:`measure`'s ``{variant: layout}`` (bytes).
    """
    return measure([f"-I{src}"], "qmpc_cf_types.h", compiler, flags)


def _commit(firmware: Path) -> str:
    """The checkout's git commit (40 hex digits), or "unknown" when git cannot tell."""
    done = subprocess.run(["git", "-C", str(firmware), "rev-parse", "HEAD"],
                          capture_output=True, text=True, check=False)
    return done.stdout.strip() if done.returncode == 0 else "unknown"


def main(argv: list[str]) -> int:
    """Record a firmware's layout: ``FIRMWARE_DIR [OUT.json [COMMIT]]``.

    Parameters
    ----------
    argv : list of str
        The checkout, optionally the JSON file to write (else stdout) and the commit to
        record (else the checkout's).

    Returns
    -------
    int
        0 (the exit status).
    """
    firmware = Path(argv[0])
    version = subprocess.run([ARM_GCC, "--version"], capture_output=True, text=True,
                             check=True).stdout.splitlines()[0]
    record = {"firmware": "bitcraze/crazyflie-firmware",
              "commit": argv[2] if len(argv) > 2 else _commit(firmware),
              "compiler": f"{version} -std=gnu11 -O2 {' '.join(CORTEX_M4F)}",
              "layout": measure_firmware(firmware)}
    text = json.dumps(record, indent=1, sort_keys=False) + "\n"
    if len(argv) > 1:
        Path(argv[1]).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
