import math

import numpy as np
import pytest
import torch

from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig
from bathyplan.planners.acquisition import PosteriorModel
from bathyplan.planners.settings import MEAN_TERMS, BOConfig
from bathyplan.planners.swept import SweptCells
from bathyplan.planners.value import (
    EdgeCells,
    SwathModel,
    ValueSettings,
    mean_sigma_around,
    path_values,
    swept_seabed_sigma,
)
from bathyplan.survey.mapping import scenario_map
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import FanSwath
from bathyplan.world.vehicle import DubinsPath, Pose


def _prior_posterior():
    scenario = load_scenario("synthetic")
    online = scenario_map(scenario, MapConfig(num_inducing=36), seed=0)
    x0, y0, _, _ = scenario.area.bounds
    online.add_beams(np.array([x0]), np.array([y0]), np.array([-15.0]), np.zeros((1, 3)))
    return scenario, online.snapshot()


def test_sweeping_the_same_seabed_twice_adds_length_but_no_value():
    scenario, posterior = _prior_posterior()
    x0, y0, x1, y1 = scenario.area.bounds
    south = Pose(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0)
    north = Pose(south.x, south.y + 20.0, math.pi)  # half a turn at the 10 m radius
    once = DubinsPath([south, north, south], 10.0)  # one full circle
    twice = DubinsPath([south, north, south, north, south], 10.0)  # the same circle twice
    for objective in ("ucb", "variance"):
        values = path_values(posterior, [once, twice], SwathModel(FanSwath(-1.0, 1.0)),
                             ValueSettings(objective=objective))
        assert values.length[1] > 1.99 * values.length[0]
        assert values.swept[1] <= 1.1 * values.swept[0]  # only cells on the swath edges differ
        assert values.value[1] < 1.2 * values.value[0], (objective, values.value)
        assert values.per_metre[1] < 0.6 * values.per_metre[0]


def test_ucb_on_unseen_seabed_is_sqrt_beta_per_square_metre():
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    path = DubinsPath([Pose(x0 + 100.0, y0 + 60.0, 0.5), Pose(x0 + 160.0, y0 + 120.0, 0.9)], 10.0)
    values = path_values(posterior, [path], SwathModel(FanSwath(-1.0, 1.0)), ValueSettings(beta=100.0))
    # Unseen seabed: anomaly 0 and relative sigma 1 (the prior), so the mean objective is 10.
    assert abs(values.mean_objective[0] - 10.0) < 0.2


class _Shifted:
    """A posterior whose anomaly is the wrapped one's minus ``shift`` (deeper seabed)."""

    def __init__(self, posterior, shift):
        self._posterior, self._shift = posterior, shift

    def __getattr__(self, name):
        return getattr(self._posterior, name)

    def predict_relative(self, x, y):
        anomaly, sigma = self._posterior.predict_relative(x, y)
        return anomaly - self._shift, sigma

    def joint_relative(self, points):
        mean, cov = self._posterior.joint_relative(points)
        return mean - self._shift, cov


def test_the_ucb_mean_term_can_count_deep_seabed_like_shallow_or_not_at_all():
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    path = DubinsPath([Pose(x0 + 100.0, y0 + 60.0, 0.5), Pose(x0 + 160.0, y0 + 120.0, 0.9)], 10.0)
    deep = _Shifted(posterior, 2.0)  # unseen seabed two prior sigmas below the chart's centre
    objective = {term: path_values(deep, [path], SwathModel(FanSwath(-1.0, 1.0)),
                                   ValueSettings(beta=100.0, mean_term=term)).mean_objective[0]
                 for term in MEAN_TERMS}
    assert abs(objective["signed"] - 8.0) < 0.2  # the paper's UCB: deep seabed is worth less
    assert abs(objective["absolute"] - 12.0) < 0.2
    assert abs(objective["none"] - 10.0) < 0.2


def test_by_default_deep_and_shallow_seabed_are_worth_the_same():
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    path = DubinsPath([Pose(x0 + 100.0, y0 + 60.0, 0.5), Pose(x0 + 160.0, y0 + 120.0, 0.9)], 10.0)
    settings = BOConfig()
    value = {shift: path_values(_Shifted(posterior, shift), [path], SwathModel(FanSwath(-1.0, 1.0)),
                                ValueSettings(beta=settings.beta, mean_term=settings.mean_term)
                                ).mean_objective[0]
             for shift in (-2.0, 2.0)}
    assert abs(value[-2.0] - value[2.0]) < 1e-9


def test_the_acquisitions_model_applies_the_same_mean_term():
    _, posterior = _prior_posterior()
    deep = _Shifted(posterior, 2.0)
    points = torch.tensor([[[150.0, 150.0], [160.0, 170.0]]], dtype=torch.float64)
    for term, expected in (("signed", -2.0), ("absolute", 2.0), ("none", 0.0)):
        mean = PosteriorModel(deep, mean_term=term).posterior(points).mean
        assert torch.allclose(mean.squeeze(), torch.full((2,), expected, dtype=torch.float64),
                              atol=0.1), term


def test_an_unknown_mean_term_is_refused():
    with pytest.raises(ConfigError, match="mean_term"):
        BOConfig(mean_term="shallow")


