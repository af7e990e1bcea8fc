"""compare, report and sweep with flights that flew and flights that failed: every output
accounts for every seed, means over what flew, failures with their reason and time.

The case: hover with lqr for 3 s, noise on the state the controller sees, an envelope of
3 cm around the reference. Seed 0's noise takes the vehicle 4 cm away (the flight fails),
seed 1's 2 cm (it flies); an envelope of 5 mm fails both."""

import json
import math
import shutil

import pandas as pd
import pytest

from quadmpc.cli import main
from quadmpc.experiments.compare import run_comparison, write_comparison
from quadmpc.outputs.report_html import write_report
from quadmpc.scenarios import load_scenario

NOISY_HOVER = """base = "hover"
duration = 3.0
controller = "lqr"
seed = {seed}
[faults]
state_noise = [0.05, 0.05, 0.05, 0.05]
[envelope]
max_position_error = {limit}
"""
MIXED, ALL_FAIL = 0.03, 0.005


def write_case(folder, limit, seed=0):
    path = folder / f"hover-{limit:g}-{seed}.toml"
    path.write_text(NOISY_HOVER.format(limit=limit, seed=seed))
    return path


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    """{name: (output folder, rows, scenario, results)} of the mixed and the all-failed
    comparison."""
    root = tmp_path_factory.mktemp("failed")
    out = {}
    for name, limit in (("mixed", MIXED), ("all", ALL_FAIL)):
        scenario = load_scenario(write_case(root, limit))
        rows, results = run_comparison([scenario], ("lqr",), (0, 1), workers=1)
        write_comparison(root / name, rows, results, (0, 1), scenarios=[scenario],
                         margins=False)
        write_report(root / name)
        out[name] = (root / name, rows, scenario, results)
    return out


def test_the_mixed_case_is_one_failure_and_one_flight(cases):
    rows = cases["mixed"][1]
    assert [(r["seed"], r["status"]) for r in rows] == [(0, "failed"), (1, "ok")]
    assert rows[0]["reason"] and 0 < rows[0]["failed_at"] < 3.0
    rows = cases["all"][1]
    assert [r["status"] for r in rows] == ["failed", "failed"]


def test_compare_json_and_csv_keep_every_seed_and_the_reason(cases):
    out, rows = cases["mixed"][:2]
    data = json.loads((out / "compare.json").read_text())
    (entry,) = data["summary"]
    assert (entry["n"], entry["flown"], entry["failed"]) == (2, 1, 1)
    (failure,) = entry["failures"]
    assert failure["seed"] == 0 and failure["reason"] == rows[0]["reason"]
    assert failure["failed_at"] == pytest.approx(rows[0]["failed_at"])
    assert entry["rmse_x"] == pytest.approx(rows[1]["rmse_x"])  # the mean of what flew
    csv = pd.read_csv(out / "compare.csv", keep_default_na=False)
    assert {"reason", "failed_at", "steady_from"} <= set(csv.columns)
    assert list(csv["status"]) == ["failed", "ok"] and csv["reason"][0] == rows[0]["reason"]


def test_compare_md_shows_the_seed_that_flew_and_why_the_other_did_not(cases):
    md = (cases["mixed"][0] / "compare.md").read_text()
    row = next(line for line in md.splitlines() if "lqr [measured]" in line)
    assert row.endswith("| 1/2 |") and "n/a" not in row  # the seed that flew shows
    assert "seed 0: failed at t = " in md and cases["mixed"][1][0]["reason"] in md
    assert "'steady' is t >= 1.5 s" in md  # half of this 3 s flight, as computed
    assert "quoted" not in md  # a hover is not the paper's scenario


def test_every_flight_failed_still_writes_every_output(cases):
    out = cases["all"][0]
    (entry,) = json.loads((out / "compare.json").read_text())["summary"]
    assert (entry["flown"], entry["failed"], len(entry["failures"])) == (0, 2, 2)
    assert entry["rmse_x"] is None  # NaN: no number for what did not fly
    md = (out / "compare.md").read_text()
    assert "| 0/2 |" in md and "seed 1: failed" in md
    page = (out / "report.html").read_text()
    assert "none flew" in page and "seed 1 failed at t = " in page


