"""``quadmpc export --target crazyflie`` and its firmware-in-the-loop SIL.

One export of ``examples/crazyflie-export-fast.toml`` (500 Hz step, 100 Hz position loop,
72 ms motors, float32) is shared by the module; the flights are short (0.5 s at 1 kHz ticks).
The layout test needs no firmware: it measures quadmpc's declarations and compares them with
the offsets and sizes recorded on the firmware's own headers (tests/data).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadmpc.cli import main
from quadmpc.export.build import STRICT_FLAGS, _run
from quadmpc.export.cf_layout import VARIANTS, measure_export
from quadmpc.export.cf_sil import (FirmwareController, commander_yaw_rate, firmware_inputs,
                                   firmware_library, quaternion,
                                   run_firmware_sil)
from quadmpc.export.commands import export
from quadmpc.export.crazyflie import (APP_SOURCES, LAYOUT, OWN, app_sources, arm_build,
                                      firmware_from_environment)
from quadmpc.scenarios import load_scenario
from quadmpc.validation import ConfigError

pytestmark = pytest.mark.slow  # C builds and flights: the quick loop leaves them out

ROOT = Path(__file__).resolve().parents[2]
FAST = ROOT / "examples" / "crazyflie-export-fast.toml"
DATA = Path(__file__).resolve().parents[1] / "data"
RECORD = json.loads((DATA / "crazyflie_layout.json").read_text())
SECONDS = 0.5
TARGET_RMS = 1e-3
"""m: the firmware-in-the-loop flight's positions against the package's (the issue's)."""

needs_cc = pytest.mark.skipif(shutil.which("cc") is None, reason="no system C compiler 'cc'")
needs_arm = pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None,
                               reason="no arm-none-eabi-gcc")


def flight(start: str = "reference"):
    return load_scenario(FAST).with_(duration=SECONDS, steady_from=None, start=start)


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("cf")
    return out, export(flight(), out, target="crazyflie")


@pytest.fixture(scope="module")
def app(exported) -> Path:
    return exported[0]


def slipped(app: Path, tmp_path: Path, pattern: str, repl, count: int) -> Path:
    """A copy of the app whose adapter has ``pattern`` replaced (exactly ``count`` times)."""
    folder = tmp_path / "slipped"
    shutil.copytree(app, folder)
    adapter = folder / "src" / "qmpc_crazyflie.c"
    text, n = re.subn(pattern, repl, adapter.read_text())
    assert n == count, f"the slip {pattern!r} matched {n} times"
    adapter.write_text(text)
    return folder


def test_the_app_folder_is_a_firmware_app(app):
    assert {p.name for p in app.iterdir()} == {"Kbuild", "Makefile", "app-config", "README.md",
                                               "src"}
    assert "CONFIG_CONTROLLER_OOT=y" in (app / "app-config").read_text()
    kbuild = (app / "src" / "Kbuild").read_text()
    assert all(name.replace(".c", ".o") in kbuild for name in APP_SOURCES)
    assert "typedef float qmpc_real;" in (app / "src" / "qmpc.h").read_text()
    types = (app / "src" / "qmpc_cf_types.h").read_text()
    assert "#define QMPC_CF_STEP_HZ 500" in types and "#define QMPC_CF_OUTER_HZ 100" in types


def test_the_record_covers_every_declared_field():
    assert re.fullmatch(r"[0-9a-f]{40}", RECORD["commit"])
    for variant in VARIANTS:
        layout = RECORD["layout"][variant]
        assert {name: set(fields) - {"sizeof"} for name, fields in layout.items()} == \
            {name: set(fields) for name, fields in LAYOUT.items()}


@needs_cc
def test_the_declarations_have_the_firmwares_recorded_layout(app):
    # the firmware's arm-none-eabi-gcc packs enums in a byte (setpoint_t.mode at 121);
    # the host's cc measures the same layout with -fshort-enums
    if shutil.which("arm-none-eabi-gcc"):
        measured = measure_export(app / "src")
    else:
        measured = measure_export(app / "src", compiler="cc", flags=("-fshort-enums",))
    assert measured == RECORD["layout"]


