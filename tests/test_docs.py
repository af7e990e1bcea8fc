"""The code examples in the docs run, and do what they say."""

import re
from pathlib import Path

import numpy as np

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_controllers_md_example_flies(capsys):
    (block,) = _python_blocks(DOCS / "controllers.md")
    namespace: dict = {}
    exec(compile(block, "controllers.md", "exec"), namespace)
    result = namespace["result"]
    assert result.status == "ok" and result.controller == "my-pd"
    steady = result.rmse(20.0)
    assert max(steady["x"], steady["y"], steady["z"]) < 0.1
    assert "'x'" in capsys.readouterr().out


def _toml_blocks(path: Path) -> list[str]:
    return re.findall(r"```toml\n(.*?)```", path.read_text(), flags=re.S)


def test_scenarios_md_example_loads():
    import tomllib

    from quadmpc.scenarios import scenario_from_table

    (block,) = _toml_blocks(DOCS / "scenarios.md")
    scenario = scenario_from_table(tomllib.loads(block))
    assert scenario.name == "wide-circle" and scenario.trajectory.radius == 3.0
    assert scenario.params.mass == 0.75 and scenario.disturbance.enabled


def test_campaigns_md_example_loads():
    import tomllib

    from quadmpc.experiments.campaign import campaign_from_table

    (block,) = _toml_blocks(DOCS / "campaigns.md")
    campaign = campaign_from_table(tomllib.loads(block))
    assert len(campaign.jobs) == 3 * 2 * 4 * 2 * 5


def test_model_md_plant_example_flies(capsys):
    (block,) = _python_blocks(DOCS / "model.md")
    namespace: dict = {}
    exec(compile(block, "model.md", "exec"), namespace)
    result = namespace["result"]
    assert result.status == "ok"
    assert (result.log.state == result.log.state[0]).all()  # the frozen plant never moved
    assert capsys.readouterr().out.startswith("ok")
    # on hover the built-in plant is still too: fly the example's plant on the circle, where
    # the built-in plant moves and the frozen one must not
    from quadmpc import builtin, simulate

    circle = builtin("circle").with_(duration=3.0)
    frozen = simulate(circle, plant=namespace["Frozen"]())
    built_in = simulate(circle)
    assert frozen.status == built_in.status == "ok"
    assert (frozen.log.state == frozen.log.state[0]).all()
    assert np.abs(built_in.log.state[:, 6:9] - frozen.log.state[0, 6:9]).max() > 0.1


def test_estimation_md_example_flies(capsys):
    (block,) = _python_blocks(DOCS / "estimation.md")
    namespace: dict = {}
    exec(compile(block, "estimation.md", "exec"), namespace)
    result = namespace["result"]
    assert result.status == "ok" and not np.isnan(result.log.estimate).all()
    assert max(result.rmse(10.0)[a] for a in "xyz") < 0.05
    assert capsys.readouterr().out.startswith("ok")
