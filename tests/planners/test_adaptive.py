import json
import math

import numpy as np
import pytest

from bathyplan.cli.main import main
from bathyplan.config import RunConfig
from bathyplan.planners.adaptive import _slope_limited_envelope
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.world.area import SurveyArea
from bathyplan.world.bathymetry import Bathymetry, GeoReference
from bathyplan.world.scenarios import Scenario
from bathyplan.world.sonar import SonarConfig
from bathyplan.world.vehicle import Pose

SONAR = ["--beams", "32", "--ping-rate", "4", "--no-map", "--no-progress", "--no-figure"]


@pytest.fixture(scope="module")
def canyon_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("adaptive")
    runs = {}
    for planner in ("lawnmower", "adaptive"):
        assert main(["survey", "--scenario", "canyon", "--planner", planner, *SONAR,
                     "--out", str(out / planner)]) == 0
        runs[planner] = json.loads((out / planner / "summary.json").read_text())
        runs[planner]["plans_file"] = out / planner / "plans.jsonl"
    return runs


def test_lines_placed_from_the_measured_swath_cover_the_steep_seabed_in_less_distance(
        canyon_runs):
    """Over a canyon the lawn-mower's spacing, set by the shallowest rim, wastes most of its
    overlap; lines placed from the measured edge open up over the deep floor."""
    adaptive, lawnmower = canyon_runs["adaptive"], canyon_runs["lawnmower"]
    assert adaptive["coverage"] >= 0.99
    assert adaptive["distance_m"] < 0.8 * lawnmower["distance_m"]
    plans = [json.loads(line) for line in canyon_runs["adaptive"]["plans_file"].open()]
    spacings = np.diff([p["offset_m"] for p in plans])
    assert spacings.max() > 1.3 * spacings.min()  # the lines follow the depth, not one spacing
    assert all(p["fallbacks"] == 0 for p in plans)


def test_the_line_under_a_dip_comes_back_as_steeply_as_allowed():
    centre = np.full(21, 50.0)
    centre[10] = 40.0  # the measured edge dips by 10 m in one bin
    line = _slope_limited_envelope(centre, 5.0, 0.25)
    assert np.all(line <= centre)  # never a gap
    assert line[10] == 40.0 and line[12] == pytest.approx(42.5)
    assert line[0] == 50.0  # the dip does not spread along the whole line
    assert np.all(np.abs(np.diff(line)) <= 0.25 * 5.0 + 1e-9)
    assert math.isclose(line.max(), 50.0)


def _step_scenario():
    """A seabed with a shallow west half (12 m) and a deep east half (24 m): flat within each."""
    cell = 1.0
    xx, _ = np.meshgrid(np.arange(200) + 0.5, np.arange(300) + 0.5)
    z = -12.0 - 6.0 * (1.0 + np.tanh((xx - 100.0) / 2.0))
    bathymetry = Bathymetry(z.astype(np.float32), cell, GeoReference(0.0, 0.0, None), name="step")
    area = SurveyArea.rectangle(10.0, 190.0, 10.0, 290.0)
    return Scenario("step", bathymetry, area, Pose(10.0, 10.0, math.pi / 2), "synthetic")


def test_each_line_overlaps_its_neighbours_measured_swath_by_the_configured_share():
    scenario = _step_scenario()
    config = RunConfig(sonar=SonarConfig(n_beams=32, ping_rate=2.0)).replace(
        "navigation", profile="none")
    overlap = config.lawnmower.overlap
    adaptive = run_survey(scenario, make_planner("adaptive", scenario, config), config)
    lawnmower = run_survey(scenario, make_planner("lawnmower", scenario, config), config)
    assert adaptive.coverage >= 0.99
    assert adaptive.distance < 0.85 * lawnmower.distance  # the deep half's lines open up

    x, y = adaptive.beams.field("x"), adaptive.beams.field("y")
    # Each plan's beams: from the distance it started being flown to the next one's.
    flown = np.cumsum([0.0] + [p["flown_m"] for p in adaptive.plans])
    first_beam = np.interp(flown, adaptive.trajectory["distance"],
                           adaptive.trajectory["beams"]).astype(int)
    bins = np.arange(60.0, 240.0, 5.0)  # along track, clear of the turns at the line ends
    shares, checked = [], 0
    for k in range(1, len(adaptive.plans)):
        before = slice(0, first_beam[k])
        line = slice(first_beam[k], first_beam[k + 1])
        for lo in bins:
            mine = line.start + np.flatnonzero((y[line] >= lo) & (y[line] < lo + 5.0))
            old = np.flatnonzero((y[before] >= lo) & (y[before] < lo + 5.0))
            if len(mine) == 0 or len(old) == 0:
                continue
            inner, outer, edge = x[mine].min(), x[mine].max(), x[old].max()
            if inner < 105.0 < outer or edge >= 190.0 - 1.0:
                continue  # this swath spans the step, or the area's edge clips the last line
            shares.append((edge - inner) / (outer - inner))
            checked += 1
    assert checked >= 100
    shares = np.array(shares)
    assert np.all(np.abs(shares - overlap) <= 0.05), (shares.min(), shares.max())
