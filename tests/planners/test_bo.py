import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
from linear_operator.utils.errors import NotPSDError

import bathyplan.planners.bo as bo
from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.acquisition import optimise_ucb
from bathyplan.planners.base import PlanningContext
from bathyplan.planners.endgame import greedy_tour
from bathyplan.planners.failsafe import PlanningFailure
from bathyplan.planners.settings import FRONTIER_IN_BATCH, UNSWEPT_SIGMAS, BOConfig
from bathyplan.planners.swept import SweptCells
from bathyplan.survey.mapping import scenario_map
from bathyplan.survey.runner import run_to_folder
from bathyplan.survey.settings import SurveyConfig
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import Beams, BeamStore, FanSwath, SonarConfig
from bathyplan.world.vehicle import DubinsPath

# The tree's and the fail-safes' tests. On these 300 m surveys of `synthetic` the endgame (on by
# default) would fly every plan from the first; its own tests turn it on. The non-myopic
# planner's perimeter opening has its own tests (test_opening.py).
FAST_BO = BOConfig(num_restarts=1, raw_samples=16, maxiter=10, mc_samples=32,
                   heading_initial=4, heading_iterations=2, rollout_samples=16, value_across=6,
                   horizon_radius=50.0, endgame=False, opening="none")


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
    q = FAST_BO.q
    # Every node: q qUCB candidates plus up to two area-wide frontier points; each child expanded.
    assert all(1 + q <= p["tree_nodes"] <= 1 + (q + 2) * (1 + q + 2)
               for p in plans[1:] if p["outcome"] == "full tree")
    radius = FAST_BO.exclusion_turning_radii * 10.0
    for p in plans[1:]:  # no viewpoint inside the excluded disc around the start
        assert math.hypot(p["viewpoint"][0] - p["start"][0],
                          p["viewpoint"][1] - p["start"][1]) >= radius - 1e-6
        assert p["length_ratio"] >= 1.0 - 1e-6
        assert p["layers"]["tree"] == "ok" and p["layers"]["heading"] == "ok"
        assert p["viewpoint"] in p["candidates"] and len(p["candidates"]) >= q
        assert "swept_m2_per_m" in p and "flown_m" in p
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
            raise NotPSDError("injected BoTorch failure")
        return real(posterior, bounds, beta, q, *args, **kwargs)

    monkeypatch.setattr(bo, "optimise_ucb", batch_fails)
    _, out = _run(tmp_path, "qfail")
    plans = _plans(out)[1:]
    assert {p["outcome"] for p in plans} == {"myopic fallback"}
    assert all("injected" in p["tree_error"] for p in plans)

    def all_fail(*args, **kwargs):
        raise PlanningFailure("injected BoTorch failure")

    monkeypatch.setattr(bo, "optimise_ucb", all_fail)
    _, out = _run(tmp_path, "allfail")
    assert {p["outcome"] for p in _plans(out)[1:]} == {"frontier fallback"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["distance_m"] >= 300.0
    assert summary["layer_outcomes"]["tree"] == {"failed": len(_plans(out)) - 1}
    assert summary["layer_outcomes"]["myopic"] == {"failed": len(_plans(out)) - 1}
    assert summary["layer_outcomes"]["frontier"] == {"ok": len(_plans(out)) - 1}

    def frontier_fails(*args, **kwargs):
        raise PlanningFailure("injected frontier failure")

    monkeypatch.setattr(bo._BOPlanner, "_frontier", frontier_fails)
    _, out = _run(tmp_path, "nofrontier")
    plans = _plans(out)[1:]
    assert {p["outcome"] for p in plans} == {"random fallback"}
    assert all("injected frontier" in p["frontier_error"] for p in plans)


def test_botorch_retries_are_counted_per_plan_and_per_run(tmp_path, monkeypatch):
    import bathyplan.planners.acquisition as acquisition

    real = acquisition.optimize_acqf

    def retried(*args, **kwargs):
        warnings.warn("Optimization failed in `gen_candidates_scipy` with the following "
                      "warning(s): [ABNORMAL] Trying again with a new set of initial "
                      "conditions.", RuntimeWarning, stacklevel=2)
        return real(*args, **kwargs)

    monkeypatch.setattr(acquisition, "optimize_acqf", retried)
    # Children expanded one by one, each through optimize_acqf (a batch of siblings is one
    # batched L-BFGS-B, whose retries test_siblings_optimised_together_make_the_same_kind_of_tree
    # counts).
    _, out = _run(tmp_path, "retried", config=_config().replace("bo", batch_siblings=False))
    plans = _plans(out)[1:]
    # The root's myopic optimum, then one qUCB optimisation per expanded node.
    assert all(p["optimiser"]["retried"] == p["optimiser"]["acquisitions"] >= 2 for p in plans)
    # A second failure is BoTorch's own (the injected warning is only the first).
    assert all(0 <= p["optimiser"]["failed_twice"] <= p["optimiser"]["retried"] for p in plans)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["optimiser"]["retried"] == sum(p["optimiser"]["retried"] for p in plans)


def test_a_myopic_optimum_inside_the_excluded_disc_falls_back_to_the_frontier(tmp_path,
                                                                               monkeypatch):
    def inside_the_disc(*args, **kwargs):
        return np.zeros((0, 2)), math.nan  # what optimise_ucb returns when every point is excluded

    monkeypatch.setattr(bo, "optimise_ucb", inside_the_disc)
    _, out = _run(tmp_path, "disc", planner="myopic")
    plans = _plans(out)[1:]
    assert plans and {p["outcome"] for p in plans} == {"frontier fallback"}
    radius = FAST_BO.exclusion_turning_radii * 10.0
    for p in plans:
        assert p["viewpoint"] in p["candidates"]
        assert math.hypot(p["viewpoint"][0] - p["start"][0],
                          p["viewpoint"][1] - p["start"][1]) >= radius - 1e-6


@pytest.mark.parametrize("layer", ["optimise_ucb", "optimise_heading", "path_values"])
def test_a_layer_that_raises_a_programming_error_stops_the_survey(tmp_path, monkeypatch, layer):
    def broken(*args, **kwargs):
        raise TypeError("a bug, not a numerical failure")

    monkeypatch.setattr(bo, layer, broken)
    with pytest.raises(TypeError, match="a bug"):
        _run(tmp_path, f"broken-{layer}")


@pytest.mark.parametrize(("planner", "settings"),
                         [("nonmyopic", {}), ("myopic", {}),
                          ("nonmyopic", {"batch_siblings": False, "closed_form_gradient": False}),
                          ("nonmyopic", {"endgame": True})])
def test_fixed_clock_reproduces_plans_and_metrics_exactly(tmp_path, planner, settings):
    config = _config().replace("bo", **settings)
    runs = [_run(tmp_path, f"{planner}{k}", planner, config)[1] for k in range(2)]

    def decisions(out):
        return [{k: v for k, v in p.items() if k != "timing"} for p in _plans(out)]

    assert decisions(runs[0]) == decisions(runs[1])
    assert (runs[0] / "metrics.csv").read_bytes() == (runs[1] / "metrics.csv").read_bytes()
    assert len(decisions(runs[0])) >= 3
    later = decisions(runs[0])[1:]
    if planner == "nonmyopic" and not settings:
        assert {p["outcome"] for p in later} == {"full tree"}
        assert all(p["layers"]["tree"] == "ok" for p in later)
    if settings.get("endgame"):
        assert "endgame" in {p["outcome"] for p in later}


def _half_surveyed_posterior():
    """A map of `synthetic` whose western half is densely surveyed (low sigma there)."""
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(0)
    x = rng.uniform(x0, 0.5 * (x0 + x1), 20_000)
    y = rng.uniform(y0, y1, 20_000)
    z = scenario.bathymetry.sample(x, y)
    omega = np.full((len(x), 3), [0.01, 0.0, 0.01])
    online.add_beams(x, y, z, omega)
    online.train(300)
    beams = BeamStore()
    beams.append(Beams(x, y, z, omega, np.column_stack([x, y]), np.arange(len(x))))
    return scenario, online.snapshot(), beams


@pytest.mark.parametrize("unswept_sigma", UNSWEPT_SIGMAS)
@pytest.mark.parametrize("objective", ["ucb", "variance"])
@pytest.mark.parametrize("planner_type", [bo.MyopicPlanner, bo.NonMyopicPlanner])
def test_the_root_heads_for_the_unsurveyed_half(planner_type, objective, unswept_sigma):
    _heads_for_the_unsurveyed_half(planner_type, objective=objective, unswept_sigma=unswept_sigma)


@pytest.mark.parametrize("change", [{"rollout_after_edge": True},
                                    {"value_outside_area": False}])
@pytest.mark.parametrize("objective", ["ucb", "variance"])
def test_the_root_heads_for_the_unsurveyed_half_with_the_settings_on_trial(objective, change):
    _heads_for_the_unsurveyed_half(bo.NonMyopicPlanner, objective=objective, **change)


def _heads_for_the_unsurveyed_half(planner_type, **settings):
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    mid = 0.5 * (x0 + x1)
    _, sigma = posterior.predict_relative(np.array([x0 + 30, x1 - 30]), np.array([y0 + 100] * 2))
    assert sigma[0] < 0.3 < 0.9 < sigma[1]  # the set-up: surveyed west, unseen east
    config = dataclasses.replace(FAST_BO, **settings)
    planner = planner_type(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0, config, seed=0)
    start = bo.Pose(mid - 40.0, y0 + 100.0, math.pi / 2)  # in the surveyed half, heading north
    context = PlanningContext(start=start, area=scenario.area, distance=1000.0, time=0.0,
                              remaining_budget=math.inf, map=posterior, beams=beams)
    plan = planner.plan(context)
    assert plan.record["viewpoint"][0] > mid
    assert plan.record["layers"].get("tree", "ok") == "ok"


@pytest.mark.parametrize("objective", ["ucb", "variance"])
def test_siblings_optimised_together_make_the_same_kind_of_tree(objective):
    """``batch_siblings``: the root's children are expanded in one batch; the tree is complete,
    about as large as one expanded child by child, and heads for the unsurveyed half."""
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    mid = 0.5 * (x0 + x1)
    start = bo.Pose(mid - 40.0, y0 + 100.0, math.pi / 2)
    records = {}
    for together in (False, True):
        config = dataclasses.replace(FAST_BO, objective=objective, batch_siblings=together)
        planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0,
                                      config, seed=0)
        context = PlanningContext(start=start, area=scenario.area, distance=1000.0, time=0.0,
                                  remaining_budget=math.inf, map=posterior, beams=beams)
        records[together] = planner.plan(context).record
    alone, batched = records[False], records[True]
    assert batched["outcome"] == "full tree" and batched["layers"]["tree"] == "ok"
    assert batched["viewpoint"][0] > mid
    # As many children as alone, but for a candidate either leaves in the excluded disc.
    assert abs(batched["tree_nodes"] - alone["tree_nodes"]) <= 2
    # A batch whose L-BFGS-B fails for a child (not its iteration limit) optimises that child
    # again alone, counted as a retry and one more optimisation.
    acquisitions, retried = batched["optimiser"]["acquisitions"], batched["optimiser"]["retried"]
    assert alone["optimiser"]["acquisitions"] <= acquisitions
    assert acquisitions <= alone["optimiser"]["acquisitions"] + retried