@needs_cc
def test_a_moved_field_is_caught_by_the_layout_check(app, tmp_path):
    folder = tmp_path / "moved"
    shutil.copytree(app, folder)
    header = folder / "src" / "qmpc_cf_types.h"
    text = header.read_text()
    swapped = text.replace("float thrustSi;                  /* N */\n    float torque[3];",
                           "float torque[3];\n    float thrustSi;")
    assert swapped != text
    header.write_text(swapped)
    measured = measure_export(folder / "src", compiler="cc", flags=("-fshort-enums",))
    assert measured["default"]["control_t"] != RECORD["layout"]["default"]["control_t"]


@needs_arm
def test_the_app_builds_for_the_cortex_m4f_within_the_crazyflies_memory(exported):
    memory = exported[1]["app_memory"]   # arm_build: -Wall -Wextra -Werror, the CPU flags
    assert memory["text"] <= 64 * 1024
    assert memory["data"] + memory["bss"] <= 40 * 1024


@needs_arm
@pytest.mark.firmware
def test_the_app_builds_against_the_firmwares_own_headers(app, tmp_path):
    firmware = firmware_from_environment()
    assert arm_build(app, firmware) is not None
    folder = tmp_path / "moved"   # the compile-time checks reject a declaration moved
    shutil.copytree(app, folder)
    header = folder / "src" / "qmpc_cf_types.h"
    header.write_text(header.read_text().replace("float roll, pitch, yaw;",
                                                 "float pitch, roll, yaw;"))
    with pytest.raises(RuntimeError, match="qmpc_cf_same_attitude_t_roll"):
        arm_build(folder, firmware)


STUB_CONTROLLER_H = """/* the firmware's controller.h stood in for by quadmpc's declarations */
#define RATE_MAIN_LOOP 1000
#define RATE_DO_EXECUTE(HZ, TICK) (((TICK) % (RATE_MAIN_LOOP / (HZ))) == 0)
#define controlModeForceTorque QMPC_CF_FORCE_TORQUE
#define modeAbs QMPC_CF_ABS
#define modeDisable QMPC_CF_DISABLE
@TYPES@
void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep);
""".replace("@TYPES@", "\n".join(f"typedef {own} {name};" for name, own in OWN.items()))


@needs_cc
def test_the_app_defines_appmain_when_app_config_enables_the_app_layer(app, tmp_path):
    # app_handler.c's appTask calls appMain(): without it the firmware does not link
    if "CONFIG_APP_ENABLE=y" not in (app / "app-config").read_text():
        pytest.skip("the app layer is off")
    (tmp_path / "controller.h").write_text(STUB_CONTROLLER_H)
    defined = set()
    for path in app_sources(app):
        obj = tmp_path / (path.stem + ".o")
        _run(["cc", *STRICT_FLAGS, "-fshort-enums", "-DQMPC_CF_FIRMWARE_HEADERS",
              f"-I{tmp_path}", f"-I{app / 'src'}", "-c", str(path), "-o", str(obj)])
        names = subprocess.run(["nm", "--defined-only", str(obj)], capture_output=True,
                               text=True, check=True).stdout
        defined |= {line.split()[-1] for line in names.splitlines() if " T " in line}
    assert "appMain" in defined and "controllerOutOfTree" in defined


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_the_adapter_compiles_strictly_on_the_host(app, compiler, tmp_path):
    if shutil.which(compiler) is None:
        pytest.skip(f"no {compiler}")
    src = app / "src"
    _run([compiler, *STRICT_FLAGS, f"-I{src}", "-c", str(src / "qmpc_crazyflie.c"), "-o",
          str(tmp_path / "a.o")])


def test_a_rate_the_firmware_lacks_is_refused_before_anything_is_written(tmp_path):
    s = flight()
    s = s.with_(offset_free=replace(s.offset_free, inner_period=0.005))   # 200 Hz
    with pytest.raises(ConfigError, match="not one of the firmware's rates"):
        export(s, tmp_path, target="crazyflie")
    assert list(tmp_path.iterdir()) == []


