"""``quadmpc certify``: the certifier replicates the compiled QP's decisions region by region,
its bound covers sampled QPs and is tight on a dense 2-D slice; bad boxes are one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadmpc.cli import main
from quadmpc.controllers.lpv_mpc._qp_kernel import solve_qp
from quadmpc.export.certify import certify_point
from quadmpc.export.certify_core import Certifier
from quadmpc.export.certify_box import hover_moments
from quadmpc.export.certify_problem import ParametricQP, builder
from quadmpc.scenarios import load_scenario

SCENARIO = "examples/crazyflie-export.toml"
# theta: attitude error (3), spinning moments (3), previous input (3), disturbance (3), thrust,
# yaw ramp


@pytest.fixture(scope="module")
def problem():
    b = builder(load_scenario(SCENARIO))
    return b, b.parametric(np.zeros(4)), hover_moments(b), b.arguments[0][0] * b.arguments[0][1]


def _box(moments, hover, error=0.0, previous=(0.0, 0.0, 0.0)):
    lo, hi = np.zeros(14), np.zeros(14)
    lo[:3], hi[:3] = -error, error
    lo[6:9], hi[6:9] = -np.asarray(previous) * moments, np.asarray(previous) * moments
    lo[12] = hi[12] = hover
    return lo, hi


def _iterations(pqp, thetas):
    """The compiled solver's (numba kernel's) iterations and statuses at each theta."""
    out = []
    for theta in thetas:
        f, lower, upper = pqp.data(theta)
        _, status, iterations, _ = solve_qp(pqp.H, f, pqp.A, lower, upper, 200)
        out.append((iterations, status))
    return np.array(out)


def test_the_replica_takes_the_compiled_solvers_decisions(problem):
    """Inside every region the compiled solver's iteration count is the region's (equal, not
    just bounded): a wrong tie-break, drop rule or step would give another count there."""
    _, pqp, moments, hover = problem
    lo, hi = _box(moments, hover, error=0.1, previous=(1.0, 1.0, 1.0))
    cert = certify_point(pqp, lo, hi, keep_regions=True)
    r = cert.result
    assert r.complete and r.bound >= 2 and r.leaves > 10     # the rotor rows bind in it
    thetas = np.random.default_rng(7).uniform(lo, hi, (10_000, 14))
    solved = _iterations(pqp, thetas)
    assert np.all(solved[:, 1] == 1)
    free = hi > lo
    u = ((thetas - 0.5 * (lo + hi)) / np.where(free, 0.5 * (hi - lo), 1.0))[:, free]
    inside = _check_regions(r.regions, u, solved)
    assert inside.mean() > 0.99          # all but the points within 1e-7 of a boundary
    assert r.bound >= solved[:, 0].max()


def _check_regions(regions, u, solved) -> np.ndarray:
    """Asserts the compiled count equals each region's at the points strictly inside it;
    which points lie in a region."""
    inside = np.zeros(len(u), bool)
    for G, h, iterations, _, _ in regions:
        margin = 1e-7 * np.linalg.norm(G, axis=1) if len(h) else np.zeros(0)
        here = np.all(u @ G.T <= h - margin, axis=1) if len(h) else np.ones(len(u), bool)
        assert np.all(solved[here, 0] == iterations), (iterations, solved[here, 0])
        inside |= here
    return inside


def test_the_bound_is_tight_on_a_dense_2d_slice(problem):
    """Roll and pitch of the previous moments over 1.5 times what the rotors give at hover
    (the rest fixed): the certified bound is the largest count on a 150 x 150 grid."""
    _, pqp, moments, hover = problem
    lo, hi = _box(moments, hover, previous=(1.5, 1.5, 0.0))
    cert = certify_point(pqp, lo, hi)
    assert cert.result.complete and cert.result.bound >= 2
    grid = np.linspace(0.0, 1.0, 150)
    thetas = np.repeat(lo[None], grid.size ** 2, axis=0)
    a, b = np.meshgrid(grid, grid)
    thetas[:, 6] = lo[6] + a.ravel() * (hi[6] - lo[6])
    thetas[:, 7] = lo[7] + b.ravel() * (hi[7] - lo[7])
    assert _iterations(pqp, thetas)[:, 0].max() == cert.result.bound


def _dropping_qp() -> ParametricQP:
    """A small QP (3 variables, 4 two-sided rows, f linear in a 2-D theta) on which the
    dual active-set method drops active constraints: adding one drives another's
    multiplier to zero (the Crazyflie boxes never do)."""
    rng = np.random.default_rng(24)
    M = rng.normal(size=(3, 3))
    A, F = rng.normal(size=(4, 3)), 3.0 * rng.normal(size=(3, 2))
    return ParametricQP(M @ M.T + 3.0 * np.eye(3), A, F, np.zeros(3), np.zeros((4, 2)),
                        -0.5 * np.ones(4), np.zeros((4, 2)), 0.5 * np.ones(4))


def test_the_replica_drops_constraints_as_the_compiled_solver_does():
    """Where the method drops a constraint (its partial step), the replica follows: the
    compiled count equals the region's inside every region, regions reached through a drop
    included, and sampled points lie in those."""
    pqp = _dropping_qp()
    r = Certifier(pqp, -np.ones(2), np.ones(2), keep_regions=True).run()
    assert r.complete and r.drops > 0 and set(r.statuses) == {1}
    thetas = np.random.default_rng(3).uniform(-1.0, 1.0, (10_000, 2))
    solved = _iterations(pqp, thetas)
    inside = _check_regions(r.regions, thetas, solved)
    assert inside.mean() > 0.99
    through_drops = _check_regions([g for g in r.regions if g[4] > 0], thetas, solved)
    assert through_drops.sum() > 100       # the drop branch is exercised, not just counted
    assert r.bound == solved[:, 0].max()


def _write(tmp_path, text):
    path = tmp_path / "box.toml"
    path.write_text(text)
    return str(path)


ONE_POINT = ("[schedule]\nroll_rate = [0.0]\npitch_rate = [0.0]\nyaw_rate = [0.0]\n"
             "omega_net = [0.0]\n")


@pytest.mark.parametrize("text", [
    "[attitude_error]\nlower = [0.1, 0, 0]\nupper = [0, 0, 0]\n",        # lower > upper
    "[attitude_error]\nlower = [0, 0]\nupper = [0, 0]\n",                # wrong size
    "[wind]\nlower = [0]\nupper = [1]\n",                                # unknown group
    "[schedule]\nroll_rate = []\n",                                      # empty grid
    "[thrust]\nlower = 'a'\nupper = [1]\n",                              # not numbers
    "[thrust\n",                                                         # not TOML
])
def test_a_bad_box_is_one_config_error_line(tmp_path, capsys, text):
    assert main(["certify", SCENARIO, "--box", _write(tmp_path, text)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("quadmpc: error: --box") and "\n" not in err


@pytest.fixture(scope="module")
def one_point_certificate(tmp_path_factory):
    """``quadmpc certify --json`` over the default box at the grid's centre point only."""
    folder = tmp_path_factory.mktemp("certificate")
    box = folder / "box.toml"
    box.write_text(ONE_POINT)
    import contextlib
    import io

    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        assert main(["certify", SCENARIO, "--box", str(box), "--json"]) == 0
    path = folder / "cert.json"
    path.write_text(buffer.getvalue())
    return path, json.loads(buffer.getvalue())