@pytest.mark.parametrize("change", [{"q": 1}, {"frontier_in_batch": "always"}])
def test_siblings_together_need_a_qucb_batch_without_pending_points(change):
    with pytest.raises(ConfigError, match="batch_siblings"):
        BOConfig(batch_siblings=True, **change)
    # By default they are batched only where they can be: these settings expand one by one.
    assert not bo.NonMyopicPlanner.batch_siblings_for(BOConfig(**change))


def test_auto_batches_and_closes_the_gradient_for_the_nonmyopic_planner_only():
    """campaign-v26 flew both for the non-myopic planner; the myopic one's campaigns flew
    neither (it has no tree, and its UCB optimum keeps autograd's rounding)."""
    config = BOConfig()
    assert config.batch_siblings == "auto" and config.closed_form_gradient == "auto"
    assert bo.NonMyopicPlanner.batch_siblings_for(config)
    assert bo.NonMyopicPlanner.closed_form_gradient_for(config)
    assert not bo.MyopicPlanner.batch_siblings_for(config)
    assert not bo.MyopicPlanner.closed_form_gradient_for(config)
    off = BOConfig(batch_siblings=False, closed_form_gradient=False)
    assert not bo.NonMyopicPlanner.batch_siblings_for(off)
    assert not bo.NonMyopicPlanner.closed_form_gradient_for(off)
    assert bo.MyopicPlanner.closed_form_gradient_for(BOConfig(closed_form_gradient=True))


