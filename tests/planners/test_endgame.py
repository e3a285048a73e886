import itertools
import math

import numpy as np
import pytest

from bathyplan.planners.endgame import budget_route, find_gaps, greedy_tour, route_length, shorten_route
from bathyplan.planners.swept import SweptCells
from bathyplan.world.area import SurveyArea
from bathyplan.world.vehicle import DubinsSpace, Pose

AREA = SurveyArea.rectangle(0.0, 100.0, 0.0, 100.0)


def _swept_but(holes, cell=1.0):
    """The area swept everywhere but the given (x0, y0, x1, y1) rectangles."""
    swept = SweptCells.for_area(AREA, cell)
    xx, yy = np.meshgrid(np.arange(0.5, 100.0, cell), np.arange(0.5, 100.0, cell))
    keep = np.ones(xx.shape, dtype=bool)
    for x0, y0, x1, y1 in holes:
        keep &= ~((xx >= x0) & (xx < x1) & (yy >= y0) & (yy < y1))
    swept.add(xx[keep], yy[keep])
    return swept


def test_a_hole_far_from_the_beams_is_a_gap_at_its_deepest_cell():
    gaps = find_gaps(_swept_but([(40.0, 60.0, 60.0, 80.0)]), min_distance=5.0)
    assert len(gaps) == 1
    gap = gaps[0]
    assert (gap.x, gap.y) == pytest.approx((50.0, 70.0), abs=1.0)
    assert gap.depth == pytest.approx(10.0, abs=1.0)
    # Only the cells 5 m or more from every beam count: a 12 m square of the 20 m hole.
    assert gap.area == pytest.approx(144.0)


def test_slivers_near_the_beams_are_not_gaps_and_gaps_come_largest_first():
    swept = _swept_but([(10.0, 10.0, 14.0, 90.0),  # a 4 m slit: every cell within 2 m of a beam
                        (70.0, 10.0, 90.0, 30.0), (20.0, 60.0, 50.0, 90.0)])
    gaps = find_gaps(swept, min_distance=5.0)
    assert len(gaps) == 2
    assert gaps[0].area > gaps[1].area
    assert gaps[0].x < 50.0 < gaps[1].x


def test_before_any_beam_there_is_no_gap_and_outside_the_area_never_is():
    assert find_gaps(SweptCells.for_area(AREA, 1.0), 5.0) == []
    triangle = SurveyArea(((0.0, 0.0), (100.0, 0.0), (0.0, 100.0)))
    swept = SweptCells.for_area(triangle, 1.0)
    swept.add(np.array([10.0]), np.array([10.0]))
    gaps = find_gaps(swept, 5.0)
    assert len(gaps) == 1 and gaps[0].x + gaps[0].y <= 100.0 + 1.0
    assert gaps[0].area < 0.5 * 100.0 * 100.0


def test_the_tour_takes_the_nearest_point_next_and_counts_dubins_distances():
    points = np.array([[90.0, 0.0], [30.0, 0.0], [60.0, 0.0]])
    start = Pose(0.0, 0.0, 0.0)
    order, length = greedy_tour(start, points, 10.0)
    assert order.tolist() == [1, 2, 0]
    assert length == pytest.approx(90.0, rel=1e-6)  # straight ahead all the way
    # Behind the vehicle, the turn costs more than the straight line.
    order, length = greedy_tour(Pose(0.0, 0.0, math.pi), points[:1], 10.0)
    assert length > 90.0
    assert length == pytest.approx(DubinsSpace(10.0).distance(
        Pose(0.0, 0.0, math.pi), Pose(90.0, 0.0, 0.0)))
    assert greedy_tour(start, np.zeros((0, 2)), 10.0)[1] == 0.0


def test_a_grid_without_an_outside_mask_treats_every_cell_as_inside():
    swept = _swept_but([(40.0, 60.0, 60.0, 80.0)])
    bare = SweptCells(swept.cell, swept.i0, swept.j0, swept.mask & ~swept.outside)
    # The grid's last row and column (centres past the area's edge) are now unswept seabed,
    # but they touch the beams, so the hole is the same gap (its deepest cell may be a tie).
    (gap,), (same,) = find_gaps(bare, 5.0), find_gaps(swept, 5.0)
    assert gap.area == same.area and gap.depth == same.depth
    assert (gap.x, gap.y) == pytest.approx((same.x, same.y), abs=1.0)


def test_by_worth_the_tour_takes_a_large_far_gap_before_small_near_ones():
    points = np.array([[20.0, 0.0], [40.0, 0.0], [200.0, 0.0]])
    worth = np.array([16.0, 16.0, 2000.0])
    start = Pose(0.0, 0.0, 0.0)
    assert greedy_tour(start, points, 10.0)[0].tolist() == [0, 1, 2]
    order, length = greedy_tour(start, points, 10.0, worth)
    assert order[0] == 2
    assert length > 200.0


def _zig_zag():
    """Gaps alternating between two rows 150 m apart: by worth the tour crosses between them
    at every leg; the short route flies one row, then the other."""
    points = np.array([[x, 0.0 if k % 2 == 0 else 150.0] for k, x in
                       enumerate([30.0, 60.0, 90.0, 120.0, 150.0, 180.0])])
    return Pose(0.0, 0.0, 0.0), points


def test_the_route_is_never_longer_than_the_order_it_starts_from_and_finds_the_best_here():
    start, points = _zig_zag()
    space = DubinsSpace(10.0)
    zig = list(range(len(points)))
    route, length, measured = shorten_route(start, points, zig, 10.0)
    assert sorted(route) == zig and 0 < measured
    assert length == pytest.approx(route_length(start, points, route, space))
    assert length < 0.7 * route_length(start, points, zig, space)
    best = min(route_length(start, points, list(p), space)
               for p in itertools.permutations(zig))
    assert length <= 1.05 * best
    # A bound on the search is kept, and the route it has by then is still no longer.
    _cut, cut_length, cut_measured = shorten_route(start, points, zig, 10.0, evaluations=3)
    assert cut_measured == 3
    assert cut_length <= route_length(start, points, zig, space) + 1e-9


def test_the_budget_route_keeps_the_gaps_the_order_reaches_and_adds_what_still_fits():
    start, points = _zig_zag()
    space = DubinsSpace(10.0)
    ordered = np.arange(len(points))
    worth = np.ones(len(points))
    three = route_length(start, points, ordered[:3], space)
    route, length, _ = budget_route(start, points, 10.0, ordered, worth, three + 1.0)
    # The first three by the order fit the budget; shortened, the route has room for more.
    assert {0, 1, 2} <= set(route) and len(route) > 3 and length <= three + 1.0
    assert length == pytest.approx(route_length(start, points, route, space))
    # Everything fits a long budget; a budget shorter than any leg still gives the first gap.
    everything, _, _ = budget_route(start, points, 10.0, ordered, worth, 1e6)
    assert sorted(everything) == ordered.tolist()
    assert budget_route(start, points, 10.0, ordered, worth, 1.0)[0] == [0]
