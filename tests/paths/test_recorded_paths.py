"""Recorded paths (``[trajectory] kind = "file"``, quadmpc.paths.recorded): a sampled
analytic circle comes back with its position and acceleration, CSV and Parquet alike; the
file's place, its digest in the configuration, yaw from the file, and one-line refusals of
bad files with nothing written."""

import hashlib
import math
import pickle

import hypothesis
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import quadmpc.paths.recorded as recorded
from quadmpc.cli import main
from quadmpc.paths.recorded import RecordedPath
from quadmpc.scenarios import load_scenario, scenario_from_table, scenario_to_table
from quadmpc.trajectories import Circle
from quadmpc.validation import ConfigError

CIRCLE = Circle(radius=2.0, frequency=0.2, altitude=1.5)
T = np.arange(0.0, 20.0 + 1e-9, 0.01)  # 100 Hz


def write_csv(path, columns: dict):
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    path.write_text(",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in r)
                                                       for r in rows) + "\n")
    return path


def circle_samples(noise=0.0, seed=0):
    pos = CIRCLE.kinematics(T)[0]
    pos = pos + noise * np.random.default_rng(seed).normal(size=pos.shape)
    return {"t": T + 1000.0, "x": pos[0], "y": pos[1], "z": pos[2]}  # a clock's own origin


def compare_with_circle(path):
    times = np.linspace(0.0, 20.0, 4001)
    pos, _, acc = path.kinematics(times)
    true_pos, _, true_acc = CIRCLE.kinematics(times)
    return (np.abs(pos - true_pos).max(),
            np.linalg.norm(acc - true_acc, axis=0).max() / np.linalg.norm(true_acc, axis=0).max())


def test_a_recorded_circle_comes_back_with_its_position_and_acceleration(tmp_path):
    path = RecordedPath(path=str(write_csv(tmp_path / "circle.csv", circle_samples())))
    position, acceleration = compare_with_circle(path)
    assert position < 1e-4 and acceleration < 0.01
    assert path.end_time == pytest.approx(20.0)  # time from the first sample
    # the derivatives are the spline's own: jerk is the rate of the acceleration
    h, t = 1e-4, 7.3
    rate = (path.kinematics(t + h)[2] - path.kinematics(t - h)[2]) / (2 * h)
    assert np.allclose(path.higher_derivatives(t)[0], rate, rtol=1e-5, atol=1e-6)


def test_smoothing_at_the_noise_level_keeps_the_acceleration(tmp_path):
    csv = write_csv(tmp_path / "noisy.csv", circle_samples(noise=1e-4, seed=7))
    raw = RecordedPath(path=str(csv), smoothing=0.0)  # through every noisy sample
    smooth = RecordedPath(path=str(csv), smoothing=1e-4)
    assert compare_with_circle(raw)[1] > 1.0  # the noise, twice differentiated
    position, acceleration = compare_with_circle(smooth)
    assert position < 1e-3 and acceleration < 0.05


def test_parquet_and_csv_give_the_same_path(tmp_path):
    columns = circle_samples()
    csv = write_csv(tmp_path / "c.csv", columns)
    pq.write_table(pa.table(columns), tmp_path / "c.parquet")
    a, b = RecordedPath(path=str(csv)), RecordedPath(path=str(tmp_path / "c.parquet"))
    times = np.linspace(0.0, 25.0, 101)
    assert np.array_equal(np.array(a.kinematics(times)), np.array(b.kinematics(times)))


def test_the_file_is_found_beside_the_scenario_and_its_digest_is_in_the_config(
        tmp_path, monkeypatch):
    folder = tmp_path / "flights"
    (folder / "data").mkdir(parents=True)
    csv = write_csv(folder / "data" / "run.csv", circle_samples())
    (folder / "mine.toml").write_text('base = "hover"\nduration = 5.0\n[trajectory]\n'
                                      'kind = "file"\npath = "data/run.csv"\n')
    monkeypatch.chdir(tmp_path)  # elsewhere than the scenario's folder
    s = load_scenario(folder / "mine.toml")
    table = scenario_to_table(s)
    assert table["trajectory"]["sha256"] == hashlib.sha256(csv.read_bytes()).hexdigest()
    assert table["trajectory"]["path"] == str(csv.resolve())
    again = scenario_from_table(table)  # the configuration flies the same path again
    assert np.array_equal(again.trajectory.kinematics(3.0)[0], s.trajectory.kinematics(3.0)[0])
    # read once: the built path no longer needs the file, in this process or a worker's
    shipped = pickle.dumps(s)
    csv.write_text(csv.read_text().replace("t,x", "t,x", 1) + "1e6,0,0,0\n")
    assert np.array_equal(pickle.loads(shipped).trajectory.kinematics(3.0)[0],
                          s.trajectory.kinematics(3.0)[0])
    with pytest.raises(ConfigError, match="trajectory.sha256: .* has changed"):
        scenario_from_table(table)  # another content than the configuration's


def test_yaw_from_the_file_is_unwrapped_with_its_rate(tmp_path):
    columns = circle_samples()
    heading = 2 * math.pi * 0.2 * T + math.pi / 2
    columns["yaw"] = np.angle(np.exp(1j * heading))  # wrapped to (-pi, pi], as a logger writes
    path = RecordedPath(path=str(write_csv(tmp_path / "y.csv", columns)), yaw="file")
    for t in (2.6, 5.1, 12.0):
        assert path.yaw_at(t) == pytest.approx(2 * math.pi * 0.2 * t + math.pi / 2, abs=1e-4)
        assert path.yaw_rate_at(t) == pytest.approx(2 * math.pi * 0.2, rel=1e-3)
        assert path.flat_outputs(t).yaw_acceleration == pytest.approx(0.0, abs=1e-2)