@pytest.mark.parametrize("name", ["batch_siblings", "closed_form_gradient"])
def test_the_batch_and_gradient_settings_refuse_other_words(name):
    with pytest.raises(ConfigError, match=name):
        BOConfig(**{name: "yes"})


def test_candidates_inside_the_excluded_disc_are_never_proposed():
    scenario, posterior, _ = _half_surveyed_posterior()
    _, y0, x1, _ = scenario.area.bounds
    # The vehicle in the unseen half: UCB is high right around it.
    centre = (x1 - 60.0, y0 + 100.0, 40.0)
    bounds = np.array([[centre[0] - 50, centre[1] - 50], [centre[0] + 50, centre[1] + 50]])
    for seed in range(3):
        candidates, _ = optimise_ucb(posterior, bounds, 100.0, 3, seed, 1, 16, 10, 32,
                                     exclude=centre)
        assert len(candidates) >= 1
        assert (np.hypot(candidates[:, 0] - centre[0], candidates[:, 1] - centre[1])
                >= centre[2]).all()


def test_the_frontier_sees_unswept_seabed_between_the_search_region_and_the_area_edge():
    """All of `synthetic` swept but an 8 m strip along the western half of its northern edge,
    outside the search region (the area shrunk by 10 m): only a frontier that looks up to the
    area's edge points at the region's edge beside it."""
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    mid = 0.5 * (x0 + x1)
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(0)
    x = rng.uniform(x0, x1, 60_000)
    y = rng.uniform(y0, y1, 60_000)
    keep = (y < y1 - 8.0) | (x > mid)
    x, y = x[keep], y[keep]
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.full((len(x), 3), [0.01, 0, 0.01]))
    online.train(200)
    swept = SweptCells.for_area(scenario.area, 4.0)
    swept.add(x, y)
    belief = bo.Belief(online.snapshot(), swept)
    start = bo.Pose(mid + 50.0, 0.5 * (y0 + y1), 0.0)
    found = {}
    for to_edge in (False, True):
        config = dataclasses.replace(FAST_BO, frontier_to_area_edge=to_edge)
        planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0,
                                      config, seed=0)
        points = planner._frontier(belief, start)
        region_top = y1 - config.border_margin
        assert np.all(points[:, 1] <= region_top + 1e-9)  # viewpoints stay in the region
        found[to_edge] = np.any((points[:, 1] == pytest.approx(region_top)) & (points[:, 0] < mid))
    assert found == {False: False, True: True}


