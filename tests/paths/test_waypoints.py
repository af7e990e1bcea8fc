"""Minimum-snap waypoint paths (quadmpc.paths): through every waypoint, continuous to snap,
no snap integral larger than any other admissible path's, derivatives that are the rates of
the ones below, yaw per waypoint, the scenario table, and one-line refusals."""

import math

import hypothesis
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st
from scipy.linalg import null_space

from quadmpc.paths.minimum_snap import DEGREE, minimum_snap
from quadmpc.paths.waypoints import Waypoints
from quadmpc.scenarios import scenario_from_table, scenario_to_table
from quadmpc.validation import ConfigError

COURSE = dict(waypoints=[[0, 0, 1], [4, 0, 1.5], [4, 4, 2], [0, 4, 1], [0, 0, 1]], speed=2.5)


def knot_values(curve, order):
    """The ``order``-th derivative just left and right of every interior knot, from the
    pieces' own polynomials (no evaluation across the knot)."""
    table = curve._tables[order]
    left, right = [], []
    for j in range(1, curve.knots.size - 1):
        s = curve.knots[j] - curve.knots[j - 1]
        left.append(sum(table[j - 1, k] * s**k for k in range(table.shape[1])))
        right.append(table[j, 0])
    return np.array(left), np.array(right)


def assert_through_and_continuous(path):
    curve, points = path._curve, np.array([w[:3] for w in path.waypoints])
    assert np.abs(curve.evaluate(curve.knots) - points).max() < 1e-9
    for order in range(5 if curve.knots.size > 2 else 0):  # position to snap
        left, right = knot_values(curve, order)
        scale = max(np.abs(right).max(), np.abs(left).max(), 1.0)
        assert np.abs(left - right).max() <= 1e-6 * scale, order


def snap_cost(knots, coefficients):
    """integral of ||p''''||^2 over local-time monomial coefficients (M, 8, dim)."""
    total = 0.0
    for piece, c in enumerate(coefficients):
        total += float(np.sum(snap_gram(knots[piece + 1] - knots[piece]) * (c @ c.T)))
    return total


def snap_gram(T):
    """Q with c^T Q c = integral_0^T (d^4/ds^4 sum c_k s^k)^2 ds."""
    Q = np.zeros((DEGREE + 1, DEGREE + 1))
    for j in range(4, DEGREE + 1):
        for k in range(4, DEGREE + 1):
            power = j + k - 7
            Q[j, k] = math.perm(j, 4) * math.perm(k, 4) * T**power / power
    return Q


def brute_force(knots, points, v0, v1):
    """The minimum of the snap integral over degree-7 pieces only continuous to snap, by
    the null space of the constraints (scipy): an independent formulation of the problem."""
    m, width = knots.size - 1, DEGREE + 1
    rows, rhs = [], []

    def deriv_row(piece, s, order):
        row = np.zeros(m * width)
        for k in range(order, width):
            row[piece * width + k] = math.perm(k, order) * s ** (k - order)
        return row

    for order, value in enumerate([points[0], v0, 0 * v0, 0 * v0]):
        rows.append(deriv_row(0, 0.0, order)), rhs.append(value)
        rows.append(deriv_row(m - 1, knots[-1] - knots[-2], order))
        rhs.append([points[-1], v1, 0 * v1, 0 * v1][order])
    for j in range(1, m):
        s = knots[j] - knots[j - 1]
        rows.append(deriv_row(j - 1, s, 0)), rhs.append(points[j])
        rows.append(deriv_row(j, 0.0, 0)), rhs.append(points[j])
        for order in range(1, 5):
            rows.append(deriv_row(j - 1, s, order) - deriv_row(j, 0.0, order))
            rhs.append(0 * v0)
    A, b = np.array(rows), np.array(rhs, float)
    Q = np.zeros((m * width, m * width))
    for piece in range(m):
        sl = slice(piece * width, (piece + 1) * width)
        Q[sl, sl] = snap_gram(knots[piece + 1] - knots[piece])
    particular = np.linalg.lstsq(A, b, rcond=None)[0]
    N = null_space(A)
    z = np.linalg.solve(N.T @ Q @ N, -N.T @ Q @ particular)
    best = particular + N @ z
    return best.reshape(m, width, -1), N