def test_certify_prints_the_bound_and_its_cycles(tmp_path, capsys, one_point_certificate,
                                                 problem):
    """--json: the bound of the box's one grid point, the cap one above it, the cycles by
    the export's cost model and whether they fit half of a 500 Hz loop at 168 MHz."""
    from quadmpc.export.data import controller_data
    from quadmpc.export.flops import budget_flops, worst_case_flops

    _, out = one_point_certificate
    sizes = controller_data(load_scenario(SCENARIO)).flop_sizes
    assert out["complete"] and out["grid_points"] == 1 and out["bound"] >= 1
    assert out["cap"] == out["bound"] + 1
    assert out["cap_flops"] == worst_case_flops(sizes, out["cap"])
    assert out["fits"] == (out["cap_flops"] <= budget_flops())
    assert main(["certify", SCENARIO, "--box", _write(tmp_path, ONE_POINT)]) == 0
    text = capsys.readouterr().out
    assert f"at most {out['bound']} QP iterations" in text
    # the bound is attained: the compiled solver at the worst region's centre takes it
    _, pqp, _, _ = problem
    (point,) = out["points"]
    assert _iterations(pqp, [np.array(point["worst_theta"])])[0, 0] == out["bound"]




@pytest.mark.slow
def test_the_export_takes_the_certified_cap(tmp_path, one_point_certificate):
    """The certified bound + 1 fits the budget here: the export's cap, and its README says so."""
    from quadmpc.export.commands import export

    path, cert = one_point_certificate
    assert cert["complete"] and cert["fits"]
    figures = export(load_scenario(SCENARIO), tmp_path / "out", certificate=str(path))
    assert figures["sizes"]["MAX_ITERATIONS"] == cert["bound"] + 1 != \
        load_scenario(SCENARIO).mpc.qp_max_iterations
    readme = (tmp_path / "out" / "README.md").read_text()
    assert f"the export takes {cert['bound'] + 1} as its cap" in readme