def broken_checkout(root: Path, missing: str | None = None) -> Path:
    """A folder shaped as a firmware checkout whose controller.h does not compile."""
    for d in ("src/modules/interface/controller", "src/hal/interface",
              "src/utils/interface/lighthouse"):
        if d != missing:
            (root / d).mkdir(parents=True)
    (root / "src/modules/interface/stabilizer_types.h").write_text("#error broken\n")
    if missing != "src/modules/interface/controller":
        (root / "src/modules/interface/controller/controller.h").write_text(
            '#include "stabilizer_types.h"\n')
    return root


@needs_arm
def test_a_broken_firmware_checkout_is_one_line_naming_the_first_error(tmp_path, monkeypatch):
    monkeypatch.setenv("QUADMPC_CF_FIRMWARE", str(broken_checkout(tmp_path / "fw")))
    with pytest.raises(ConfigError) as caught:
        export(flight(), tmp_path / "out", target="crazyflie")
    message = str(caught.value)
    assert len(message.splitlines()) == 1
    assert message.startswith("QUADMPC_CF_FIRMWARE: the app does not build against")
    assert message.endswith("error: #error broken")


def test_a_checkout_without_a_header_folder_is_refused_naming_it(tmp_path, monkeypatch):
    fw = broken_checkout(tmp_path / "fw", missing="src/hal/interface")
    monkeypatch.setenv("QUADMPC_CF_FIRMWARE", str(fw))
    with pytest.raises(ConfigError, match=r"\(no src/hal/interface/\)$"):
        export(flight(), tmp_path / "out", target="crazyflie")


@needs_arm
def test_a_failing_app_build_is_one_line(tmp_path, monkeypatch):
    import quadmpc.export.crazyflie as crazyflie

    monkeypatch.setattr(crazyflie, "STRICT_FLAGS",
                        (*STRICT_FLAGS, "-include", str(tmp_path / "missing.h")))
    with pytest.raises(ConfigError) as caught:
        export(flight(), tmp_path / "out", target="crazyflie")
    message = str(caught.value)
    assert len(message.splitlines()) == 1 and "missing.h" in message