@pytest.mark.parametrize("seed", range(4))
def test_no_admissible_path_has_less_snap(seed):
    rng = np.random.default_rng(seed)
    n = 3 + seed
    points = rng.uniform(-3.0, 3.0, (n, 3))
    knots = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 3.0, n - 1))])
    v0, v1 = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    ours = minimum_snap(knots, points, v0, v1)
    ours_c = ours._tables[0]
    best, N = brute_force(knots, points, v0, v1)
    mine, theirs = snap_cost(knots, ours_c), snap_cost(knots, best)
    assert theirs > 0.0
    assert mine <= theirs * (1.0 + 1e-7)
    assert np.allclose(ours_c, best, atol=1e-6 * np.abs(best).max())
    for _ in range(5):  # and every admissible change of it adds snap
        step = (N @ rng.normal(size=(N.shape[1], 3))).reshape(best.shape) * 0.01
        assert snap_cost(knots, ours_c + step) > mine


def test_a_course_passes_every_waypoint_continuous_to_snap():
    path = Waypoints(**COURSE)
    assert_through_and_continuous(path)
    # at rest at both ends, the arrival times from the average speed over the chords
    legs = np.linalg.norm(np.diff(np.array(COURSE["waypoints"], float), axis=0), axis=1)
    assert path.end_time == pytest.approx(legs.sum() / COURSE["speed"])
    for t in (0.0, path.end_time, path.end_time + 5.0):
        pos, vel, acc = path.kinematics(t)
        assert np.abs(vel).max() < 1e-9 and np.abs(acc).max() < 1e-9
    assert np.allclose(path.kinematics(path.end_time + 5.0)[0], COURSE["waypoints"][-1])


def test_the_derivatives_are_the_rates_of_the_ones_below():
    path = Waypoints(**COURSE, start_velocity=(1.0, 0.5, 0.0))
    h = 1e-3
    for t in np.random.default_rng(1).uniform(0.1, path.end_time - 0.1, 20):
        def at(s):
            pos, vel, acc = path.kinematics(float(s))
            jerk, snap = path.higher_derivatives(float(s))
            return [pos, vel, acc, jerk, snap]

        values = [at(t + k * h) for k in (-2, -1, 1, 2)]
        now = at(t)
        for order in range(4):
            rate = (values[0][order] - 8 * values[1][order] + 8 * values[2][order]
                    - values[3][order]) / (12 * h)
            scale = max(np.abs(now[order + 1]).max(), 1.0)
            assert np.abs(rate - now[order + 1]).max() < 1e-6 * scale, order


def test_one_instant_and_many_are_the_same_numbers():
    path = Waypoints(**COURSE, end_velocity=(0.5, 0.0, 0.0))
    times = np.linspace(-1.0, path.end_time + 2.0, 37)
    many = path.kinematics(times)
    for i, t in enumerate(times):
        for order, value in enumerate(path.kinematics(float(t))):
            assert np.array_equal(value, many[order][:, i])
    # past the end it flies on at the end velocity
    late = path.kinematics(path.end_time + 2.0)
    assert np.allclose(late[1], [0.5, 0.0, 0.0]) and np.allclose(late[2], 0.0)


def test_yaw_through_the_waypoints_with_its_rate():
    path = Waypoints(waypoints=[[0, 0, 1, 0.0], [3, 0, 1, 1.0], [3, 3, 1, 3.5]],
                     times=[1.0, 3.0, 6.0], yaw="waypoints")
    for t, yaw in ((1.0, 0.0), (3.0, 1.0), (6.0, 3.5), (9.0, 3.5), (0.0, 0.0)):
        assert path.yaw_at(t) == pytest.approx(yaw, abs=1e-12)
    h = 1e-5
    for t in (1.5, 2.9, 4.2):
        rate = (path.yaw_at(t + h) - path.yaw_at(t - h)) / (2 * h)
        assert path.yaw_rate_at(t) == pytest.approx(rate, rel=1e-6)
        flat = path.flat_outputs(t)
        accel = (path.yaw_rate_at(t + h) - path.yaw_rate_at(t - h)) / (2 * h)
        assert flat.yaw_rate == pytest.approx(rate, rel=1e-6)
        assert flat.yaw_acceleration == pytest.approx(accel, rel=1e-5)
    kin, yaw, rate = path.table(np.array([1.5, 2.9]))
    assert yaw.tolist() == [path.yaw_at(1.5), path.yaw_at(2.9)]
    assert rate.tolist() == [path.yaw_rate_at(1.5), path.yaw_rate_at(2.9)]