def test_a_certificate_of_another_box_is_refused(tmp_path, capsys, one_point_certificate):
    _, cert = one_point_certificate
    cert["box"]["bounds"]["attitude_error"][1][0] *= 2.0      # not the certified box
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(cert))
    code = main(["export", SCENARIO, "--out", str(tmp_path / "out"), "--certificate",
                 str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "another QP or box" in err and "\n" not in err
    assert not (tmp_path / "out").exists()


def test_a_certificate_with_a_region_not_stopping_optimal_is_refused(
        tmp_path, capsys, one_point_certificate):
    """The budget figures take every QP at the grid points to stop optimal: one region at the
    iteration limit (status -2) refuses the certificate in one line, fingerprint and all."""
    _, cert = one_point_certificate
    cert = json.loads(json.dumps(cert))
    cert["points"][0]["statuses"]["-2"] = 1
    path = tmp_path / "cert.json"
    path.write_text(json.dumps(cert))
    code = main(["export", SCENARIO, "--out", str(tmp_path / "out"), "--certificate",
                 str(path)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "do not stop optimal" in err and "\n" not in err
    assert not (tmp_path / "out").exists()



CERTIFICATE = "examples/crazyflie-export.certificate.json"


@pytest.mark.parametrize("example", ["examples/crazyflie-export.toml",
                                     "examples/crazyflie-export-fast.toml"])
def test_the_shipped_certificate_is_for_the_examples_qp_and_default_box(example):
    """The Crazyflie examples' certificate (both have the same QP) still certifies their QP
    over the default box: a change of the package's arrays or of the box fails it (certify
    again, docs/export.md); its cap is the bound + 1 and fits the budget."""
    from quadmpc.export.certify_box import default_box
    from quadmpc.export.certify_export import certificate_sentence, read_certificate
    from quadmpc.export.data import controller_data

    scenario = load_scenario(example)
    cert = read_certificate(CERTIFICATE, scenario, controller_data(scenario).flop_sizes)
    assert cert["box"] == json.loads(json.dumps(default_box(builder(scenario)).as_dict()))
    assert cert["cap"] == cert["bound"] + 1 and cert["fits"]
    # the README claims the grid points only, not the box between them
    sentence = certificate_sentence(cert, cert["cap"])
    assert f"at most {cert['bound']} QP iterations at the box's {cert['grid_points']} " \
        "scheduling grid points (sampled between them" in sentence
    assert cert["grid_points"] == len(default_box(builder(scenario)).points()) > 1


@pytest.mark.slow
def test_a_sil_take_offs_qps_are_rebuilt_with_the_apps_counts(tmp_path):
    """The firmware-in-the-loop take-off's first 0.3 s (the QP at its cap of 8, then free):
    each step's QP rebuilt from the app's inputs and outputs takes the app's count (capped)
    under the compiled kernel and commands its moments, so the parameters checked against a
    box are the ones the app solved; those inside the default box stay within the shipped
    certificate's bound."""
    from quadmpc.export.certify_box import default_box
    from quadmpc.export.certify_flight import fly_recorded, inside, replay, step_parameters
    from quadmpc.export.commands import export

    fast = load_scenario("examples/crazyflie-export-fast.toml")
    scenario = fast.with_(duration=0.3, steady_from=None, start="takeoff")
    export(fast, tmp_path / "app", target="crazyflie")
    result, controller = fly_recorded(scenario, tmp_path / "app")
    assert result.status == "ok"
    qps = step_parameters(controller.records, scenario)
    qp_builder = builder(scenario)
    counts, moments = replay(qp_builder, qps)
    flew = ~qps["fallback"]        # the app's own QP solution flew: compare the moments
    assert len(counts) == 150 and qps["fallback"].any() and flew.sum() > 20
    assert np.array_equal(np.minimum(counts, qp_builder.max_iterations), qps["app_iterations"])
    scale = np.abs(qps["moments"][flew]).max()
    assert np.abs(moments[flew] - qps["moments"][flew]).max() < 1e-4 * scale   # float32 app
    ok = inside(default_box(qp_builder), qp_builder.names, qps)
    bound = json.loads(open(CERTIFICATE).read())["bound"]
    assert ok.sum() > 10 and np.all(counts[ok] <= bound)


def test_an_lp_that_fails_numerically_leaves_the_point_not_certified(problem, monkeypatch):
    """An LP stopping neither optimal nor infeasible (forced here on the fifth LP) neither
    keeps nor drops a region: the point is not certified (no bound), the failure named."""
    from quadmpc.export import certify_lp

    _, pqp, moments, hover = problem
    lo, hi = _box(moments, hover, error=0.1, previous=(1.0, 1.0, 1.0))
    real, calls = certify_lp.solve_lp, []

    def failing(*args):
        calls.append(1)
        if len(calls) == 5:
            raise certify_lp.LPFailure("forced: a numerical failure")
        return real(*args)

    monkeypatch.setattr(certify_lp, "solve_lp", failing)
    r = certify_point(pqp, lo, hi).result
    assert len(calls) == 5 and not r.complete and "forced" in r.lp_failure
    monkeypatch.undo()
    assert certify_point(pqp, lo, hi).result.complete


def test_only_an_infeasible_lp_is_an_empty_region(monkeypatch):
    """The solver's statuses, on whichever path this scipy takes (HiGHS directly from scipy
    1.15, else ``linprog``): infeasible is None, optimal the point, any other status raises."""
    from types import SimpleNamespace

    from quadmpc.export import certify_lp

    empty = (np.zeros(1), np.array([[1.0], [-1.0]]), np.array([-0.5, -0.5]), -np.ones(1),
             np.ones(1))                                           # u <= -0.5, u >= 0.5
    assert certify_lp.solve_lp(*empty) is None
    one = certify_lp.solve_lp(np.ones(1), np.array([[-1.0]]), np.array([0.5]), -np.ones(1),
                              np.ones(1))                          # min u, u >= -0.5
    assert np.allclose(one, [-0.5])
    if certify_lp._highs is None:
        monkeypatch.setattr(certify_lp, "linprog", lambda *a, **k: SimpleNamespace(
            status=4, message="forced numerical difficulties", x=None))
    else:
        real = certify_lp._solver()

        class Failing:
            def __getattr__(self, name):
                return getattr(real, name)

            def getModelStatus(self):
                return certify_lp._highs.HighsModelStatus.kSolveError

        monkeypatch.setattr(certify_lp, "_solver", lambda: Failing())
    with pytest.raises(certify_lp.LPFailure):
        certify_lp.solve_lp(*empty)


def test_the_grid_points_are_certified_in_spawned_workers_without_fork(problem, monkeypatch):
    """Where fork does not exist (Windows) --jobs spawns its workers: the same results as
    certified in this process."""
    import multiprocessing

    from quadmpc.export import certify as certify_module

    qp_builder, _, moments, hover = problem
    lo, hi = _box(moments, hover, error=0.05)
    jobs = [(qp_builder, np.array(s, float), lo, hi, 0, 1000) for s in ((0, 0, 0, 0),
                                                                         (1, 0, 0, 0))]
    methods = []
    real = multiprocessing.get_context
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    monkeypatch.setattr(multiprocessing, "get_context",
                        lambda method=None: methods.append(method) or real(method))
    spawned = certify_module._run_points(jobs, 2)
    assert methods == ["spawn"]
    here = certify_module._run_points(jobs, 1)
    assert [p["complete"] for p in spawned] == [True, True]
    for a, b in zip(spawned, here):
        assert (a["bound"], a["regions"], a["statuses"]) == (b["bound"], b["regions"],
                                                              b["statuses"])