def test_path_values_name_the_distinct_cells_each_path_sweeps():
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    east = DubinsPath([Pose(x0 + 40.0, y0 + 60.0, 0.0), Pose(x0 + 120.0, y0 + 60.0, 0.0)], 10.0)
    north = DubinsPath([Pose(x0 + 60.0, y0 + 100.0, math.pi / 2),
                        Pose(x0 + 60.0, y0 + 150.0, math.pi / 2)], 10.0)
    settings = ValueSettings(cell=4.0)
    values = path_values(posterior, [east, north], SwathModel(FanSwath(-1.0, 1.0)), settings,
                         keep_cells=True)
    assert path_values(posterior, [east], SwathModel(FanSwath(-1.0, 1.0)), settings).cells is None
    for k, path in enumerate((east, north)):
        cells = values.cells[k]
        assert len(np.unique(cells, axis=0)) == len(cells)  # distinct
        assert len(cells) * settings.cell**2 == values.swept[k]
        # Every cell lies on the path's own swath: within its half-width (about the altitude,
        # 15 m or so on `synthetic`) of the line, and none behind its start or past its end.
        centres = (cells + 0.5) * settings.cell
        across = centres[:, 1] - y0 - 60.0 if k == 0 else centres[:, 0] - x0 - 60.0
        along = centres[:, 0] - x0 - 40.0 if k == 0 else centres[:, 1] - y0 - 100.0
        assert np.abs(across).max() < 25.0 and np.abs(across).max() > 8.0
        assert along.min() > -settings.cell and along.max() < path.length + settings.cell
    second = values.select(np.array([1]))
    assert np.array_equal(second.cells[0], values.cells[1]) and second.value[0] == values.value[1]


def test_a_rollout_counts_the_seabed_its_own_edge_sweeps_as_swept():
    """``[bo] rollout_after_edge``: on unseen seabed (relative sigma 1), a rollout whose disc
    the edge covers only to the west of the centre is worth about half the paper's, samples in
    the edge's cells taking the swept seabed's sigma; cells no edge sweeps change nothing."""
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    centres = np.array([[x0 + 100.0, y0 + 100.0], [x0 + 100.0, y0 + 160.0]])
    cell = 4.0
    # The first centre's edge swept everything west of it (a lattice cell is 4 m); the
    # second's nothing near it.
    ii, jj = np.meshgrid(np.arange(int(x0 // cell), int(centres[0, 0] // cell)),
                         np.arange(int((y0 + 70) // cell), int((y0 + 130) // cell)))
    west = np.column_stack([ii.ravel(), jj.ravel()])
    far = np.array([[0, 0]])
    paper = mean_sigma_around(posterior, centres, 15.0, 4000, np.random.default_rng(1))
    after = mean_sigma_around(posterior, centres, 15.0, 4000, np.random.default_rng(1),
                              edges=EdgeCells([west, far], cell, 0.1))
    assert np.all(np.abs(paper - 1.0) < 0.05)
    assert after[1] == paper[1]
    assert abs(after[0] - (0.5 + 0.5 * 0.1)) < 0.05, after
    squared = mean_sigma_around(posterior, centres, 15.0, 4000, np.random.default_rng(1), 2,
                                edges=EdgeCells([west, far], cell, 0.1))
    assert abs(squared[0] - (0.5 + 0.5 * 0.01)) < 0.05, squared


def test_swept_seabed_sigma_is_the_maps_sigma_where_beams_have_been():
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(x0, 0.5 * (x0 + x1), 20_000), rng.uniform(y0, y1, 20_000)
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.full((len(x), 3), [0.01, 0, 0.01]))
    online.train(300)
    posterior = online.snapshot()
    swept = SweptCells.for_area(scenario.area, 4.0)
    assert swept_seabed_sigma(posterior, swept) == 0.0  # no beam yet
    assert swept_seabed_sigma(posterior, None) == 0.0
    swept.add(x, y)
    sigma = swept_seabed_sigma(posterior, swept)
    _, west = posterior.predict_relative(x[:500], y[:500])
    assert 0.0 < sigma < 0.3
    assert abs(sigma - np.median(west)) < 0.05


@pytest.mark.parametrize("objective", ["ucb", "variance"])
def test_seabed_outside_the_area_can_be_made_worth_nothing(objective):
    """``value_outside_area = False``: a path along the area's western edge, half its swath
    outside, is worth less than when the outside counts (under UCB, which counts the swath's
    cells, about half; the variance objective's reduction outside is smaller to begin with,
    the map's inducing points staying near the area); a path well inside is worth the same."""
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    edge = DubinsPath([Pose(x0, y0 + 60.0, math.pi / 2), Pose(x0, y0 + 140.0, math.pi / 2)], 10.0)
    inner = DubinsPath([Pose(x0 + 100.0, y0 + 60.0, math.pi / 2),
                        Pose(x0 + 100.0, y0 + 140.0, math.pi / 2)], 10.0)
    swath = SwathModel(FanSwath(-1.0, 1.0))
    values = {}
    for counted in (True, False):
        settings = ValueSettings(objective=objective, value_outside_area=counted)
        values[counted] = path_values(posterior, [edge, inner], swath, settings,
                                      allowed=scenario.area).value
    assert values[False][1] == pytest.approx(values[True][1], rel=1e-9)
    low, high = (0.4, 0.6) if objective == "ucb" else (0.4, 0.9)
    assert low < values[False][0] / values[True][0] < high, values


def test_a_rollout_disc_outside_the_area_is_worth_nothing_where_asked():
    scenario, posterior = _prior_posterior()
    x0, y0, _x1, _y1 = scenario.area.bounds
    centres = np.array([[x0, y0], [x0 + 100.0, y0 + 100.0]])  # a corner; well inside
    counted = mean_sigma_around(posterior, centres, 15.0, 4000, np.random.default_rng(2))
    inside = mean_sigma_around(posterior, centres, 15.0, 4000, np.random.default_rng(2),
                               area=scenario.area)
    assert inside[1] == counted[1]
    assert abs(inside[0] / counted[0] - 0.25) < 0.03  # a quarter of the disc is in the area
