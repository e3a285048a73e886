import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.settings import BOConfig
from bathyplan.registry import make_planner
from bathyplan.survey.live import LiveSession
from bathyplan.survey.mapping import scenario_map
from bathyplan.survey.runner import run_to_folder
from bathyplan.survey.settings import SurveyConfig
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import SonarConfig

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "replay_run.py"
# Without the non-myopic planner's round (tests/planners/test_opening.py), so that a session's
# first plan is the tree's.
FAST_BO = BOConfig(num_restarts=1, raw_samples=16, maxiter=10, mc_samples=32,
                   heading_initial=4, heading_iterations=2, rollout_samples=16, value_across=6,
                   horizon_radius=50.0, opening="none")


def _example():
    spec = importlib.util.spec_from_file_location("replay_run", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_session_refuses_a_map_planner_without_a_map_and_mismatched_beams():
    scenario = load_scenario("synthetic")
    config = RunConfig()
    with pytest.raises(ConfigError, match="plans on a map"):
        LiveSession(scenario.area, make_planner("nonmyopic", scenario, config))
    session = LiveSession(scenario.area, make_planner("lawnmower", scenario, config))
    with pytest.raises(ValueError, match="same number"):
        session.add_beams(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros((3, 3)))


def test_a_session_plans_from_beams_it_is_given_and_samples_the_path():
    scenario = load_scenario("synthetic")
    config = RunConfig(bo=FAST_BO)
    online = scenario_map(scenario, MapConfig(num_inducing=32, minibatch=256), seed=0)
    session = LiveSession(scenario.area, make_planner("nonmyopic", scenario, config), online)
    x0, y0, x1, y1 = scenario.area.bounds
    rng = np.random.default_rng(0)
    x, y = rng.uniform(x0, 0.5 * (x0 + x1), 5000), rng.uniform(y0, y1, 5000)
    session.add_beams(x, y, scenario.bathymetry.sample(x, y), np.full((5000, 3), [0.01, 0, 0.01]))
    assert session.train_for(10.0) == round(10.0 * online.config.steps_per_second)
    nxt = session.next_path(scenario.start, spacing=4.0)
    assert nxt is not None and nxt.record["outcome"] == "full tree"
    gaps = np.hypot(*np.diff(nxt.poses[:, :2], axis=0).T)
    assert gaps.max() <= 4.0 + 1e-6 and np.allclose(nxt.poses[-1], nxt.path.sample(
        np.array([nxt.path.length]))[0])
    assert len(session.beams) == 5000


@pytest.mark.parametrize("planner", ["nonmyopic", "lawnmower"])
def test_replaying_a_run_through_the_live_api_gives_the_surveys_plans(tmp_path, planner, capsys):
    config = RunConfig(
        sonar=SonarConfig(n_beams=16, ping_rate=2.0),
        map=MapConfig(num_inducing=32, minibatch=256, steps_per_second=1.0),
        bo=FAST_BO, survey=SurveyConfig(budget=300.0, chunk_duration=20.0),
    ).replace("metrics", interval=100.0, stride=8, save_checkpoints=False)
    out = tmp_path / planner
    run_to_folder(load_scenario("synthetic"), planner, config, out, figures=False)
    recorded = [json.loads(line) for line in (out / "plans.jsonl").read_text().splitlines()]
    assert len(recorded) >= 2
    example = _example()
    assert example.main([str(out), "--out", str(tmp_path / "replayed.jsonl")]) == 0
    assert "identical to the survey's" in capsys.readouterr().out
    replayed = [json.loads(line) for line in (tmp_path / "replayed.jsonl").read_text().splitlines()]
    assert [r.get("viewpoint") for r in replayed] == [r.get("viewpoint") for r in recorded]
    # The check can fail: a changed record is reported.
    key = next(k for k in replayed[1] if k != "timing")
    recorded[1][key] = "changed"
    assert example.first_difference(recorded, replayed).startswith(f"plan 1: {key}")
