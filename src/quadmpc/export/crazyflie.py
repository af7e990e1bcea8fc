"""``quadmpc export --target crazyflie``: the exported step as a crazyflie-firmware app.

The folder is an out-of-tree app of bitcraze/crazyflie-firmware (its
``examples/app_out_of_tree_controller`` layout: ``Makefile``, ``Kbuild``, ``app-config``,
``src/Kbuild``) whose ``src/`` holds the exported step (``qmpc.h``, ``qmpc.c``,
``qmpc_params.c``), the adapter ``qmpc_crazyflie.c`` (``controllerOutOfTreeInit/Test`` and
``controllerOutOfTree``) and ``qmpc_cf_types.h``, quadmpc's own declarations of the few
firmware types the adapter touches, laid out as the firmware lays them out
(:data:`LAYOUT`; measured by :mod:`quadmpc.export.cf_layout`). No firmware code is copied:
quadmpc stays MIT. Built with ``QMPC_CF_FIRMWARE_HEADERS``, the types header includes the
firmware's ``controller.h`` instead and checks each declaration against it at compile time.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from quadmpc import __version__
from quadmpc.export.build import ARM_GCC, ARM_SIZE, CORTEX_M4F, STRICT_FLAGS, _run
from quadmpc.export.codegen import template
from quadmpc.export.data import ExportData
from quadmpc.validation import ConfigError

MAIN_LOOP_HZ = 1000
"""The stabilizer's tick (RATE_MAIN_LOOP): the adapter is called every tick."""
FIRMWARE_RATES = (1000, 500, 250, 100, 50, 25)
"""The firmware's RATE_* frequencies (``RATE_DO_EXECUTE`` takes only these)."""
WRAP_SAMPLES = 1000
"""The step's time restarts every this many position-loop samples, on one, so that it stays
small enough for float32 to resolve to ~1e-6 s (not exact: 0.002 s is no float32)."""
APP_SOURCES = ("qmpc.c", "qmpc_params.c", "qmpc_crazyflie.c")
"""The app's C sources, in ``DIR/src``."""

OWN = {"attitude_t": "struct qmpc_cf_attitude", "point_t": "struct qmpc_cf_vec3",
       "quaternion_t": "struct qmpc_cf_quaternion", "Axis3f": "struct qmpc_cf_axis3f",
       "sensorData_t": "struct qmpc_cf_sensor_data", "state_t": "struct qmpc_cf_state",
       "control_t": "struct qmpc_cf_control", "setpoint_mode_t": "struct qmpc_cf_setpoint_mode",
       "setpoint_t": "struct qmpc_cf_setpoint", "control_mode_t": "enum qmpc_cf_control_mode",
       "stab_mode_t": "enum qmpc_cf_stab_mode", "stabilizerStep_t": "uint32_t"}
"""The firmware's type names and quadmpc's declarations of them (qmpc_cf_types.h)."""
LAYOUT = {
    "attitude_t": ("timestamp", "roll", "pitch", "yaw"),
    "point_t": ("timestamp", "x", "y", "z"),
    "quaternion_t": ("x", "y", "z", "w"),
    "Axis3f": ("x", "y", "z"),
    "sensorData_t": ("acc", "gyro", "mag", "baro", "interruptTimestamp"),
    "state_t": ("attitude", "attitudeQuaternion", "position", "velocity", "acc"),
    "control_t": ("thrustSi", "torque", "controlMode"),
    "setpoint_mode_t": ("x", "y", "z", "roll", "pitch", "yaw", "quat"),
    "setpoint_t": ("timestamp", "attitude", "attitudeRate", "attitudeQuaternion", "thrust",
                   "position", "velocity", "acceleration", "jerk", "velocity_body", "mode"),
    "control_mode_t": (), "stab_mode_t": (), "stabilizerStep_t": (),
}
"""Every type the adapter touches and its fields whose offsets are declared (with sizeof)."""


