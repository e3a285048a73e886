import math

import numpy as np

from bathyplan.map.svgp import MapConfig
from bathyplan.planners.swept import SweptCells
from bathyplan.planners.value import SwathModel, ValueSettings, covered_points, path_values
from bathyplan.survey.mapping import scenario_map
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import FanSwath
from bathyplan.world.vehicle import DubinsPath, Pose


def test_cells_outside_the_area_count_as_swept_and_beams_mark_their_cells():
    area = SurveyArea(((0.0, 0.0), (40.0, 0.0), (0.0, 40.0)))  # a triangle
    swept = SweptCells.for_area(area, 4.0)
    assert swept.swept(np.array([38.0]), np.array([38.0]))[0]  # outside the triangle
    assert swept.swept(np.array([-100.0]), np.array([5.0]))[0]  # outside the grid
    assert not swept.swept(np.array([5.0]), np.array([5.0]))[0]
    grown = swept.with_points(np.array([5.0]), np.array([5.0]))
    assert grown.swept(np.array([7.9]), np.array([4.1]))[0]  # the same 4 m cell
    assert not grown.swept(np.array([8.1]), np.array([5.0]))[0]
    assert not swept.swept(np.array([5.0]), np.array([5.0]))[0]  # the original is untouched
    half = SweptCells.for_area(SurveyArea.rectangle(0.0, 8.0, 0.0, 8.0), 1.0)
    half.add(np.arange(4) + 0.5, np.full(4, 0.5))  # one row of four 1 m cells
    assert half.unswept(np.array([1.0]), np.array([1.0]), 4.0)[0][0] == 0.75
    sigma = np.array([0.2, 0.2])
    assert grown.effective_sigma(np.array([5.0, 9.0]), np.array([5.0, 5.0]), sigma).tolist() \
        == [0.2, 1.0]


def test_a_gap_the_map_interpolates_across_is_worth_what_unseen_seabed_is():
    """Beams on both sides of a 24 m gap: the map's sigma in it is well under the prior's, but
    with the coverage belief a pass along the gap is worth what a pass over unseen seabed is."""
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(0)
    x = rng.uniform(x0, x1, 40_000)
    y = rng.uniform(y0, y1, 40_000)
    gap = np.abs(x - 0.5 * (x0 + x1)) < 12.0
    x, y = x[~gap], y[~gap]
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.full((len(x), 3), [0.01, 0, 0.01]))
    online.train(200)
    posterior = online.snapshot()
    swept = SweptCells.for_area(scenario.area, 1.0)
    swept.add(x, y)
    mid = 0.5 * (x0 + x1)
    path = DubinsPath([Pose(mid, y0 + 40.0, math.pi / 2), Pose(mid, y0 + 140.0, math.pi / 2)], 10.0)
    swath = SwathModel(FanSwath(-1.0, 0.5))  # half-width 8 m or less: inside the gap
    _, sigma = posterior.predict_relative(np.array([mid]), np.array([y0 + 90.0]))
    assert sigma[0] < 0.8  # the map interpolates across the gap
    settings = ValueSettings(beta=100.0)
    without = path_values(posterior, [path], swath, settings)
    with_belief = path_values(posterior, [path], swath, settings, swept=swept)
    assert with_belief.mean_objective[0] > 9.0 > without.mean_objective[0] + 1.5
    assert with_belief.new[0] > 0.9 * with_belief.swept[0]
    # Once swept, the gap is worth about what the map says again: only the parts of the 4 m
    # value cells on the swath's edges that the swath itself does not reach stay new.
    cover = covered_points(posterior, path, swath, 1.0)
    after = path_values(posterior, [path], swath, settings, swept=swept.with_points(*cover.T))
    assert after.new[0] < 0.15 * with_belief.new[0]
    assert abs(after.value[0] - without.value[0]) < 0.15 * without.value[0]


