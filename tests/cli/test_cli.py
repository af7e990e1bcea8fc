import json

import pandas as pd
import pytest

from quadmpc.cli import main


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert main(["reproduce", "--out", str(out), "--seed", "3", "--workers", "2"]) == 0
    return out


@pytest.mark.slow
def test_reproduce_writes_every_promised_file(reproduced):
    out = reproduced
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["version"]
    entries = summary["scenarios"]
    assert [(e["name"], e["disturbed"]) for e in entries] == [
        ("circle", False), ("circle", True), ("helix", False), ("helix", True)]
    for e in entries:
        assert e["controller"] == "lpv-mpc"
        for key in ("rmse", "rmse_steady"):
            assert set(e[key]) == {"x", "y", "z", "yaw_deg"}
        for key in ("rotor_rpm_min", "rotor_rpm_max", "u1_limited_steps", "qp_fallbacks"):
            assert key in e
        assert set(e["mpc_solve_us"]) == {"median", "p99", "max"}
        assert 1100 <= e["rotor_rpm_min"] < e["rotor_rpm_max"] <= 8600
    for name in ("circle", "helix"):
        for fig in ("path3d", "position", "attitude", "inputs", "rotors"):
            png = out / "figures" / f"{name}_{fig}.png"
            assert png.read_bytes()[:4] == b"\x89PNG"
    for key in ("circle", "circle-disturbed", "helix", "helix-disturbed"):
        df = pd.read_parquet(out / "flights" / f"{key}.parquet")
        assert len(df) == 1000 and {"x", "U1", "rotor1_rpm", "dist_fz_body"} <= set(df.columns)
        config = json.loads((out / "flights" / f"{key}.config.json").read_text())
        assert config["seed"] == 3 and config["params"]["mass"] == 0.698
    table = (out / "table3.md").read_text()
    assert "quoted" in table and "0.0648" in table and "measured" in table
    csv = pd.read_csv(out / "table3.csv")
    assert len(csv) == 6


@pytest.mark.slow
def test_reproduce_rmse_matches_the_flight_logs(reproduced):
    summary = json.loads((reproduced / "summary.json").read_text())
    df = pd.read_parquet(reproduced / "flights" / "helix-disturbed.parquet")
    rmse_x = ((df["x"] - df["x_ref"]) ** 2).mean() ** 0.5
    assert summary["scenarios"][3]["rmse"]["x"] == pytest.approx(rmse_x, rel=1e-12)


@pytest.mark.slow
def test_run_a_toml_scenario(tmp_path, capsys):
    toml = tmp_path / "mine.toml"
    toml.write_text('base = "circle"\nduration = 10.0\n[trajectory]\nradius = 3.0\n'
                    '[disturbance]\nenabled = true\nforce_earth = [0.2, 0.0, 0.0]\n')
    assert main(["run", str(toml), "--out", str(tmp_path / "o"), "--seed", "4"]) == 0
    config = json.loads((tmp_path / "o" / "flights" / "circle-disturbed.config.json").read_text())
    assert config["trajectory"] == {"kind": "circle", "radius": 3.0, "frequency": 0.025,
                                    "altitude": 5.0, "yaw": "heading"}
    assert config["duration"] == 10.0 and config["disturbance"]["force_earth"] == [0.2, 0.0, 0.0]
    assert "wrote" in capsys.readouterr().out
    assert main(["run", str(toml), "--out", str(tmp_path / "o"), "--seed", "4"]) == 0
    assert "summary.json (1 flight)," in capsys.readouterr().out  # the same flight, replaced


def test_report_on_a_folder_without_outputs_is_one_config_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "holds no outputs" in err
    assert not (tmp_path / "report.html").exists()


BAD = [
    ("[params]\nixx = -0.1\n", "params.ixx"),
    ("[params]\nrotor_max_rpm = 1000.0\n", "params.rotor_max_rpm"),
    ("[params]\nthrust_factor = 3.948e-7\n", "params.thrust_factor: cannot hover"),
    ("[params]\nmass = \"heavy\"\n", "params.mass: expected a number"),
    ("[mpc]\nhorizn = 4\n", "mpc.horizn: unknown setting"),
    ("colour = 1\n", "colour: unknown setting"),
    ("base = \"square\"\n", "unknown scenario 'square'"),
    ("[trajectory]\nkind = \"spiral\"\n", "trajectory.kind"),
    ("[mpc]\nsolver = \"cplex\"\n", "mpc.solver"),
    ("duration = [1, 2]\n", "duration: expected a number"),
    ("this is not toml\n", "not valid TOML"),
]