def firmware_includes(firmware: Path) -> list[str]:
    """The ``-I`` flags for a crazyflie-firmware checkout's headers that controller.h needs.

    Parameters
    ----------
    firmware : Path
        A crazyflie-firmware checkout.

    Returns
    -------
    list of str
        ``-I`` flags, one per header folder.

    Raises
    ------
    ConfigError
        Naming the header folders or files the checkout lacks.
    """
    dirs = ("src/modules/interface", "src/modules/interface/controller", "src/hal/interface",
            "src/utils/interface/lighthouse")
    missing = [d + "/" for d in dirs if not (firmware / d).is_dir()]
    missing += [f for f in ("src/modules/interface/stabilizer_types.h",
                            "src/modules/interface/controller/controller.h")
                if not (firmware / f).is_file()]
    if missing:
        raise ConfigError(f"QUADMPC_CF_FIRMWARE: {firmware} is not a crazyflie-firmware "
                          f"checkout (no {', '.join(missing)})")
    return [f"-I{firmware / d}" for d in dirs]


FIRMWARE_FLAGS = ("-std=gnu11", "-Wall", "-Wextra", "-Werror", "-Wmissing-braces",
                  "-Wdouble-promotion", "-fno-strict-aliasing", "-ffunction-sections",
                  "-fdata-sections", "-Os", "-fno-math-errno", "-DQMPC_CF_FIRMWARE_HEADERS",
                  "-DCONFIG_CONTROLLER_OOT=1")
"""Against the firmware's headers: the firmware's own C dialect, warnings and optimization
(its Kbuild's KBUILD_CFLAGS and release ARCH_CFLAGS; the headers' anonymous unions are C11),
with -Wextra on top."""


def _rate(period: float, what: str) -> int:
    """``period`` (s) as one of :data:`FIRMWARE_RATES` (Hz); a ConfigError naming ``what``
    (the inner or outer loop) when it is none."""
    hz = round(1.0 / period)
    if hz not in FIRMWARE_RATES or not math.isclose(hz * period, 1.0, rel_tol=1e-9):
        raise ConfigError(f"--target crazyflie: the {what} period {period:g} s is not one of "
                          f"the firmware's rates ({', '.join(f'{r} Hz' for r in FIRMWARE_RATES)})")
    return hz


def check_rates(data: ExportData) -> tuple[int, int]:
    """The step's and its position loop's rates as firmware rates.

    Parameters
    ----------
    data : ExportData
        The exported controller (its ``period`` and ``outer_period``, s).

    Returns
    -------
    tuple of int
        (step rate, position-loop rate) in Hz, each one of :data:`FIRMWARE_RATES`.

    Raises
    ------
    ConfigError
        When either period is not one of the firmware's rates.
    """
    return _rate(data.arrays["period"], "inner"), _rate(data.arrays["outer_period"], "outer")


def firmware_checks() -> str:
    """The compile-time checks of every declaration against the firmware's headers.

    Returns
    -------
    str
        One ``QMPC_CF_SAME`` line per size and offset of :data:`LAYOUT` (C, for the types
        header's firmware branch).
    """
    lines = []
    for name, fields in LAYOUT.items():
        lines.append(f"QMPC_CF_SAME({name}_size, sizeof({name}), sizeof({OWN[name]}));")
        lines += [f"QMPC_CF_SAME({name}_{f}, offsetof({name}, {f}), offsetof({OWN[name]}, {f}));"
                  for f in fields]
    return "\n".join(lines)


def types_header(data: ExportData, scenario) -> str:
    """qmpc_cf_types.h: the declarations, the rates and the adapter's constants.

    Parameters
    ----------
    data : ExportData
        The exported controller (periods in s).
    scenario : Scenario
        Its scenario (rotor limits and hover speed in rad/s, motor time constant in s).

    Returns
    -------
    str
        The header's text.

    Raises
    ------
    ConfigError
        When a period is not a firmware rate.
    """
    a, p = data.arrays, scenario.model_params
    step_hz, outer_hz = check_rates(data)
    tau = p.motor_time_constant
    gain = 1.0 if tau <= 0.0 else -math.expm1(-a["period"] / tau)
    fills = {"SCENARIO": data.scenario, "VERSION": __version__, "STEP_HZ": str(step_hz),
             "OUTER_HZ": str(outer_hz), "RATIO": str(a["ratio"]),
             "WRAP": str(WRAP_SAMPLES * a["ratio"]), "PREDICTION": repr(float(a["model_period"])),
             "LAG_GAIN": repr(gain), "ROTOR_MIN": repr(p.rotor_min), "ROTOR_MAX": repr(p.rotor_max),
             "HOVER": repr(p.hover_rotor_speed), "CHECKS": firmware_checks()}
    text = template("qmpc_cf_types.h.in")
    for key, value in fills.items():
        text = text.replace(f"@{key}@", value)
    return text


