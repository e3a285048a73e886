import dataclasses
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners import bo
from bathyplan.planners.base import PlanningContext
from bathyplan.planners.lawnmower import line_spacing
from bathyplan.planners.opening import opening_path, perimeter_round
from bathyplan.planners.settings import BOConfig
from bathyplan.registry import make_planner, swath_geometry
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import FanSwath
from bathyplan.world.vehicle import Pose

AREA = SurveyArea.rectangle(0.0, 200.0, 0.0, 300.0)


def test_the_round_keeps_the_inset_from_every_side_and_closes_on_itself():
    start = Pose(0.0, 0.0, math.pi / 2)
    round_ = perimeter_round(AREA, 10.0, 8.0, start)
    assert round_ is not None and len(round_) == 2 * 4 + 1
    assert (round_[0].x, round_[0].y, round_[0].yaw) == (round_[-1].x, round_[-1].y,
                                                         round_[-1].yaw)
    boundary = AREA.polygon.exterior
    for pose in round_:
        assert boundary.distance(LineString([(pose.x, pose.y), (pose.x, pose.y)])) \
            == pytest.approx(10.0)
        assert AREA.polygon.contains(LineString([(pose.x, pose.y), (pose.x + 1e-3, pose.y)]))
    # Each side is cut back from its corners by the turn's tangent length (a right angle: r).
    assert (round_[0].x, round_[0].y) == pytest.approx((10.0, 18.0))
    assert (round_[1].x, round_[1].y) == pytest.approx((10.0, 282.0))


def test_an_l_shaped_area_gets_a_round_of_six_sides_inside_it():
    area = SurveyArea(((0, 0), (200, 0), (200, 100), (100, 100), (100, 300), (0, 300)))
    round_ = perimeter_round(area, 10.0, 8.0, Pose(0.0, 0.0, math.pi / 2))
    assert round_ is not None and len(round_) == 2 * 6 + 1
    for pose in round_:
        point = Point(pose.x, pose.y)
        assert area.polygon.contains(point)
        assert area.polygon.exterior.distance(point) >= 10.0 - 1e-9


def test_the_round_starts_at_the_nearest_corner_in_the_direction_of_the_heading():
    north = perimeter_round(AREA, 10.0, 8.0, Pose(0.0, 0.0, math.pi / 2))
    east = perimeter_round(AREA, 10.0, 8.0, Pose(0.0, 0.0, 0.0))
    far = perimeter_round(AREA, 10.0, 8.0, Pose(195.0, 295.0, math.pi))
    assert north[0].yaw == pytest.approx(math.pi / 2)
    assert east[0].yaw == pytest.approx(0.0)
    assert (far[0].x, far[0].y) == pytest.approx((182.0, 290.0))
    assert far[0].yaw == pytest.approx(math.pi)


def test_each_corner_is_a_single_quarter_turn():
    path = opening_path(AREA, 10.0, 8.0, Pose(10.0, 18.0, math.pi / 2), math.inf)
    corners = path.segment_lengths[2::2]
    assert corners == pytest.approx(np.full(len(corners), 0.5 * math.pi * 8.0))
    sides = 2 * (180.0 - 16.0) + 2 * (280.0 - 16.0)
    assert path.length == pytest.approx(sides + 4 * 0.5 * math.pi * 8.0)


def test_no_round_in_an_area_narrower_than_twice_the_inset_or_beyond_half_the_budget():
    start = Pose(0.0, 0.0, 0.0)
    assert perimeter_round(SurveyArea.rectangle(0.0, 15.0, 0.0, 300.0), 10.0, 8.0, start) is None
    length = opening_path(AREA, 10.0, 8.0, start, math.inf).length
    assert opening_path(AREA, 10.0, 8.0, start, 2.0 * length) is not None
    assert opening_path(AREA, 10.0, 8.0, start, 2.0 * length - 1.0) is None


def test_the_planner_flies_the_round_first_and_once():
    config = dataclasses.replace(BOConfig(), opening="perimeter")
    planner = bo.NonMyopicPlanner(AREA, bo.SwathModel(FanSwath(-1.0, 1.0)), 8.0, config,
                                  opening_inset=10.0)
    context = PlanningContext(start=Pose(0.0, 0.0, math.pi / 2), area=AREA, distance=0.0,
                              time=0.0, remaining_budget=5000.0)
    first = planner.plan(context)
    assert first.record["outcome"] == "opening"
    assert first.record["opening"]["length_m"] == pytest.approx(first.path.length, abs=1e-3)
    assert first.path.start == context.start
    after = planner.plan(dataclasses.replace(context, start=first.path.end))
    assert after.record["outcome"] == "initial"  # no map yet: the planner's own first step


def test_without_the_setting_or_the_budget_the_planner_plans_as_before():
    for config, budget in ((dataclasses.replace(BOConfig(), opening="none"), 5000.0),
                           (dataclasses.replace(BOConfig(), opening="perimeter"), 100.0)):
        planner = bo.NonMyopicPlanner(AREA, bo.SwathModel(FanSwath(-1.0, 1.0)), 8.0, config,
                                      opening_inset=10.0)
        context = PlanningContext(start=Pose(0.0, 0.0, math.pi / 2), area=AREA, distance=0.0,
                                  time=0.0, remaining_budget=budget)
        assert planner.plan(context).record["outcome"] == "initial"


def test_the_opening_without_an_inset_is_refused():
    swath = bo.SwathModel(FanSwath(-1.0, 1.0))
    for planner in (bo.MyopicPlanner, bo.NonMyopicPlanner):
        for config in (BOConfig(), dataclasses.replace(BOConfig(), opening="perimeter")):
            with pytest.raises(ConfigError, match="opening_inset"):
                planner(AREA, swath, 8.0, config)
        planner(AREA, swath, 8.0, dataclasses.replace(BOConfig(), opening="none"))


def test_auto_is_the_round_for_both_bo_planners_and_none_for_their_base():
    """campaign-v20 made the round the non-myopic planner's default, campaign-v22m the
    myopic planner's; a planner built on the shared base without its own choice flies none."""
    assert BOConfig().opening == "auto"
    assert bo.NonMyopicPlanner.opening_for(BOConfig()) == "perimeter"
    assert bo.MyopicPlanner.opening_for(BOConfig()) == "perimeter"
    assert bo._BOPlanner.opening_for(BOConfig()) == "none"
    for planner in (bo.MyopicPlanner, bo.NonMyopicPlanner):
        for chosen in ("none", "perimeter"):
            assert planner.opening_for(dataclasses.replace(BOConfig(), opening=chosen)) == chosen


def test_the_registry_insets_the_round_by_half_the_swath_at_the_shallowest_depth():
    scenario = load_scenario("synthetic")
    config = RunConfig().replace("bo", opening="perimeter")
    planner = make_planner("nonmyopic", scenario, config)
    expected = 0.5 * line_spacing(scenario.bathymetry, scenario.area,
                                  swath_geometry(scenario, config), 0.0)
    assert planner._opening_inset == pytest.approx(expected)
    assert make_planner("nonmyopic", scenario, RunConfig())._opening_inset == \
        pytest.approx(expected)
    assert make_planner("myopic", scenario, RunConfig())._opening_inset == \
        pytest.approx(expected)
    assert make_planner("myopic", scenario,
                        RunConfig().replace("bo", opening="none"))._opening_inset is None
    assert make_planner("nonmyopic", scenario,
                        RunConfig().replace("bo", opening="none"))._opening_inset is None