@pytest.mark.parametrize("depth", [0, 1])
@pytest.mark.parametrize("where", FRONTIER_IN_BATCH)
def test_frontier_points_join_the_batch_of_q_children_where_asked(where, depth):
    """``frontier_in_batch``: where it applies, a node has q children, the frontier points among
    them and qUCB's the rest (as in the paper's tree); elsewhere q qUCB children plus the
    frontier points."""
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    config = dataclasses.replace(FAST_BO, frontier_in_batch=where)
    in_batch = where == "always" or (where == "below_root" and depth > 0)
    planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0,
                                  config, seed=0)
    swept = SweptCells.for_area(scenario.area, config.coverage_cell)
    swept.add(beams.field("x"), beams.field("y"))
    belief = bo.Belief(posterior, swept)
    start = bo.Pose(0.5 * (x0 + x1) - 40.0, y0 + 100.0, math.pi / 2)
    frontier = planner._frontier(belief, start)
    assert len(frontier) >= 1
    children = planner._expand(bo.Node(start, depth, belief=belief)).poses
    xy = np.array([[p.x, p.y] for p in children])
    assert len(children) == (config.q if in_batch else config.q + len(frontier))
    for point in frontier:
        assert np.hypot(*(xy - point).T).min() < 1e-9
    assert (np.hypot(xy[:, 0] - start.x, xy[:, 1] - start.y) >= planner.exclusion_radius).all()