KBUILD_TOP = "obj-y += src/\n"
APP_CONFIG = ("CONFIG_APP_ENABLE=y\nCONFIG_APP_PRIORITY=1\nCONFIG_APP_STACKSIZE=350\n"
              "CONFIG_CONTROLLER_OOT=y\n")
MAKEFILE = """# Builds the firmware with this app: make CRAZYFLIE_BASE=/path/to/crazyflie-firmware
CRAZYFLIE_BASE ?= ../crazyflie-firmware
OOT_CONFIG := $(PWD)/app-config
include $(CRAZYFLIE_BASE)/tools/make/oot.mk
"""
KBUILD_SRC = ("obj-y += qmpc.o qmpc_params.o qmpc_crazyflie.o\n"
              "ccflags-y += -DQMPC_CF_FIRMWARE_HEADERS\n")


def write_app(data: ExportData, scenario, out: Path) -> Path:
    """Write the app's files around the exported step already in ``out / 'src'``.

    Parameters
    ----------
    data : ExportData
        The exported controller.
    scenario : Scenario
        Its scenario.
    out : Path
        The app's folder (``Makefile``, ``Kbuild``, ``app-config`` go there).

    Returns
    -------
    Path
        ``out / 'src'``.
    """
    src = out / "src"
    (src / "qmpc_cf_types.h").write_text(types_header(data, scenario), encoding="utf-8")
    (src / "qmpc_crazyflie.c").write_text(template("qmpc_crazyflie.c"), encoding="utf-8")
    (src / "Kbuild").write_text(KBUILD_SRC, encoding="utf-8")
    for name, text in (("Kbuild", KBUILD_TOP), ("app-config", APP_CONFIG),
                       ("Makefile", MAKEFILE)):
        (out / name).write_text(text, encoding="utf-8")
    return src


def app_sources(folder: Path) -> list[Path]:
    """The app's C sources.

    Parameters
    ----------
    folder : Path
        A ``--target crazyflie`` export.

    Returns
    -------
    list of Path
        :data:`APP_SOURCES` in ``folder / 'src'``.

    Raises
    ------
    ConfigError
        When the folder holds no such app.
    """
    paths = [folder / "src" / name for name in APP_SOURCES]
    missing = [p.name for p in paths + [folder / "src" / "qmpc_cf_types.h"] if not p.is_file()]
    if missing:
        raise ConfigError(f"--exported: {folder} holds no crazyflie export (missing "
                          f"{', '.join(missing)}); run 'quadmpc export --target crazyflie'")
    return paths


def arm_build(folder: Path, firmware: Path | None = None) -> dict | None:
    """Compile the app for the Cortex-M4F with -Wall -Wextra -Werror.

    Parameters
    ----------
    folder : Path
        A ``--target crazyflie`` export.
    firmware : Path, optional
        A firmware checkout: build against its headers with :data:`FIRMWARE_FLAGS`
        (else against quadmpc's declarations, C99 -pedantic).

    Returns
    -------
    dict or None
        ``text``, ``data``, ``bss`` summed over the sources (bytes); None without
        ``arm-none-eabi-gcc``.

    Raises
    ------
    RuntimeError
        When a source does not compile (the command and the compiler's log).
    """
    if shutil.which(ARM_GCC) is None or shutil.which(ARM_SIZE) is None:
        return None
    src = folder / "src"
    flags = [*STRICT_FLAGS] if firmware is None else \
        [*FIRMWARE_FLAGS, *firmware_includes(Path(firmware))]
    with tempfile.TemporaryDirectory() as work:
        objects = []
        for path in app_sources(folder):
            obj = str(Path(work) / (path.stem + ".o"))
            _run([ARM_GCC, *flags, *CORTEX_M4F, f"-I{src}", "-c", str(path), "-o", obj])
            objects.append(obj)
        done = subprocess.run([ARM_SIZE, "-t", *objects], capture_output=True, text=True,
                              check=True)
    total = done.stdout.strip().splitlines()[-1].split()
    return {"text": int(total[0]), "data": int(total[1]), "bss": int(total[2])}


def firmware_from_environment() -> Path | None:
    """``QUADMPC_CF_FIRMWARE``: a crazyflie-firmware checkout to also build against.

    Returns
    -------
    Path or None
        The variable's folder; None when it is unset or empty.
    """
    value = os.environ.get("QUADMPC_CF_FIRMWARE", "").strip()
    return Path(value) if value else None