@pytest.mark.parametrize("text,field", BAD)
def test_bad_scenario_file_exits_2_naming_the_field(tmp_path, capsys, text, field):
    toml = tmp_path / "bad.toml"
    toml.write_text(text)
    assert main(["run", str(toml), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err and err.count("\n") == 1


def test_unknown_builtin_exits_2(capsys):
    assert main(["run", "no-such-scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_scenarios_lists_the_paper_four(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert out.count("one of the paper's four") == 4 and "lemniscate" in out


@pytest.mark.slow
def test_console_script_help_and_bad_option():
    import subprocess
    import sys

    ok = subprocess.run([sys.executable, "-m", "quadmpc.cli", "run", "--help"],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "--seed" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "quadmpc.cli", "run", "circle", "--seed", "x"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.count("\n") == 1 and "--seed" in bad.stderr


def test_the_command_runs_exit_handlers_and_flushes_before_its_fast_exit(tmp_path):
    """``cli.console`` ends with ``os._exit``: what Python would do on the way out (exit
    handlers, buffered output into a pipe) must still happen."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # a real buffer
    marker = tmp_path / "handler-ran"
    code = ("import atexit, sys; from quadmpc import cli; "
            f"atexit.register(lambda: open({str(marker)!r}, 'w').close()); "
            "sys.argv = ['quadmpc', 'scenarios']; cli.console()")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env)
    assert done.returncode == 0, done.stderr
    assert "helix-disturbed" in done.stdout and marker.exists()
    refused = subprocess.run([sys.executable, "-c", code.replace("'scenarios'", "'nope'")],
                             capture_output=True, text=True, env=env)
    assert refused.returncode == 2 and "nope" in refused.stderr


@pytest.mark.parametrize("controllers", [("lqr", "se3"), ("lpv-mpc", "lqr", "lpv-mpc")])
def test_reproduce_refuses_a_list_without_the_papers_controller_or_with_repeats(
        tmp_path, controllers):
    from quadmpc.experiments.reproduce import reproduce

    with pytest.raises(ValueError, match="each controller once"):
        reproduce(tmp_path / "out", controllers=controllers)
    assert not (tmp_path / "out").exists()  # refused before anything is written


@pytest.mark.slow
def test_reproduce_writes_the_comparison(reproduced):
    data = json.loads((reproduced / "compare.json").read_text())
    flights = data["flights"]
    assert {f["controller"] for f in flights} == {"lpv-mpc", "lpv-mpc-of", "lqr", "lqr-i", "se3"}
    assert len(flights) == 20
    summary = json.loads((reproduced / "summary.json").read_text())["scenarios"]
    mpc = [f for f in flights if f["controller"] == "lpv-mpc"]
    assert [f["rmse_x"] for f in mpc] == [e["rmse"]["x"] for e in summary]
    md = (reproduced / "compare.md").read_text()
    assert "quoted from paper" in md and "lqr [measured]" in md
    assert (reproduced / "figures" / "compare_helix-disturbed_path3d.png").exists()


@pytest.mark.slow
def test_compare_with_seeds(tmp_path, capsys):
    toml = tmp_path / "short.toml"
    toml.write_text('base = "circle-disturbed"\nduration = 5.0\n')
    out = tmp_path / "cmp"
    assert main(["compare", str(toml), "hover", "--controllers", "lpv-mpc,lqr", "--seeds", "2",
                 "--seed", "5", "--out", str(out), "--workers", "1"]) == 0
    data = json.loads((out / "compare.json").read_text())
    assert data["seeds"] == [5, 6] and len(data["flights"]) == 2 * 2 * 2
    rows = pd.read_csv(out / "compare.csv")
    assert len(rows) == 8 and set(rows["seed"]) == {5, 6}
    disturbed = rows[rows["scenario"] == "circle-disturbed"]
    assert disturbed.groupby("controller")["rmse_x"].nunique().min() == 2  # seeds differ
    assert "±" in (out / "compare.md").read_text()
    wrote = capsys.readouterr().out.splitlines()[-1]
    # the last line names every file and folder the command wrote
    assert wrote.startswith(f"wrote {out}/")
    for written in out.iterdir():
        assert written.name in wrote, written.name
    assert main(["compare", "hover", "--controllers", "pid"]) == 2
    assert "--controllers" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_keeps_a_scenario_files_own_feedback_unless_told(tmp_path):
    toml = tmp_path / "ekf.toml"
    toml.write_text('base = "hover"\nduration = 2.0\n[estimator]\nkind = "ekf"\n')
    for extra, kinds in (([], {"ekf"}), (["--estimators", "truth,ekf"], {"truth", "ekf"})):
        out = tmp_path / f"cmp{len(extra)}"
        assert main(["compare", str(toml), "--controllers", "lqr", "--out", str(out),
                     "--workers", "1", "--quiet", *extra]) == 0
        assert set(pd.read_csv(out / "compare.csv")["estimator"]) == kinds


@pytest.mark.slow
def test_step_timings_exclude_compilation(tmp_path):
    """In a fresh process the first flight's first MPC steps are steps, not a cache load.
    Flown on the EKF, so sample by sample from Python: each MPC step is a compiled call
    that would load its machine code (> 100 ms) when first called, inside the timing,
    unless the flight was warmed up (a compiled flight loads it before its timed loop)."""
    import subprocess
    import sys

    out = tmp_path / "o"
    toml = tmp_path / "ekf.toml"
    toml.write_text('base = "circle"\nduration = 10.0\n[estimator]\nkind = "ekf"\n')
    subprocess.run([sys.executable, "-m", "quadmpc.cli", "run", str(toml), "--out", str(out)],
                   check=True, capture_output=True)
    entry = json.loads((out / "summary.json").read_text())["scenarios"][0]
    (log,) = [pd.read_parquet(p) for p in (out / "flights").glob("*.parquet")]
    solve = log["solve_us"].to_numpy()
    assert entry["mpc_solve_us"]["max"] == pytest.approx(solve.max())
    # a ratio in the same flight, not a wall-clock bound (a loaded machine makes those
    # flaky): the first steps, where a compile or cache load (> 100 ms) would fall, are
    # steps like the others (the median is ~4 us, a preempted step ~8 ms, a load 30,000x)
    assert solve[:3].max() < 2000.0 * float(pd.Series(solve).median())


@pytest.mark.slow
def test_reproduce_draws_the_report_the_folder_gives(reproduced):
    """reproduce draws the report's 3-D section from the flights it holds, in a worker;
    ``quadmpc report`` on the folder (its logs read back) gives the same page, byte for byte."""
    from quadmpc.outputs.report_html import write_report

    written = (reproduced / "report.html").read_bytes()
    assert b'id="path3d"' in written
    write_report(reproduced)
    assert (reproduced / "report.html").read_bytes() == written


@pytest.mark.slow
def test_reproduce_in_one_process_writes_what_the_pipeline_writes(reproduced, tmp_path):
    """workers=1 runs every job here in turn; workers=2 pipelines them over processes: the
    same files, the same flights (timings aside), the same figures byte for byte."""
    out = tmp_path / "serial"
    assert main(["reproduce", "--out", str(out), "--seed", "3", "--workers", "1",
                 "--quiet"]) == 0

    def files(folder):
        return sorted(p.relative_to(folder) for p in folder.rglob("*") if p.is_file())

    assert files(out) == files(reproduced)

    def untimed(rows):
        return [{k: v for k, v in row.items() if not k.startswith("step_us")} for row in rows]

    pipelined = json.loads((reproduced / "compare.json").read_text())["flights"]
    serial = json.loads((out / "compare.json").read_text())["flights"]
    assert untimed(serial) == untimed(pipelined)
    assert (out / "table3.md").read_text() == (reproduced / "table3.md").read_text()
    for png in (out / "figures").glob("*.png"):  # warm canvases in workers, or none here
        assert png.read_bytes() == (reproduced / "figures" / png.name).read_bytes(), png.name
    for key in ("circle", "helix-disturbed-se3"):
        logs = [pd.read_parquet(folder / "flights" / f"{key}.parquet")
                .filter(regex="^(?!(solve|step)_us$)") for folder in (out, reproduced)]
        pd.testing.assert_frame_equal(*logs)


def _subcommands():
    import argparse

    from quadmpc.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {name: {o: a for a in p._actions for o in a.option_strings}
            for name, p in sub.choices.items()}


def test_the_shared_flags_mean_the_same_on_every_command():
    from quadmpc.cli_arguments import SEED

    commands = _subcommands()
    for name, flags in commands.items():
        assert "--quiet" in flags, name
        for flag in ("--quiet", "--json"):
            if flag in flags:
                assert flags[flag].const is True and flags[flag].default is False, (name, flag)
        if "--seed" in flags:
            assert flags["--seed"].type is SEED, name
    has = {flag: {n for n, f in commands.items() if flag in f}
           for flag in ("--json", "--seed", "--out")}
    # the exceptions docs/outputs.md lists: no --json on animate, report (they write a
    # file), export and sil (a text report); no --seed where nothing is drawn (margins,
    # check, scenarios, controllers, report, export) or the seeds are the campaign's (sweep)
    # or the scenario's own (sil, agility)
    assert has["--json"] == {"run", "compare", "reproduce", "check", "agility", "margins",
                             "scenarios", "controllers", "sweep", "certify"}
    assert has["--seed"] == {"run", "compare", "reproduce", "animate", "certify"}
    assert has["--out"] == {"run", "compare", "reproduce", "agility", "sweep", "animate",
                            "export"}


def test_controllers_are_listed_one_line_each(capsys):
    from quadmpc.controllers.registry import CONTROLLERS

    assert main(["controllers"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == list(CONTROLLERS)
    assert main(["controllers", "--json"]) == 0
    assert list(json.loads(capsys.readouterr().out)) == list(CONTROLLERS)
    assert main(["scenarios", "--json", "--quiet"]) == 0
    assert "hover" in json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_runs_into_one_folder_keep_every_summary_and_write_the_report(tmp_path, capsys):
    out, short = tmp_path / "o", tmp_path / "short.toml"
    short.write_text('base = "hover"\nduration = 2.0\n')
    for controller in ("lqr", "lqr-i"):
        assert main(["run", str(short), "--controller", controller, "--out", str(out),
                     "--quiet", "--seed", "2"]) == 0
    capsys.readouterr()
    # the same flight again replaces its entry; --json prints the flight's summary alone
    assert main(["run", str(short), "--controller", "lqr", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "lqr"
    entries = json.loads((out / "summary.json").read_text())["scenarios"]
    assert [e["controller"] for e in entries] == ["lqr-i", "lqr"]
    assert (out / "report.html").read_text().count(" on hover</td>") == 2


def test_the_terminal_table_keeps_its_columns_for_long_names():
    from quadmpc.outputs.files import console_table

    def entry(name, x):
        return {"controller": "lqr", "name": name, "disturbed": False, "status": "ok",
                "qp_fallbacks": 0, "rmse": {"x": x, "y": 0.1, "z": 0.1, "yaw_deg": 0.1}}

    lines = console_table([entry("a", 0.5), entry("a-very-long-scenario-name-indeed", None)
                           ]).splitlines()
    assert "QP fallbacks" in lines[0] and "fallbk" not in lines[0]
    assert len({len(line.rstrip().rsplit(" ", 1)[0]) for line in lines}) == 1
    assert "n/a" in lines[2]


def test_a_path_the_vehicle_cannot_follow_is_warned_of(tmp_path, capsys):
    from quadmpc.cli import _scenario
    from quadmpc.experiments.feasibility import warn

    fast = tmp_path / "fast.toml"
    fast.write_text('base = "circle"\n[trajectory]\nfrequency = 1.0\n')
    warn([_scenario(str(fast))])
    err = capsys.readouterr().err
    assert "infeasible" in err and "thrust" in err  # 80 m/s^2 > 32
    fast.write_text('base = "circle"\n[trajectory]\nfrequency = 0.05\n')  # the paper's twice
    warn([_scenario(str(fast))])
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("argv", [["controllers"], ["scenarios", "--json"]])
def test_a_reader_that_leaves_early_ends_the_command_quietly(argv):
    """``quadmpc controllers | head -1``: the pipe closes before the command has written;
    the command ends as a Unix tool killed by SIGPIPE reports it (141), no traceback."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line
    code = f"import sys; from quadmpc import cli; sys.argv = ['quadmpc', *{argv!r}]; cli.console()"
    try:
        done = subprocess.run([sys.executable, "-c", code], stdout=write, stderr=subprocess.PIPE,
                              text=True, timeout=120)
    finally:
        os.close(write)
    assert done.stderr == "" and done.returncode == 141


def test_every_summary_entry_keeps_the_seed_it_flew(tmp_path):
    from quadmpc.outputs.files import merge_summary, write_summary_json

    def entry(controller):
        return {"name": "hover", "label": "hover", "disturbed": False, "controller": controller}

    write_summary_json(tmp_path, [entry("se3")], 3)  # written before entries had a seed
    merge_summary(tmp_path, entry("lqr"), 2)
    entries = merge_summary(tmp_path, entry("lqr-i"), 5)
    assert [(e["controller"], e["seed"]) for e in entries] == [("se3", 3), ("lqr", 2),
                                                               ("lqr-i", 5)]
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["seed"] == 5 and saved["scenarios"] == entries


@pytest.mark.slow
def test_quiet_leaves_a_terminals_stderr_empty(tmp_path):
    """On a terminal (where tqdm would draw), ``run --quiet`` writes nothing on stderr: no
    bar, no compile notice, no warning on a path the vehicle can follow."""
    import os
    import pty
    import subprocess
    import sys

    short = tmp_path / "short.toml"
    short.write_text('base = "hover"\nduration = 1.0\ncontroller = "lqr"\n')

    def stderr_of(*argv):
        leader, follower = pty.openpty()
        try:
            done = subprocess.run([sys.executable, "-m", "quadmpc.cli", *argv],
                                  stdout=subprocess.DEVNULL, stderr=follower, timeout=300)
        finally:
            os.close(follower)
        chunks = []
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # every byte read (the terminal is closed)
                break
            if not chunk:
                break
            chunks.append(chunk)
        os.close(leader)
        assert done.returncode == 0
        return b"".join(chunks).decode(errors="replace")

    assert stderr_of("run", str(short), "--out", str(tmp_path / "c"), "--quiet") == ""
