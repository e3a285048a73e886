import json
import math

import numpy as np
import pytest

import bathyplan.planners.bo as bo
from bathyplan.config import RunConfig, SonarConfig, SurveyConfig
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.settings import BOConfig
from bathyplan.survey.runner import run_to_folder
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.vehicle import DubinsPath

FAST_BO = BOConfig(num_restarts=1, raw_samples=16, maxiter=10, mc_samples=32,
                   heading_initial=4, heading_iterations=2, rollout_samples=16, value_across=6,
                   horizon_radius=50.0)


def _config(**survey):
    return RunConfig(
        sonar=SonarConfig(n_beams=16, ping_rate=2.0),
        map=MapConfig(num_inducing=32, minibatch=256, steps_per_second=1.0),
        bo=FAST_BO,
        survey=SurveyConfig(budget=300.0, chunk_duration=20.0, **survey),
    ).replace("metrics", interval=100.0, stride=8, save_checkpoints=False)


def _plans(out):
    return [json.loads(line) for line in (out / "plans.jsonl").read_text().splitlines()]


def _run(tmp_path, name, planner="nonmyopic", config=None):
    scenario = load_scenario("synthetic")
    out = tmp_path / name
    run_to_folder(scenario, planner, config or _config(), out, figures=False)
    return scenario, out


def test_nonmyopic_survey_paths_stay_in_the_area_and_respect_the_turning_radius(tmp_path):
    scenario, out = _run(tmp_path, "nm")
    plans = _plans(out)
    assert plans[0]["outcome"] == "initial"
    assert {p["outcome"] for p in plans[1:]} <= {"full tree", "partial tree"}
    assert all(p["tree_nodes"] == 13 for p in plans[1:] if p["outcome"] == "full tree")
    x0, y0, x1, y1 = scenario.area.bounds
    margin = FAST_BO.path_margin
    previous_end = None
    for p in plans:
        start = p["start"]
        if previous_end is not None:  # each path begins exactly where the previous one ended
            np.testing.assert_allclose(start, previous_end, atol=1e-3)
        end = (*p["viewpoint"], p["heading"])
        path = DubinsPath([bo.Pose(*start), bo.Pose(*end)], 10.0)
        poses = path.sample_every(0.25)
        assert (poses[:, 0] >= x0 - margin).all() and (poses[:, 0] <= x1 + margin).all()
        assert (poses[:, 1] >= y0 - margin).all() and (poses[:, 1] <= y1 + margin).all()
        step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        turn = np.abs((np.diff(poses[:, 2]) + math.pi) % (2 * math.pi) - math.pi)
        assert (turn / np.maximum(step, 1e-9)).max() <= 1 / 10.0 * 1.02
        previous_end = [round(v, 4) for v in end]
    assert json.loads((out / "summary.json").read_text())["distance_m"] >= 300.0


def test_an_injected_planner_timeout_falls_back_to_the_myopic_result(tmp_path):
    # Each plan is charged more time than the vehicle has left on its path: no tree.
    _, out = _run(tmp_path, "late", config=_config(fixed_plan_time=1e6))
    outcomes = [p["outcome"] for p in _plans(out)[1:]]
    assert outcomes and set(outcomes) == {"myopic fallback"}
    assert all(not p["heading_optimised"] for p in _plans(out)[1:])


def test_an_injected_botorch_failure_falls_back_and_the_survey_completes(tmp_path, monkeypatch):
    real = bo.optimise_ucb

    def batch_fails(posterior, bounds, beta, q, *args, **kwargs):
        if q > 1:
            raise RuntimeError("injected BoTorch failure")
        return real(posterior, bounds, beta, q, *args, **kwargs)

    monkeypatch.setattr(bo, "optimise_ucb", batch_fails)
    _, out = _run(tmp_path, "qfail")
    plans = _plans(out)[1:]
    assert {p["outcome"] for p in plans} == {"myopic fallback"}
    assert all("injected" in p["tree_error"] for p in plans)

    def all_fail(*args, **kwargs):
        raise RuntimeError("injected BoTorch failure")

    monkeypatch.setattr(bo, "optimise_ucb", all_fail)
    _, out = _run(tmp_path, "allfail")
    assert {p["outcome"] for p in _plans(out)[1:]} == {"random fallback"}
    assert json.loads((out / "summary.json").read_text())["distance_m"] >= 300.0


@pytest.mark.parametrize("planner", ["nonmyopic", "myopic"])
def test_fixed_clock_reproduces_plans_and_metrics_exactly(tmp_path, planner):
    runs = [_run(tmp_path, f"{planner}{k}", planner)[1] for k in range(2)]

    def decisions(out):
        return [{k: v for k, v in p.items() if k != "timing"} for p in _plans(out)]

    assert decisions(runs[0]) == decisions(runs[1])
    assert (runs[0] / "metrics.csv").read_bytes() == (runs[1] / "metrics.csv").read_bytes()
    assert len(decisions(runs[0])) >= 3


def test_a_viewpoint_on_the_vehicle_is_pushed_out_to_a_real_segment():
    scenario = load_scenario("synthetic")
    planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(-1.0, 1.0), 10.0, FAST_BO)
    x0, y0, _, _ = scenario.area.bounds
    start = bo.Pose(x0 + 10.0, y0 + 10.0, 0.0)  # the corner of the search region
    for xy in ([start.x, start.y], [start.x + 3.0, start.y]):
        moved = planner.reachable(start, np.array(xy))
        assert np.hypot(moved[0] - start.x, moved[1] - start.y) >= 20.0 - 1e-9
        path = planner._edge(start, *moved)
        assert path.length >= 20.0