def test_an_unknown_frontier_in_batch_value_is_refused():
    with pytest.raises(ConfigError, match="frontier_in_batch"):
        BOConfig(frontier_in_batch=True)


@pytest.mark.parametrize("ftol", [-1e-3, 1.0, 2.0])
def test_the_mc_tolerance_must_be_a_share_below_one(ftol):
    with pytest.raises(ConfigError, match="mc_ftol"):
        BOConfig(mc_ftol=ftol)


def test_after_its_edge_a_childs_rollout_leaves_out_what_the_edge_sweeps():
    """``[bo] rollout_after_edge``: the same children, edges and rewards; a child reached across
    unseen seabed has a rollout well below the paper's (its edge swept the disc behind it),
    one reached across surveyed seabed keeps about the paper's, and none gains."""
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    mid = 0.5 * (x0 + x1)
    start = bo.Pose(mid + 10.0, y0 + 100.0, 0.0)  # on the edge of the survey, heading east
    # East, across unseen seabed; west, across the surveyed half; north along the boundary.
    candidates = np.array([[x1 - 30.0, y0 + 100.0], [x0 + 40.0, y0 + 100.0],
                           [mid, y0 + 170.0]])
    expansions = {}
    for after in (False, True):
        config = dataclasses.replace(FAST_BO, rollout_after_edge=after, rollout_samples=2000)
        planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0,
                                      config, seed=0)
        swept = SweptCells.for_area(scenario.area, config.coverage_cell)
        swept.add(beams.field("x"), beams.field("y"))
        planner._swept_seabed_sigma = bo.swept_seabed_sigma(posterior, swept)
        node = bo.Node(start, 0, belief=bo.Belief(posterior, swept))
        expansions[after] = planner._expansion(node, candidates)
    paper, after = expansions[False], expansions[True]
    assert [p.yaw for p in paper.poses] == [p.yaw for p in after.poses]
    assert np.array_equal(paper.rewards, after.rewards)
    assert np.all(after.rollouts <= paper.rollouts + 1e-12)
    assert after.rollouts[0] < 0.75 * paper.rollouts[0], (paper.rollouts, after.rollouts)
    assert after.rollouts[1] > 0.9 * paper.rollouts[1], (paper.rollouts, after.rollouts)


def _endgame_plan(planner, scenario, posterior, beams, start, remaining):
    context = PlanningContext(start=start, area=scenario.area, distance=1000.0, time=0.0,
                              remaining_budget=remaining, map=posterior, beams=beams)
    return planner.plan(context).record