def test_an_unknown_target_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["export", str(FAST), "--target", "px4", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "quadmpc: error: --target: 'px4' is not one of c, crazyflie"


@needs_cc
def test_the_adapter_steps_on_the_firmwares_ticks_and_stops_on_a_null_setpoint(app, tmp_path):
    s = flight()
    controller = FirmwareController(firmware_library(app, tmp_path))
    controller.reset(None, None)
    ref = s.trajectory.sample(0.0)
    state = np.zeros(12)
    state[6:9], state[11] = ref.position, s.trajectory.yaw_at(0.0)
    v = firmware_inputs(state, ref, state[11], s.trajectory.yaw_rate_at(0.0))
    v[31:35], v[35] = s.model_params.hover_rotor_speed, 1.0

    def tick(n, position_setpoint=True):
        v[36] = float(position_setpoint)
        out = controller.tick(n, v)
        return int(out[5]), float(out[0]), int(out[4])   # steps, thrustSi, controlMode

    assert tick(1001)[:2] == (0, 0.0)             # not a 500 Hz tick
    assert tick(1002)[:2] == (0, 0.0)             # 500 Hz, but a flight starts at 100 Hz
    steps, thrust, mode = tick(1010)
    hover = s.model_params.mass * s.model_params.gravity
    assert steps == 1 and mode == 1 and abs(thrust - hover) < 0.1 * hover   # force/torque
    assert tick(1011) == (1, thrust, 1)            # between steps control_t is kept
    assert tick(1012)[0] == 2
    assert tick(1013, position_setpoint=False)[1:] == (0.0, 1)   # null setpoint: no thrust
    assert tick(1014)[:2] == (2, 0.0)             # waits for the next 100 Hz tick
    assert tick(1020)[0] == 1                     # a new flight


def hover_inputs(s, measured: bool = True):
    """The harness's inputs for a vehicle resting at the reference's start."""
    ref = s.trajectory.sample(0.0)
    state = np.zeros(12)
    state[6:9], state[11] = ref.position, s.trajectory.yaw_at(0.0)
    v = firmware_inputs(state, ref, state[11], s.trajectory.yaw_rate_at(0.0))
    v[31:35], v[35] = s.model_params.hover_rotor_speed, float(measured)
    return v


@needs_cc
def test_the_supervisors_level_out_keeps_the_vehicle_flying(app, tmp_path):
    # supervisor.c's level-out disables x and y but keeps z: cutting thrust would drop it
    s = flight()
    controller = FirmwareController(firmware_library(app, tmp_path))
    controller.reset(None, None)
    v = hover_inputs(s)
    hover = s.model_params.mass * s.model_params.gravity
    assert controller.tick(1000, v)[5] == 1
    v[36] = 2.0                       # level-out, the setpoint's x and y moved 5 m away
    v[20:22] += 5.0
    for n in range(1001, 1041):
        out = controller.tick(n, v)
        assert out[0] > 0.5 * hover and int(out[4]) == 1
    assert int(out[5]) == 21          # stepping on, a flight not restarted
    assert np.max(np.abs(out[8:10])) < 1e-3   # the last x, y held: no tilt towards them
    v[36] = 1.0                       # the same moved x, y as a position setpoint: tilts
    for n in range(1041, 1061):
        out = controller.tick(n, v)
    assert np.max(np.abs(out[8:10])) > 0.05
    v[36] = 0.0                       # the null setpoint (z disabled) still stops
    assert controller.tick(1061, v)[0] == 0.0


@needs_cc
def test_a_new_flight_starts_its_rotor_model_from_hover(app, tmp_path):
    s = flight()
    controller = FirmwareController(firmware_library(app, tmp_path))
    controller.reset(None, None)
    v = hover_inputs(s, measured=False)
    v[22] += 0.02                     # below the setpoint, yawed 0.3 rad, turning: the rotors
    v[1:5] = quaternion(0.0, 0.0, s.trajectory.yaw_at(0.0) + 0.3)   # part, and their net
    v[14:17] = 5.0                    # spin enters the step's gyroscopic term
    first = [controller.tick(n, v)[0:4].copy() for n in range(1000, 1005)]
    for n in range(1005, 1200):
        controller.tick(n, v)
    v[36] = 0.0
    controller.tick(1200, v)          # the null setpoint ends the flight
    v[36] = 1.0
    again = [controller.tick(n, v)[0:4].copy() for n in range(1210, 1215)]
    assert np.array_equal(again, first)


def with_wrap(app: Path, root: Path, wrap: int | None) -> FirmwareController:
    """The app's host build with QMPC_CF_WRAP_STEPS set to ``wrap`` (None: as exported)."""
    folder = root / f"wrap{wrap}"
    shutil.copytree(app, folder)
    header = folder / "src" / "qmpc_cf_types.h"
    if wrap is not None:
        text, n = re.subn(r"#define QMPC_CF_WRAP_STEPS \d+", f"#define QMPC_CF_WRAP_STEPS {wrap}",
                          header.read_text())
        assert n == 1
        header.write_text(text)
    (folder / "build").mkdir()
    controller = FirmwareController(firmware_library(folder, folder / "build"))
    controller.reset(None, None)
    return controller


@needs_cc
def test_the_steps_time_restarts_across_its_wrap_as_if_it_had_not(tmp_path):
    # the ramped horizon references use t: the 10 s wrap (5000 steps at 500 Hz) must land on
    # a position-loop sample; a build that never wraps is the reference
    s = flight()
    s = s.with_(mpc=replace(s.mpc, reference="ramp"))
    export(s, tmp_path / "ramp", target="crazyflie")
    assert "#define QMPC_CF_WRAP_STEPS 5000" in \
        (tmp_path / "ramp" / "src" / "qmpc_cf_types.h").read_text()
    wrapped, never = (with_wrap(tmp_path / "ramp", tmp_path, w) for w in (None, 10**8))
    outputs = {id(wrapped): [], id(never): []}
    for n in range(1000, 11400, 2):   # the steps' ticks, 200 past the wrap
        t = (n - 1000) * 1e-3
        ref = s.trajectory.sample(t)
        state = np.zeros(12)          # on the moving reference, level
        state[0:3], state[6:9], state[11] = ref.velocity, ref.position, s.trajectory.yaw_at(t)
        v = firmware_inputs(state, ref, state[11], s.trajectory.yaw_rate_at(t))
        v[31:35], v[35] = s.model_params.hover_rotor_speed, 1.0
        for c in (wrapped, never):
            outputs[id(c)].append(c.tick(n, v)[[0, 1, 2, 3, 5]].copy())
    a, b = np.array(outputs[id(wrapped)]), np.array(outputs[id(never)])
    assert a[-1, 4] == b[-1, 4] == 5200   # stepping on past the wrap
    torque = np.abs(b[:, 1:4]).max()
    assert torque > 1e-3 and np.abs(a[:, 0:4] - b[:, 0:4]).max() <= 1e-4 * torque


@needs_cc
def test_the_sil_samples_the_commanders_setpoint_at_100_hz_and_holds_it(app, tmp_path):
    s = flight()
    sampled = []

    class Recorded:
        def sample(self, t):
            sampled.append(round(t * 1000))
            return s.trajectory.sample(t)

        def yaw_at(self, t):
            return s.trajectory.yaw_at(t)

        def yaw_rate_at(self, t):
            return s.trajectory.yaw_rate_at(t)

    controller = FirmwareController(firmware_library(app, tmp_path))
    controller.reset(None, None)
    hover = np.full(4, s.model_params.hover_rotor_speed)
    state = np.zeros(12)
    for n in range(25):
        controller.step(n * 1e-3, state, hover, Recorded())
    assert sampled == [0, 10, 20]     # ms: the ticks RATE_DO_EXECUTE(RATE_HL_COMMANDER) takes


def test_the_commanders_yaw_rate_is_the_flat_outputs_body_rate():
    assert commander_yaw_rate(0.5, (0.0, 0.0, 0.0)) == pytest.approx(0.5)
    # tilted by a horizontal acceleration: the yaw rate times the thrust axis's z
    assert commander_yaw_rate(0.5, (9.81, 0.0, 0.0)) == pytest.approx(0.5 / np.sqrt(2))


@needs_cc
@pytest.mark.parametrize("start, measured", [("reference", True), ("takeoff", True),
                                             ("takeoff", False)])
def test_firmware_in_the_loop_flies_the_packages_flight(app, start, measured):
    # measured: the plant's rotor speeds through qmpcCfSetRotorSpeeds; else the adapter's
    # model of them (the plant's motors are the same first-order lag)
    report = run_firmware_sil(flight(start), app, measured)
    assert report.status == "ok" and report.package_status == "ok"
    assert report.ticks == round(SECONDS * 1000) and report.steps == report.ticks // 2
    assert report.position_rmse <= TARGET_RMS


SLIPS = {
    "degrees as radians": (r"(sensors->gyro\.[xyz]) \* CF_DEG", r"\1", 3),
    "z down": (r"= \(qmpc_real\)state->(position|velocity)\.z;", r"= -(qmpc_real)state->\1.z;",
               2),
    "quaternion order": (r"attitudeQuaternion\.([wxyz]);",
                         lambda m: "attitudeQuaternion." + "xyzw"["wxyz".index(m[1])] + ";", 4),
}


@needs_cc
@pytest.mark.parametrize("slip", SLIPS)
def test_a_unit_or_frame_slip_fails_the_comparison(app, slip, tmp_path):
    pattern, repl, count = SLIPS[slip]
    report = run_firmware_sil(flight("takeoff"), slipped(app, tmp_path, pattern, repl, count))
    assert report.package_status == "ok"
    assert report.status != "ok" or report.position_rmse > TARGET_RMS


@needs_cc
def test_the_sil_command_flies_the_app(app, capsys):
    assert main(["sil", str(FAST), "--exported", str(app), "--target", "crazyflie",
                 "--duration", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "100 ticks at 1 kHz, 50 steps; app flight ok, package flight ok" in out


@needs_cc
def test_the_sil_command_refuses_a_folder_without_the_app(tmp_path, capsys):
    assert main(["sil", str(FAST), "--exported", str(tmp_path), "--target", "crazyflie"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quadmpc: error: --exported:") and len(err.strip().splitlines()) == 1


def test_a_crazyflie_app_is_not_flown_as_a_plain_export(app, capsys):
    assert main(["sil", str(FAST), "--exported", str(app)]) == 2
    assert capsys.readouterr().err.strip().endswith("fly it with --target crazyflie")
