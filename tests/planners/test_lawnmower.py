import math

import numpy as np
import pytest

from bathyplan.planners.lawnmower import LawnmowerPlanner, lawnmower_lines, line_spacing
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import FanSwath
from bathyplan.world.vehicle import VehicleConfig


def test_spacing_uses_the_shallowest_depth_and_the_overlap():
    scenario = load_scenario("synthetic")
    shallowest = float(np.nanmax(scenario.bathymetry.elevation[
        scenario.area.cell_mask(scenario.bathymetry)]))
    spacing = line_spacing(scenario.bathymetry, scenario.area, FanSwath(-1.0, 1.0), 0.1)
    assert spacing == pytest.approx(0.9 * 2.0 * (-1.0 - shallowest))


def test_lines_run_along_the_long_side_and_alternate():
    wide = SurveyArea.rectangle(0, 300, 0, 100)
    lines = lawnmower_lines(wide, 18.0)
    assert len(lines) == math.ceil(100 / 18.0)
    for k, (a, b) in enumerate(lines):
        assert a.y == b.y and abs(b.x - a.x) == 300.0
        assert a.yaw == (0.0 if k % 2 == 0 else math.pi)
    offsets = [a.y for a, _ in lines]
    assert max(np.diff(offsets)) <= 18.0 and offsets[0] <= 9.0 and offsets[-1] >= 91.0


@pytest.mark.parametrize("name", ["synthetic", "sh2007-5ha"])
def test_lawnmower_covers_the_area(name, fast_config, sh2007_path):
    scenario = load_scenario(name)
    planner = make_planner("lawnmower", scenario, fast_config)
    result = run_survey(scenario, planner, fast_config)
    assert result.end_reason == "pattern complete"
    assert result.coverage >= 0.99
    assert result.distance == pytest.approx(planner.pattern_length(scenario.start), abs=1.0)
    # Consecutive plans join without a gap: each path starts where the previous ended.
    for previous, following in zip(result.paths[:-1], result.paths[1:], strict=True):
        assert following.start == previous.end


def test_polygon_area_lines_are_clipped_to_the_polygon():
    scenario = load_scenario("synthetic")
    triangle = SurveyArea(((30.0, 30.0), (200.0, 30.0), (30.0, 200.0)))
    planner = LawnmowerPlanner(scenario.bathymetry, triangle, VehicleConfig(), FanSwath(-1.0, 1.0))
    for entry, exit_ in planner.lines:
        for pose in (entry, exit_):
            assert triangle.polygon.buffer(1e-6).covers(
                __import__("shapely").geometry.Point(pose.x, pose.y))