def test_the_endgame_flies_to_the_gap_once_the_budget_comes_into_view():
    """West half surveyed: the east half is one gap. With the budget far off the planner plans
    as usual; once the tour to the gap (times the margin) is the budget, it flies to the gap."""
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    mid = 0.5 * (x0 + x1)
    config = dataclasses.replace(FAST_BO, endgame=True)
    start = bo.Pose(mid - 40.0, y0 + 100.0, math.pi / 2)
    far = _endgame_plan(bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)),
                                            10.0, config, seed=0),
                        scenario, posterior, beams, start, 5000.0)
    assert far["outcome"] == "full tree" and far["endgame"]["gaps"] == 1
    tour = far["endgame"]["tour_m"]
    assert tour > math.hypot(mid - (mid - 40.0), 0.0)
    near = _endgame_plan(bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)),
                                             10.0, config, seed=0),
                         scenario, posterior, beams, start, config.endgame_margin * tour - 1.0)
    assert near["outcome"] == "endgame" and near["layers"] == {"endgame": "ok", "heading": "ok"}
    assert near["viewpoint"][0] > mid and near["endgame"]["gap"][0] > mid
    assert near["tree_nodes"] == 1


def test_the_endgame_overrides_an_edge_that_would_leave_the_gap_out_of_reach():
    """The tour fits the budget from the start, but not after an edge away from the gap."""
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    config = dataclasses.replace(FAST_BO, endgame=True)
    planner = bo.NonMyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0,
                                  config, seed=0)
    start = bo.Pose(0.5 * (x0 + x1) - 40.0, y0 + 100.0, math.pi)  # heading west, away
    probe = {}
    first = PlanningContext(start=start, area=scenario.area, distance=0.0, time=0.0,
                            remaining_budget=math.inf, map=posterior, beams=beams)
    planner._update_swept(first)
    planner._endgame(first, probe)
    budget = config.endgame_margin * probe["endgame"]["tour_m"] + 20.0
    context = PlanningContext(start=start, area=scenario.area, distance=1000.0, time=0.0,
                              remaining_budget=budget, map=posterior, beams=beams)
    record = {}
    target, tour = planner._endgame(context, record)
    assert target is None and tour is not None
    belief = bo.Belief(posterior, planner._swept)
    west = np.array([x0 + 15.0, y0 + 100.0])
    override = planner._endgame_after_edge(belief, context, tour, west, math.pi, record)
    assert override is not None and override[0] > 0.5 * (x0 + x1)
    assert record["endgame"]["trigger"] == "after the edge"
    assert record["endgame"]["after_edge_tour_m"] > record["endgame"]["tour_m"]


def test_the_endgame_skips_the_gap_it_flies_to_and_gives_up_one_it_chose_twice():
    scenario, posterior, beams = _half_surveyed_posterior()
    x0, y0, x1, _ = scenario.area.bounds
    config = dataclasses.replace(FAST_BO, endgame=True)
    planner = bo.MyopicPlanner(scenario.area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0, config,
                               seed=0)
    start = bo.Pose(0.5 * (x0 + x1) - 40.0, y0 + 100.0, math.pi / 2)
    records = [_endgame_plan(planner, scenario, posterior, beams, start, 100.0)
               for _ in range(5)]
    # The beams never change here, so the gap stays: chosen, skipped while "being flown",
    # chosen again, skipped, then given up.
    assert [r["outcome"] for r in records] == ["endgame", "myopic", "endgame", "myopic",
                                               "myopic"]
    assert [r["endgame"]["given_up"] for r in records] == [0, 0, 0, 0, 1]


