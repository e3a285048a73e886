import numpy as np
import pytest

from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.world.scenarios import load_scenario


def _run(config):
    scenario = load_scenario("synthetic")
    return run_survey(scenario, make_planner("lawnmower", scenario, config), config)


def test_budget_ends_the_survey_at_the_budget(fast_config):
    config = fast_config.replace("survey", budget=333.0)
    result = _run(config)
    assert result.end_reason == "budget reached"
    ds = config.vehicle.speed / config.sonar.ping_rate
    assert 333.0 <= result.distance < 333.0 + ds
    assert result.duration == pytest.approx(result.distance / config.vehicle.speed)
    # Trajectory rows at 1 Hz with non-decreasing beam counts.
    traj = result.trajectory
    assert np.all(np.diff(traj["time"]) == pytest.approx(1.0))
    assert np.all(np.diff(traj["beams"]) >= 0) and traj["beams"][-1] <= len(result.beams)


def test_the_same_seed_reproduces_the_run_bit_for_bit(fast_config):
    config = fast_config.replace("survey", budget=200.0)
    a, b = _run(config), _run(config)
    for name in ("x", "y", "z", "omega_xx"):
        np.testing.assert_array_equal(a.beams.field(name), b.beams.field(name))
    c = _run(config.replace("survey", seed=1))
    assert not np.array_equal(a.beams.field("z"), c.beams.field("z"))


def test_replanning_happens_before_the_path_ends(fast_config):
    result = _run(fast_config.replace("survey", budget=800.0))
    replan = fast_config.survey.replan_distance
    lengths = np.cumsum([p["path_length"] for p in result.plans])
    assert len(result.plans) >= 3
    for k, record in enumerate(result.plans[1:], start=1):
        # Plan k is asked for when `replan` metres of the paths before it remain.
        assert record["distance"] == pytest.approx(lengths[k - 1] - replan, abs=0.5)