def test_with_the_prior_mean_unseen_seabed_is_worth_the_same_whatever_the_map_extrapolates():
    """Beams on a slope in one half only: the map extrapolates the slope into the other half,
    where the UCB anomaly would make the deep end worth less than the shallow end. With the
    prior's mean for seabed no beam has reached, both ends are worth what unseen seabed is."""
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(0)
    x = rng.uniform(x0, 0.5 * (x0 + x1), 30_000)
    y = rng.uniform(y0, y1, 30_000)
    low, high = scenario.bathymetry.elevation_range
    z = low + (high - low) * (y - y0) / (y1 - y0)  # deep in the south, shallow in the north
    online.add_beams(x, y, z, np.full((len(x), 3), [0.01, 0, 0.01]))
    online.train(300)
    posterior = online.snapshot()
    swept = SweptCells.for_area(scenario.area, 1.0)
    swept.add(x, y)
    east = x1 - 30.0
    south = DubinsPath([Pose(east - 40.0, y0 + 20.0, 0.0), Pose(east, y0 + 20.0, 0.0)], 10.0)
    north = DubinsPath([Pose(east - 40.0, y1 - 20.0, 0.0), Pose(east, y1 - 20.0, 0.0)], 10.0)
    swath = SwathModel(FanSwath(-1.0, 0.5))
    anomaly, _ = posterior.predict_relative(np.array([east, east]), np.array([y0 + 20, y1 - 20]))
    assert anomaly[1] - anomaly[0] > 1.0  # the map extrapolates the slope

    def per_metre(prior_mean):
        settings = ValueSettings(beta=100.0, unswept_prior_mean=prior_mean, mean_term="signed")
        return path_values(posterior, [south, north], swath, settings, swept=swept).mean_objective

    extrapolated, prior = per_metre(False), per_metre(True)
    assert extrapolated[1] - extrapolated[0] > 1.0
    assert extrapolated[0] < 9.5  # the deep end: below what unseen seabed is worth
    # sqrt(beta) x sigma at least 1, anomaly 0 (what is left of the difference is the map's
    # sigma, which may exceed the prior's a little far from the beams).
    assert prior.min() >= 10.0 - 1e-9
    assert abs(prior[1] - prior[0]) < 0.7 * (extrapolated[1] - extrapolated[0])


class _PlanePosterior:
    """A map whose relative mean rises by ``slope`` prior sigmas per metre eastwards, with
    relative sigma ``sigma`` everywhere (only what the slope ceiling reads)."""

    lengthscale, scale = 20.0, 1.0  # 20 m

    def __init__(self, slope: float, sigma: float = 0.1) -> None:
        self.slope, self.sigma = slope, sigma

    def predict_relative(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=np.float64)
        return self.slope * x, np.full(x.shape, self.sigma)


def test_the_slope_ceiling_values_a_gap_by_the_slope_beside_it_times_its_distance():
    area = SurveyArea.rectangle(0.0, 80.0, 0.0, 80.0)
    swept = SweptCells.for_area(area, 4.0)
    assert np.all(swept.with_slope_ceiling(_PlanePosterior(0.02)).ceiling == 1.0)  # no beam yet
    xs, ys = np.meshgrid(np.arange(0.5, 20.0, 1.0), np.arange(0.5, 80.0, 1.0))
    swept.add(xs.ravel(), ys.ravel())  # a strip 20 m wide along the west edge
    steep = swept.with_slope_ceiling(_PlanePosterior(0.02))
    at = np.array([22.0, 30.0, 78.0]), np.full(3, 40.0)
    # The nearest beam cell's centre is at x = 18: 4, 12 and 60 m away.
    assert np.allclose(steep.ceiling_at(*at), [0.08, 0.24, 1.0])
    sigma = np.full(3, 0.1)
    assert np.allclose(steep.effective_sigma(*at, sigma), [0.1, 0.24, 1.0])
    assert np.allclose(steep.effective_sigma(*at, sigma, block=4.0), [0.1, 0.24, 1.0])
    assert np.allclose(swept.effective_sigma(*at, sigma, block=4.0), 1.0)  # unseen: 1 anywhere
    flat = swept.with_slope_ceiling(_PlanePosterior(0.0))
    assert np.allclose(flat.effective_sigma(*at, sigma), 0.1)
    # A fantasised swath keeps the ceiling; the swept strip itself stays at the map's sigma.
    grown = steep.with_points(np.array([30.0]), np.array([40.0]))
    assert np.allclose(grown.effective_sigma(*at, sigma), [0.1, 0.1, 1.0])
    assert np.allclose(steep.effective_sigma(np.array([10.0]), np.array([40.0]), sigma[:1]), 0.1)


def test_the_relief_ceiling_raises_unseen_seabed_beside_steep_seabed_above_the_prior():
    area = SurveyArea.rectangle(0.0, 80.0, 0.0, 80.0)
    swept = SweptCells.for_area(area, 4.0)
    xs, ys = np.meshgrid(np.arange(0.5, 20.0, 1.0), np.arange(0.5, 80.0, 1.0))
    swept.add(xs.ravel(), ys.ravel())
    at = np.array([22.0, 30.0, 78.0]), np.full(3, 40.0)
    # 4, 12 and 60 m from the nearest beam cell; the slope is extrapolated over at most the
    # lengthscale (20 m), and unseen seabed is never worth less than the prior's sigma.
    steep = swept.with_slope_ceiling(_PlanePosterior(0.2), relief=True)
    assert np.allclose(steep.ceiling_at(*at), [1.0, 2.4, 4.0])
    gentle = swept.with_slope_ceiling(_PlanePosterior(0.02), relief=True)
    assert np.allclose(gentle.ceiling_at(*at), 1.0)
    assert np.allclose(steep.effective_sigma(np.array([10.0]), np.array([40.0]), np.array([0.1])),
                       0.1)  # swept seabed keeps the map's sigma