def test_a_scenario_table_round_trips():
    table = {"base": "hover", "duration": 5.0,
             "trajectory": {"kind": "waypoints", **COURSE, "yaw": 0.3}}
    s = scenario_from_table(table)
    again = scenario_from_table(scenario_to_table(s))
    assert type(again.trajectory) is Waypoints
    t = np.linspace(0, 6, 13)
    assert np.array_equal(np.array(s.trajectory.kinematics(t)),
                          np.array(again.trajectory.kinematics(t)))


BAD = {
    "one waypoint": ({"waypoints": [[0, 0, 1]], "speed": 1.0}, "at least two"),
    "no waypoints": ({"speed": 1.0}, "at least two"),
    "speed zero": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "speed": 0.0}, "speed"),
    "speed negative": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "speed": -2.0}, "speed"),
    "times and speed": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "speed": 1.0,
                         "times": [0, 1]}, "not both"),
    "neither": ({"waypoints": [[0, 0, 1], [1, 0, 1]]}, "times"),
    "repeated time": ({"waypoints": [[0, 0, 1], [1, 0, 1], [2, 0, 1]],
                       "times": [0, 1, 1]}, "times[2]"),
    "decreasing time": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "times": [2, 1]}, "times[1]"),
    "negative time": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "times": [-1, 1]}, "times"),
    "times count": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "times": [0, 1, 2]}, "one arrival"),
    "two columns": ({"waypoints": [[0, 0], [1, 0]], "speed": 1.0}, "waypoints[0]"),
    "yaw column without yaw": ({"waypoints": [[0, 0, 1, 0], [1, 0, 1, 0]], "speed": 1.0},
                               "waypoints[0]"),
    "yaw waypoints without column": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "speed": 1.0,
                                      "yaw": "waypoints"}, "waypoints[0]"),
    "same point with speed": ({"waypoints": [[0, 0, 1], [0, 0, 1]], "speed": 1.0},
                              "same point"),
    "nan": ({"waypoints": [[0, 0, 1], [float("nan"), 0, 1]], "speed": 1.0}, "waypoints[1]"),
    "inf time": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "times": [0, float("inf")]}, "times"),
    "far": ({"waypoints": [[0, 0, 1], [1e9, 0, 1]], "speed": 1.0}, "waypoints[1]"),
    "bad yaw word": ({"waypoints": [[0, 0, 1], [1, 0, 1]], "speed": 1.0, "yaw": "north"},
                     "trajectory.yaw"),
}


@pytest.mark.parametrize("name", BAD)
def test_bad_waypoints_are_one_line_naming_the_field(name):
    table, field = BAD[name]
    with pytest.raises(ConfigError) as err:
        scenario_from_table({"base": "hover", "trajectory": {"kind": "waypoints", **table}})
    message = str(err.value)
    assert field in message and "\n" not in message
    with pytest.raises(ConfigError):  # and the same from Python
        Waypoints(**table)


finite = st.floats(-50.0, 50.0, allow_nan=False)
waypoint_sets = st.lists(st.tuples(finite, finite, finite, finite), min_size=2, max_size=7)
velocity = st.tuples(*[st.floats(-5.0, 5.0)] * 3)


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(points=waypoint_sets, gaps=st.lists(st.floats(1e-3, 30.0), min_size=6, max_size=6),
       speed=st.one_of(st.none(), st.floats(-1.0, 20.0)), ends=st.tuples(velocity, velocity),
       yaw=st.sampled_from(["heading", 0.5, "waypoints"]))