def _two_small_near_gaps_and_a_large_far_one():
    """A 200 m square swept but for two small holes near the start and a large one far off:
    (area, its coverage, the start)."""
    area = SurveyArea.rectangle(0.0, 200.0, 0.0, 200.0)
    swept = SweptCells.for_area(area, 1.0)
    xx, yy = np.meshgrid(np.arange(0.5, 200.0), np.arange(0.5, 200.0))
    keep = np.ones(xx.shape, dtype=bool)
    for x0, y0, x1, y1 in [(33.0, 33.0, 47.0, 47.0), (63.0, 33.0, 77.0, 47.0),
                           (140.0, 140.0, 180.0, 180.0)]:
        keep &= ~((xx >= x0) & (xx < x1) & (yy >= y0) & (yy < y1))
    swept.add(xx[keep], yy[keep])
    return area, swept, bo.Pose(20.0, 40.0, 0.0)


def test_the_endgame_can_weigh_the_nearest_tour_while_flying_the_gaps_by_worth():
    """By worth the tour flies to the large far gap first and back to the small near ones; with
    ``endgame_length = "nearest"`` the triggers weigh the nearest-neighbour tour instead, while
    the order stays the one by worth."""
    area, swept, start = _two_small_near_gaps_and_a_large_far_one()
    tours, infos = {}, {}
    for length in ("ordered", "nearest"):
        config = dataclasses.replace(FAST_BO, endgame=True, endgame_order="worth",
                                     endgame_length=length)
        planner = bo.MyopicPlanner(area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0, config,
                                   seed=0)
        infos[length] = {}
        tours[length] = planner._gap_tour(swept, start, infos[length])
    ordered, nearest = tours["ordered"], tours["nearest"]
    assert ordered.order.tolist() == nearest.order.tolist()
    assert int(ordered.order[0]) == 0  # the largest gap (gaps come largest first) goes first
    by_nearest = greedy_tour(start, nearest.points, 10.0)[1]
    assert nearest.length == pytest.approx(by_nearest)
    assert nearest.length < 0.8 * ordered.length
    assert infos["nearest"]["tour_m"] == pytest.approx(by_nearest, abs=0.05)
    assert infos["nearest"]["ordered_tour_m"] == pytest.approx(ordered.length, abs=0.05)
    assert "ordered_tour_m" not in infos["ordered"]


def test_the_endgame_route_flies_the_gaps_the_budget_reaches_in_the_shortest_order():
    """Two small gaps near the start and a large one far off. By worth the tour goes to the
    large gap first; ``endgame_route = "shortest"`` flies first to a near one where the budget
    reaches all three, and to the large one where it reaches one gap only."""
    area, swept, start = _two_small_near_gaps_and_a_large_far_one()
    firsts = {}
    for route in ("ordered", "shortest"):
        config = dataclasses.replace(FAST_BO, endgame=True, endgame_route=route)
        planner = bo.MyopicPlanner(area, bo.SwathModel(FanSwath(-1.0, 1.0)), 10.0, config,
                                   seed=0)
        tour = planner._gap_tour(swept, start, {})
        for budget in (2.0 * config.endgame_margin * tour.length, 1.0):
            context = PlanningContext(start=start, area=area, distance=0.0, time=0.0,
                                      remaining_budget=budget)
            info = {}
            planner._fly_tour(context, tour, info)
            firsts[route, budget > 1.0] = info["gap"][2]  # the area of the gap flown to
            if route == "shortest":
                assert info["route_gaps"] == (3 if budget > 1.0 else 1)
                assert info["route_m"] <= budget / config.endgame_margin or budget == 1.0
            else:
                assert "route_m" not in info
    large = max(firsts.values())
    assert firsts["ordered", True] == firsts["ordered", False] == large
    assert firsts["shortest", False] == large
    assert firsts["shortest", True] < large


@pytest.mark.parametrize("change", [{"endgame_margin": 0.5}, {"endgame_gap": 0.0},
                                    {"endgame_order": "largest"}, {"endgame_route": "tsp"},
                                    {"endgame_length": "shortest"}, {"opening": "spiral"}])
def test_endgame_settings_are_checked(change):
    with pytest.raises(ConfigError):
        BOConfig(**change)