def test_the_report_names_the_failure_and_what_flew(cases):
    out, rows = cases["mixed"][:2]
    page = (out / "report.html").read_text()
    assert "lqr: " in page and "(1/2 flew)" in page
    assert f"seed 0 failed at t = {rows[0]['failed_at']:.2f} s" in page
    # the report command writes it again from the folder's files alone
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    again = (out / "report.html").read_text()
    assert "(1/2 flew)" in again and "lqr: " in again
    assert f"seed 0 failed at t = {rows[0]['failed_at']:.2f} s" in again
    assert rows[0]["reason"] in again


def test_a_sweep_lists_its_failed_flights_with_reason(cases, tmp_path):
    from quadmpc.experiments.campaign import campaign_from_table
    from quadmpc.experiments.sweep import sweep

    write_case(tmp_path, MIXED)
    campaign = campaign_from_table({"name": "mixed", "seeds": 2, "grid": {
        "scenario": [f"hover-{MIXED:g}-0.toml"], "controller": ["lqr"]}}, tmp_path)
    result = sweep(campaign, tmp_path / "sweep", workers=1, progress=False)
    assert (result.stored, result.failed) == (2, 1)
    failures = pd.read_csv(tmp_path / "sweep" / "failures.csv")
    assert list(failures["seed"]) == [0] and failures["reason"][0]
    md = (tmp_path / "sweep" / "summary.md").read_text()
    assert "seed 0: failed at t = " in md and failures["reason"][0] in md
    assert "Flights that did not fly" in (tmp_path / "sweep" / "report.html").read_text()