def test_random_waypoint_sets_are_refused_in_one_line_or_are_finite_and_smooth(
        points, gaps, speed, ends, yaw):
    times = None if speed is not None else \
        np.concatenate([[0.0], np.cumsum(gaps[:len(points) - 1])]).tolist()
    rows = points if yaw == "waypoints" else [p[:3] for p in points]
    try:
        path = Waypoints(waypoints=rows, times=times, speed=speed, start_velocity=ends[0],
                         end_velocity=ends[1], yaw=yaw)
    except ConfigError as exc:
        assert "\n" not in str(exc)
        hypothesis.event("refused")
        return
    hypothesis.event("built")
    assert_through_and_continuous(path)
    grid = np.linspace(0.0, path.end_time + 1.0, 50)
    assert all(np.isfinite(v).all() for v in path.kinematics(grid))
    assert all(np.isfinite(v).all() for v in path.higher_derivatives(grid))
    kinematics, yaws, rates = path.table(grid)
    assert np.isfinite(kinematics).all() and np.isfinite(yaws).all() and np.isfinite(rates).all()
    assert np.allclose(path.kinematics(float(path.end_time))[1], ends[1], atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("yaw", ["heading", "waypoints"])
def test_a_compiled_and_a_python_flight_of_a_waypoint_path_agree(yaw, monkeypatch):
    import quadmpc.simulation.flight as simulator
    from flight_checks import assert_flies_compiled_as_by_sample

    if not simulator.COMPILE_FLIGHTS:
        pytest.skip("compiled flights need numba and a POSIX clock")
    points = [[0, 0, 5], [2, 0, 5.5], [2, 2, 5], [0, 2, 5]]
    if yaw == "waypoints":
        points = [p + [0.5 * i] for i, p in enumerate(points)]
    s = scenario_from_table({"base": "hover", "duration": 4.0, "controller": "lpv-mpc-of",
                             "trajectory": {"kind": "waypoints", "waypoints": points,
                                            "speed": 2.0, "yaw": yaw}})
    assert_flies_compiled_as_by_sample(monkeypatch, s, "waypoint path")


def test_the_docs_examples_load():
    import re
    import tomllib
    from pathlib import Path

    from quadmpc.paths.recorded import resolve_path

    root = Path(__file__).resolve().parents[2]
    blocks = re.findall(r"```toml\n(.*?)```", (root / "docs" / "trajectories.md").read_text(),
                        flags=re.S)
    assert len(blocks) == 2
    waypoints, recorded = (scenario_from_table(resolve_path(
        {"base": "hover", **tomllib.loads(b)}, root / "examples")) for b in blocks)
    assert type(waypoints.trajectory) is Waypoints and waypoints.trajectory.speed == 3.0
    assert recorded.trajectory.yaw == "file" and recorded.trajectory.sha256


@pytest.mark.parametrize("text,field", [
    ("waypoints = [[0, 0, 1]]\nspeed = 1.0\n", "trajectory.waypoints"),
    ("waypoints = [[0, 0, 1], [1, 0, nan]]\nspeed = 1.0\n", "trajectory.waypoints[1][2]"),
    ("waypoints = [[0, 0, 1], [1, 0, 1]]\nspeed = -1.0\n", "trajectory.speed"),
    ("waypoints = [[0, 0, 1], [1, 0, 1]]\ntimes = [0.0, 0.0]\n", "trajectory.times[1]"),
])
def test_the_command_line_refuses_bad_waypoints_in_one_line_writing_nothing(
        tmp_path, capsys, text, field):
    from quadmpc.cli import main

    toml = tmp_path / "bad.toml"
    toml.write_text('base = "hover"\n[trajectory]\nkind = "waypoints"\n' + text)
    assert main(["run", str(toml), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert field in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["hummingbird", "crazyflie"])
def test_the_offset_free_cascade_flies_the_gates_on_both_presets_with_their_motors(vehicle):
    from pathlib import Path

    from quadmpc.model.params import preset
    from quadmpc.scenarios import load_scenario, simulate

    gates = load_scenario(Path(__file__).resolve().parents[2] / "examples" / "gates.toml")
    assert gates.controller == "lpv-mpc-of" and gates.plant.motor_dynamics
    result = simulate(gates.with_(params=preset(vehicle)))
    assert result.status == "ok", result.reason
    error = result.log.state[:, 6:9] - result.log.ref_position
    assert np.abs(error).max() < 0.15  # measured 5.5 cm (Hummingbird), 7.8 cm (Crazyflie)
