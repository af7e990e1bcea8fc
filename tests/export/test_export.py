"""The exported C step (quadmpc.export) flown in the loop against the package's own step.

Every flight is short (5 s) to keep the suite fast; the host's ``cc`` compiles the SIL
library, gcc and clang the strict builds, arm-none-eabi-gcc the Cortex-M4F one (each test
that needs a missing compiler is skipped, and says so).
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from quadmpc.controllers.lpv_mpc._cascade_kernel import mpc_state
from quadmpc.controllers.lpv_mpc._attitude_mpc_kernel import lpv_model, qp_data
from quadmpc.model.linearization import discretize
from quadmpc.controllers.lpv_mpc.attitude_mpc import (OUTPUT_MATRIX, prediction_matrices,
                                  rotor_constraint_bounds)
from quadmpc.cli import main
from quadmpc.export import qemu
from quadmpc.export.build import cortex_m4f_sizes, shared_library, strict_compile
from quadmpc.export.codegen import write_folder
from quadmpc.export.data import ExportData, controller_data
from quadmpc.export.flops import budget_cap, budget_flops, step_bound, worst_case_flops
from quadmpc.export.sil import ExportedStep, fly_exported, run_sil
from quadmpc.model.mixer import net_rotor_speed
from quadmpc.model.dynamics import plant_constants
from quadmpc.controllers.registry import make_controller
from quadmpc.scenarios import builtin, load_scenario, simulate

pytestmark = pytest.mark.slow  # flights, C builds, casadi: the quick loop leaves them out

ROOT = Path(__file__).resolve().parents[2]
CRAZYFLIE = ROOT / "examples" / "crazyflie-export.toml"
CRAZYFLIE_500HZ = ROOT / "examples" / "crazyflie-export-fast.toml"
SECONDS = 5.0

needs_cc = pytest.mark.skipif(shutil.which("cc") is None,
                              reason="no C compiler 'cc' (apt-get install gcc)")


def scenario(name: str):
    """``name``'s lpv-mpc-of at its defaults (the actuator-aware step) without the agile
    preview and large-angle model (the export has neither), or: ``crazyflie``
    (its 72 ms motor lag in the plant, its QP cap of 8), ``crazyflie-takeoff`` (the same from
    the ground: steps that need more iterations than the cap fall back), ``crazyflie-500hz``
    (inner period 2 ms, outer 10 ms), ``circle-paper-model`` (``motor_model = false``: the
    6-state model inside lpv-mpc-of)."""
    files = {"crazyflie": CRAZYFLIE, "crazyflie-500hz": CRAZYFLIE_500HZ,
             "crazyflie-takeoff": CRAZYFLIE}
    base = load_scenario(files[name]) if name in files else builtin(
        name.removesuffix("-paper-model"))
    base = base.with_(controller="lpv-mpc-of", duration=SECONDS, steady_from=None,
                      offset_free=replace(base.offset_free, preview=False,
                                          large_angle_model=False))
    if name == "crazyflie-takeoff":
        base = base.with_(start="takeoff", duration=1.0)
    if name.endswith("-paper-model"):
        base = base.with_(offset_free=replace(base.offset_free, motor_model=False))
    return base


def samples(s) -> int:
    return round(s.duration / make_controller(s).sample_time)


def exported(s, folder: Path, precision: str = "float64", **options) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    write_folder(controller_data(s, precision, **options), folder, precision)
    return folder


FLOWN = ("circle", "circle-disturbed", "helix", "helix-disturbed", "crazyflie",
         "crazyflie-500hz", "helix-takeoff", "crazyflie-takeoff", "circle-paper-model")
"""The paper's four, the Crazyflie preset with its motor lag at 50 and at 500 Hz, a take-off
whose QP iterates (rotor limits bind: up to 32 active-set iterations a step), the Crazyflie's
take-off at its cap of 8 (the fallback flies), and the 6-state model inside lpv-mpc-of."""


@needs_cc
@pytest.mark.parametrize("name", FLOWN)
def test_float64_export_flies_the_packages_numbers(name, tmp_path):
    report = run_sil(scenario(name), exported(scenario(name), tmp_path))
    assert report.status == report.package_status == "ok"
    assert report.samples == samples(scenario(name))
    assert report.step_relative < 1e-9          # same measurements, every sample
    peak = 1e-9 * scenario(name).params.rotor_max
    assert report.rotor_difference < peak        # closed loop against the package's flight
    assert report.position_difference < 1e-9
    if name == "helix-takeoff":
        assert report.max_iterations > 8          # the rotor rows were active
    if name == "crazyflie-takeoff":
        assert report.max_iterations == 8 and report.fallbacks > 0   # the cap bound


@needs_cc
@pytest.mark.parametrize("name", FLOWN)
def test_float32_export_flies_close_to_the_package(name, tmp_path):
    """Single precision: the flight succeeds, its positions within 1e-4 m RMS of the
    package's (measured: below 1e-6 m), its commands within 1e-3 relative (measured: at
    most 4e-5, on the take-off)."""
    report = run_sil(scenario(name), exported(scenario(name), tmp_path, "float32"))
    assert report.status == "ok"
    assert report.position_rmse < 1e-4
    assert report.step_relative < 1e-3
    assert report.step_relative > 1e-9          # it is single precision


CHANGES = {
    "horizon": lambda s: s.with_(offset_free=replace(s.offset_free, horizon_time=0.14)),
    "prediction step": lambda s: s.with_(offset_free=replace(s.offset_free,
                                                             prediction_period=0.04)),
    "motor lag": lambda s: s.with_(params=replace(s.params, motor_time_constant=0.03)),
    "weights": lambda s: s.with_(offset_free=replace(s.offset_free,
                                                     attitude_q=(100.0, 100.0, 10.0))),
    "vehicle": lambda s: s.with_(params=replace(s.params, mass=0.8, ixx=0.005)),
}


@needs_cc
@pytest.mark.parametrize("change", CHANGES)
def test_a_changed_setting_changes_the_exported_code(change, tmp_path):
    base = scenario("helix-takeoff")
    changed = CHANGES[change](base)
    before, _ = fly_exported(base, exported(base, tmp_path / "base"))
    report = run_sil(changed, exported(changed, tmp_path / "changed"))
    after, _ = fly_exported(changed, tmp_path / "changed")
    assert report.status == "ok" and report.step_relative < 1e-9
    if change == "horizon":
        assert "#define QMPC_N 7 " in (tmp_path / "changed" / "qmpc.h").read_text()
    assert np.max(np.abs(after.log.rotor_speeds - before.log.rotor_speeds)) > 1.0   # rad/s


@needs_cc
def test_counted_flops_stay_below_the_bound(tmp_path):
    """A counting build's operations per step never exceed the analytic bound at the
    iterations the QP took (the worst case of docs/export.md is that bound at the cap)."""
    s = scenario("helix-takeoff")
    folder = exported(s, tmp_path)
    result, controller = fly_exported(s, folder, count_flops=True)
    sizes = controller_data(s).flop_sizes
    counted = np.array(controller.record.flops)
    bound = [step_bound(sizes, k, not fell) for k, fell in
             zip(controller.record.iterations, result.log.fallback)]
    assert counted.min() > 0 and max(controller.record.iterations) > 8
    assert np.all(counted <= bound)
    assert np.max(counted / bound) > 0.5          # and the bound is not loose by far


@needs_cc
def test_the_crazyflie_export_fits_half_a_500hz_loop(tmp_path):
    """At the preset's real-vehicle defaults (float32, its QP cap) the worst-case operations
    per step fit half the cycles of a 500 Hz loop on a 168 MHz Cortex-M4F (an estimate at
    ``flops.CYCLES_PER_FLOP``), and a counting build's take-off, whose QP would iterate 31
    times uncapped, stays below that worst case at every step and flies."""
    data = controller_data(load_scenario(CRAZYFLIE), "float32")
    sizes = data.flop_sizes
    assert sizes["MAX_ITERATIONS"] == load_scenario(CRAZYFLIE).mpc.qp_max_iterations
    assert sizes["MAX_ITERATIONS"] == budget_cap(sizes) > 0
    worst = worst_case_flops(sizes)
    assert worst <= budget_flops() == pytest.approx(56_000)
    assert worst_case_flops(sizes, sizes["MAX_ITERATIONS"] + 1) > budget_flops()
    s = scenario("crazyflie-takeoff")
    result, controller = fly_exported(s, exported(s, tmp_path, "float32"), count_flops=True)
    assert result.status == "ok" and result.log.fallback.sum() > 0
    assert max(controller.record.iterations) == sizes["MAX_ITERATIONS"]
    assert max(controller.record.flops) <= worst
    uncapped = simulate(s.with_(mpc=replace(s.mpc, qp_max_iterations=200)))
    assert uncapped.log.fallback.sum() == 0
    gap = np.abs(result.log.state[:, 6:9] - uncapped.log.state[:, 6:9]).max()
    assert 1e-6 < gap < 0.1                      # m: the fallbacks change the take-off a little


@needs_cc
def test_a_small_iteration_cap_falls_back_and_still_flies(tmp_path):
    s = scenario("helix-takeoff")
    result, controller = fly_exported(s, exported(s, tmp_path, max_iterations=2))
    assert result.status == "ok"
    assert result.log.fallback.sum() > 0                 # the cap bound and the fallback flew
    assert max(controller.record.iterations) == 2


@pytest.mark.parametrize("compiler", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_strict_warnings_compile(compiler, precision, tmp_path):
    if shutil.which(compiler) is None:
        pytest.skip(f"{compiler} not installed (apt-get install {compiler})")
    strict_compile(exported(scenario("crazyflie"), tmp_path, precision), compiler)


def test_cortex_m4f_build_meets_the_crazyflie_targets(tmp_path):
    sizes = cortex_m4f_sizes(exported(scenario("crazyflie"), tmp_path, "float32"))
    if sizes is None:
        pytest.skip("arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi "
                    "libnewlib-arm-none-eabi)")
    assert sizes["data"] + sizes["bss"] <= 32 * 1024
    assert sizes["text"] <= 64 * 1024


@needs_cc
@pytest.mark.skipif(not qemu.available(), reason="no arm-none-eabi-gcc or qemu-system-arm "
                    "(apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)")
def test_the_step_replayed_on_an_emulated_stm32f405_gives_the_hosts_commands(tmp_path):
    """The Cortex-M4F float64 build (soft double) on qemu's netduinoplus2, on the inputs of a
    take-off whose QP iterates: the host's rotor commands to 1e-9 relative."""
    s = scenario("crazyflie").with_(start="takeoff", duration=1.0)
    replay = qemu.replay_on_qemu(s, exported(s, tmp_path))
    assert replay["steps"] == round(1.0 / make_controller(s).sample_time)
    assert replay["iterations"] > 0
    assert replay["difference"] < 1e-9


