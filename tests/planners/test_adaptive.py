import json
import math

import numpy as np
import pytest

from bathyplan.cli.main import main
from bathyplan.planners.adaptive import _slope_limited_envelope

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