@pytest.mark.slow
def test_the_command_line_compare_of_the_mixed_case(tmp_path, capsys):
    """The crashing case of the issue, on the command line: exit 0, every output, and the
    scenario file's own seed (4) unless --seed is given."""
    toml = write_case(tmp_path, MIXED, seed=4)
    out = tmp_path / "cmp"
    assert main(["compare", str(toml), "--controllers", "lqr,lqr-i", "--seeds", "2",
                 "--workers", "1", "--quiet", "--out", str(out)]) == 0
    data = json.loads((out / "compare.json").read_text())
    assert data["seeds"] == [4, 5] and len(data["flights"]) == 4
    for name in ("compare.csv", "compare.md", "report.html"):
        assert (out / name).stat().st_size > 0
    assert "Seeds: [4, 5]" in capsys.readouterr().out
    shutil.rmtree(out)
    assert main(["compare", str(toml), "--controllers", "lqr", "--seed", "0", "--seeds", "2",
                 "--workers", "1", "--quiet", "--out", str(out), "--json"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)
    assert (entry["flown"], entry["failed"]) == (1, 1)


@pytest.mark.slow
def test_the_report_reads_in_a_browser(cases, tmp_path):
    """Table 3 as a table, the verdict with what flew, what did not and why, captions in
    words and each flight's configuration with its own controller's sections only."""
    from test_animation_report import _browser

    from quadmpc.outputs.files import flight_entry, write_table3

    out, rows, scenario, results = cases["mixed"]
    folder = tmp_path / "mixed"
    shutil.copytree(out, folder)
    entries = [flight_entry(scenario, results[(scenario.label, "lqr", seed)]) for seed in (0, 1)]
    write_table3(folder, entries)
    write_report(folder)
    browser = _browser()
    try:
        browser.get((folder / "report.html").resolve().as_uri())
        browser.implicitly_wait(5)
        table3 = browser.find_elements("css selector", "table.table3 tbody tr")
        assert len(table3) == 4 and "quoted" in table3[0].text
        assert "steady" in browser.find_element("css selector", "table.table3 thead").text
        head = browser.find_element("css selector", "table.verdict thead").text
        assert "runner-up" in head
        verdict = browser.find_element("css selector", "table.verdict tbody").text
        assert "(1/2 flew)" in verdict and f"seed 0 failed at t = {rows[0]['failed_at']:.2f} s" \
            in verdict and rows[0]["reason"] in verdict
        captions = [c.text for c in browser.find_elements("css selector", "figcaption")]
        assert captions and all(c.startswith(("Tracking error", "3-D path")) and
                                "of every controller on hover" in c for c in captions)
        shown = browser.find_elements("css selector", "details")
        assert len(shown) == len(list((folder / "flights").glob("*.config.json"))) > 0
        browser.execute_script("document.querySelectorAll('details').forEach("
                               "d => d.open = true)")
        config = browser.find_element("css selector", "details pre").text
        assert '"lqr"' in config and '"mpc"' not in config and '"se3"' not in config
    finally:
        browser.quit()


def _row(seed, status, x, controller="lqr", scenario="hover"):
    from quadmpc.experiments.compare import _MEANS

    flew = status == "ok"
    return {"scenario": scenario, "plant": "quadmpc", "controller": controller, "seed": seed,
            "status": status, "reason": "" if flew else "tilt 90 deg exceeds 80 deg",
            "failed_at": float("nan") if flew else 1.5, "steady_from": 1.0,
            **{k: (x if flew else float("nan")) for k in _MEANS}}


def test_mean_and_spread_are_over_what_flew_and_none_when_nothing_did():
    from quadmpc.experiments.compare import aggregate

    (two,) = aggregate([_row(0, "ok", 0.1), _row(1, "failed", 0), _row(2, "ok", 0.3)])
    assert (two["n"], two["flown"], two["failed"]) == (3, 2, 1)
    assert two["rmse_x"] == pytest.approx(0.2) and two["rmse_x_std"] == pytest.approx(0.1)
    assert two["failures"] == [{"seed": 1, "status": "failed",
                                "reason": "tilt 90 deg exceeds 80 deg", "failed_at": 1.5}]
    (none,) = aggregate([_row(0, "failed", 0), _row(1, "failed", 0)])
    assert none["flown"] == 0 and math.isnan(none["rmse_x"]) and math.isnan(none["rmse_x_std"])


def test_the_ranking_puts_controllers_that_flew_every_seed_first():
    """Three controllers on three seeds: se3 has the smallest mean but over the one seed it
    flew; lqr and lqr-i flew all three. The best is lqr, the runner-up lqr-i with its margin;
    se3 (1/3) ranks after them."""
    from quadmpc.experiments.compare import aggregate
    from quadmpc.outputs.report_html import ranking

    def flights(controller, values):
        return [_row(s, "ok" if v is not None else "failed", v or 0, controller)
                for s, v in enumerate(values)]

    summary = aggregate(flights("lqr", [0.1, 0.1, 0.1]) + flights("lqr-i", [0.2, 0.1, 0.15])
                        + flights("se3", [0.05, None, None]))
    best, runner_up = ranking(summary)
    root3 = math.sqrt(3)  # the same error on x, y and z
    assert best == f"lqr: {0.1 * root3:.4f} m (3/3 flew)"
    assert runner_up == (f"lqr-i: {0.15 * root3:.4f} m (3/3 flew), "
                         f"+{0.05 * root3:.4f} m, 50 % more")
    # with se3 gone, nothing changes; with lqr gone, lqr-i is best and se3 is not runner-up
    assert ranking(summary[:2]) == (best, runner_up)
    best, runner_up = ranking(summary[1:])
    assert best.startswith("lqr-i:") and runner_up == (
        f"se3: {0.05 * root3:.4f} m (1/3 flew), over fewer seeds: no margin")


def test_the_overlay_figures_fly_the_first_seed_every_controller_flew():
    from types import SimpleNamespace

    from quadmpc.experiments.compare import overlay_seed

    def flew(status):
        return SimpleNamespace(status=status)

    results = {("hover", "lqr", 0): flew("failed"), ("hover", "se3", 0): flew("ok"),
               ("hover", "lqr", 1): flew("ok"), ("hover", "se3", 1): flew("failed"),
               ("hover", "lqr", 2): flew("ok"), ("hover", "se3", 2): flew("ok"),
               ("circle", "lqr", 0): flew("ok"), ("circle", "se3", 0): flew("ok")}
    assert overlay_seed(results, "hover", (0, 1, 2)) == 2
    assert overlay_seed(results, "circle", (0,)) == 0
    results[("hover", "lqr", 2)] = flew("failed")  # no seed that all flew: the first
    assert overlay_seed(results, "hover", (0, 1, 2)) == 0