def test_only_lpv_mpc_of_is_exported(tmp_path, capsys):
    assert main(["export", "circle", "--controller", "lqr", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == \
        "quadmpc: error: --controller: only lpv-mpc-of and lpv-mpc can be exported, got lqr"
    assert not any(tmp_path.iterdir())


def test_sil_refuses_a_folder_without_an_export(tmp_path, capsys):
    assert main(["sil", "circle", "--exported", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quadmpc: error: --exported:") and len(err.strip().splitlines()) == 1


def test_sil_refuses_a_folder_exported_from_other_settings(tmp_path, capsys):
    s = scenario("circle")
    exported(s.with_(offset_free=replace(s.offset_free, horizon_time=0.1)), tmp_path / "c")
    toml = tmp_path / "circle.toml"  # the circle as scenario() exports it (no agile preview)
    toml.write_text('base = "circle"\ncontroller = "lpv-mpc-of"\n[offset_free]\n'
                    'preview = false\nlarge_angle_model = false\n')
    assert main(["sil", str(toml), "--exported", str(tmp_path / "c")]) == 2
    assert "was not exported from this scenario" in capsys.readouterr().err


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None, reason="no arm-none-eabi-gcc "
                    "(apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
def test_export_command_writes_the_folder_and_reports_sizes(tmp_path, capsys):
    assert main(["export", str(CRAZYFLIE), "--out", str(tmp_path), "--precision",
                 "float32"]) == 0
    out = capsys.readouterr().out
    assert "Cortex-M4F" in out and "bss" in out
    assert {p.name for p in tmp_path.iterdir()} == {"qmpc.h", "qmpc.c", "qmpc_params.c",
                                                    "README.md"}
    assert "typedef float qmpc_real;" in (tmp_path / "qmpc.h").read_text()
    assert "text " in (tmp_path / "README.md").read_text()


@needs_cc
def test_constraint_rows_on_the_predicted_state_condense_like_the_package(tmp_path):
    """The engine's rows that see the predicted state (``QMPC_STATE_CONSTRAINTS``, for the
    actuator-aware model's rotor-speed rows): with state rows Ex, its constraint matrix and
    bounds are the package's rotor rows plus ``prediction_matrices(Ad, Bd, N, C=Ex)`` (ZOH by
    scipy's expm), and H, f stay the package's own ``qp_data`` (f on the references and the
    moment estimate of the package's own first sample from the same state)."""
    s = scenario("helix-paper-model")
    data = controller_data(s)
    sz, n, nu = data.sizes, data.sizes["N"], data.sizes["NU"]
    ex = np.zeros((sz["NR"], sz["NX"]))
    ex[0, 1], ex[1, 3], ex[2, 5], ex[3, 0] = 0.3, -0.2, 0.1, 0.5
    arrays = dict(data.arrays, Cq=np.vstack([OUTPUT_MATRIX, ex]))
    sizes = dict(sz, NQ=sz["NY"] + sz["NR"], STATE_CONSTRAINTS=1)
    write_folder(ExportData(sizes, arrays, data.scenario), tmp_path, "float64")
    strict_compile(tmp_path, "cc")
    step = ExportedStep(shared_library(tmp_path, tmp_path))
    state = s.initial_state()
    state[3:6], state[9], state[10] = (0.3, -0.2, 0.1), 0.05, -0.03
    rotors = np.full(4, s.params.hover_rotor_speed) + np.array([10.0, -20.0, 5.0, 0.0])
    step.init(state)
    ref = s.trajectory.sample(0.0)
    yaws = [s.trajectory.yaw_at((i + 1) * data.arrays["model_period"]) for i in range(n)]
    step.step(0.0, state, rotors, np.concatenate([ref.position, ref.velocity,
                                                  ref.acceleration]), ref.yaw, yaws)
    u1 = step.out[4]
    H, f, Ac, lower, upper = step.qp_data(nu * n, sz["NR"] * n)

    cascade = make_controller(s)
    cascade.reset(state, rotors)
    x, omega = mpc_state(state), net_rotor_speed(rotors)
    A, B = lpv_model(plant_constants(s.params), x, omega)
    Ad, Bd = discretize(np.array(A), np.array(B), data.arrays["model_period"])
    px, pu, g = prediction_matrices(Ad, Bd, n, C=ex)
    rows = cascade.mpc.constraint_rows
    lo_pkg, hi_pkg = rotor_constraint_bounds(s.params, u1, np.zeros(nu), n)
    free = px @ x                                   # u_prev = u_free = 0 at the first step
    np.testing.assert_allclose(Ac, rows + g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(lower, lo_pkg - free, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(upper, hi_pkg - free, rtol=1e-9, atol=1e-12)
    arguments = cascade.mpc.kernel_arguments()
    # the package's own first sample: its outer step leaves the references of this sample
    # (the attitude the position law asks for, over the horizon) and its moment estimate
    command = cascade.step(0.0, state, rotors, s.trajectory)
    refs = cascade.horizon_references(0.0, s.trajectory).reshape(-1)
    moment = np.asarray(command.disturbance_estimate[3:], float)
    H_pkg, f_pkg, _, _ = qp_data(arguments[0], x, np.zeros(nu), moment, omega, u1, refs,
                                 *arguments[2:9])
    assert np.max(np.abs(g)) > 1e-3                 # the state rows do enter the rows
    np.testing.assert_allclose(H, H_pkg, rtol=1e-9, atol=1e-12 * np.abs(H_pkg).max())
    assert np.abs(refs).max() > 1e-3                # the references enter f
    np.testing.assert_allclose(f, f_pkg, rtol=1e-9, atol=1e-12 * np.abs(f_pkg).max())


@needs_cc
def test_the_papers_lpv_mpc_exports_too(tmp_path):
    """``--controller lpv-mpc``: the same sample at the paper's rates and weights, no estimate."""
    s = scenario("circle-disturbed").with_(controller="lpv-mpc")
    folder = exported(s, tmp_path)
    assert '#define QMPC_CONTROLLER "lpv-mpc"' in (folder / "qmpc.h").read_text()
    report = run_sil(s, folder)
    assert report.status == report.package_status == "ok"
    assert report.step_relative < 1e-9 and report.position_difference < 1e-9


def test_the_block_zero_order_hold_is_the_matrix_exponential():
    """The exported discretization (block power series in W T, export/zoh.py) equals scipy's
    expm of [[A, G], [0, 0]] T on the lag model far from hover, and a model without the
    block structure (an angle feeding back on itself) is refused."""
    from scipy.linalg import expm

    from quadmpc.controllers.lpv_mpc._actuator_mpc_kernel import lag_model
    from quadmpc.export.zoh import block_zoh, zoh_tables
    from quadmpc.validation import ConfigError

    c = plant_constants(load_scenario(CRAZYFLIE).model_params)
    tau, T = 0.072, 0.02
    A0, G0 = (np.array(m) for m in lag_model(c, np.zeros(6), 0.0, tau))
    tables = zoh_tables(A0, G0, np.zeros((0, 9, 9)), np.zeros((0, 9, 6)), T, tau, 3)
    A, G = (np.array(m) for m in lag_model(c, np.array([0.1, 15.0, -0.2, -12.0, 0.3, 9.0]),
                                           2500.0, tau))
    Phi, Gamma, terms = block_zoh(A, (9, 3, 3), tables, T)
    Z = np.zeros((15, 15))
    Z[:9, :9], Z[:9, 9:] = A, G
    E = expm(Z * T)[:9]
    assert terms > 5
    np.testing.assert_allclose(np.hstack([Phi, Gamma]), E, rtol=0, atol=1e-13 * np.abs(E).max())
    bent = A0.copy()
    bent[0, 0] = -1.0
    with pytest.raises(ConfigError, match="block structure"):
        zoh_tables(bent, G0, np.zeros((0, 9, 9)), np.zeros((0, 9, 6)), T, tau, 3)