def bad_files(tmp_path):
    good = circle_samples()
    cases = {
        "missing": (tmp_path / "nope.csv", "cannot read"),
        "folder": (tmp_path, "is a folder"),
        "empty": (tmp_path / "empty.csv", "is empty"),
        "wrong columns": (write_csv(tmp_path / "cols.csv", {"time": good["t"], "x": good["x"],
                                                            "y": good["y"], "z": good["z"]}),
                          "expected t, x, y, z"),
        "an extra column": (write_csv(tmp_path / "extra.csv", {**good, "vx": good["x"]}),
                            "expected t, x, y, z"),
        "nan": (write_csv(tmp_path / "nan.csv", {**good, "y": np.where(T > 5, np.nan,
                                                                        good["y"])}),
                "not a finite number"),
        "time backwards": (write_csv(tmp_path / "back.csv", {**good, "t": good["t"][::-1]}),
                           "times must increase"),
        "repeated time": (write_csv(tmp_path / "rep.csv", {**good, "t": np.floor(good["t"])}),
                          "times must increase"),
        "too few": (write_csv(tmp_path / "few.csv", {k: v[:4] for k, v in good.items()}),
                    "at least 6"),
        "not numbers": (tmp_path / "words.csv", "not numbers"),
        "binary": (tmp_path / "bin.csv", "neither Parquet nor UTF-8"),
        "broken parquet": (tmp_path / "broken.parquet", "not a readable Parquet"),
        "ragged": (tmp_path / "ragged.csv", "values for 4 columns"),
        "a column twice": (tmp_path / "twice.csv", "a column is named twice"),
    }
    (tmp_path / "twice.csv").write_text("t,x,y,z,z\n0,1,2,3,4\n1,1,2,3,4\n")
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "words.csv").write_text("t,x,y,z\n0,1,2,three\n")
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "broken.parquet").write_bytes(b"PAR1" + b"\x00" * 64)
    (tmp_path / "ragged.csv").write_text("t,x,y,z\n0,1,2\n")
    return cases


def test_bad_path_files_are_one_line_naming_the_field(tmp_path):
    for name, (path, words) in bad_files(tmp_path).items():
        with pytest.raises(ConfigError) as err:
            RecordedPath(path=str(path))
        message = str(err.value)
        assert words in message and message.startswith("trajectory.") and "\n" not in message, \
            name


def test_a_file_over_the_limit_is_refused(tmp_path, monkeypatch):
    csv = write_csv(tmp_path / "big.csv", circle_samples())
    monkeypatch.setattr(recorded, "MAX_FILE_BYTES", csv.stat().st_size - 1)
    with pytest.raises(ConfigError, match="larger than"):
        RecordedPath(path=str(csv))


@pytest.mark.parametrize("command", ["run", "check"])
def test_the_command_line_refuses_a_bad_path_file_in_one_line_writing_nothing(
        tmp_path, capsys, command):
    (tmp_path / "s.toml").write_text('base = "hover"\n[trajectory]\nkind = "file"\n'
                                     'path = "absent.csv"\n')
    extra = ["--out", str(tmp_path / "out")] if command == "run" else []
    assert main([command, str(tmp_path / "s.toml"), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "trajectory.path" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


_finite = st.floats(-100.0, 100.0)


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(steps=st.one_of(st.lists(st.floats(1e-3, 2.0), min_size=0, max_size=5),
                      st.lists(st.floats(1e-3, 2.0), min_size=6, max_size=30)),
       backwards=st.sampled_from([False, False, True]),
       values=st.lists(st.tuples(_finite, _finite, _finite), min_size=30, max_size=30),
       poison=st.sampled_from([None, None, None, math.nan, math.inf]),
       smoothing=st.sampled_from([0.0, 1e-5, 1e-2]))
def test_random_recordings_are_refused_in_one_line_or_fly_finite(tmp_path, steps, backwards,
                                                                 values, poison, smoothing):
    t = np.cumsum(steps)
    if backwards and t.size > 2:
        t[-1] = t[0]
    rows = [(float(ti), *v) for ti, v in zip(t, values)]
    if poison is not None and rows:
        rows[len(rows) // 2] = (rows[len(rows) // 2][0], poison, 0.0, 0.0)
    csv = tmp_path / "random.csv"
    csv.write_text("t,x,y,z\n" + "".join(f"{t!r},{x!r},{y!r},{z!r}\n" for t, x, y, z in rows))
    try:
        path = RecordedPath(path=str(csv), smoothing=smoothing)
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("trajectory.")
        hypothesis.event("refused")
        return
    hypothesis.event("built")
    grid = np.linspace(-1.0, path.end_time + 1.0, 40)
    assert all(np.isfinite(v).all() for v in path.kinematics(grid))
    assert all(np.isfinite(v).all() for v in path.higher_derivatives(grid))


@pytest.mark.slow
def test_a_compiled_and_a_python_flight_of_a_recorded_path_agree(monkeypatch):
    from pathlib import Path

    import quadmpc.simulation.flight as simulator
    from flight_checks import assert_flies_compiled_as_by_sample

    if not simulator.COMPILE_FLIGHTS:
        pytest.skip("compiled flights need numba and a POSIX clock")
    example = Path(__file__).resolve().parents[2] / "examples" / "recorded.toml"
    s = load_scenario(example).with_(duration=4.0, controller="lpv-mpc-of")
    assert_flies_compiled_as_by_sample(monkeypatch, s, "recorded path")
