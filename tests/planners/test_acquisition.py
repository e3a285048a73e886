import numpy as np
import pytest
import torch
from botorch.acquisition import qUpperConfidenceBound
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler

from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.acquisition import DenseGPyTorchPosterior, PosteriorModel, optimise_ucb
from bathyplan.world.area import SurveyArea


class _GPyTorchSampled(PosteriorModel):
    posterior_class = GPyTorchPosterior


@pytest.fixture(scope="module")
def posterior():
    area = SurveyArea.rectangle(0.0, 100.0, 0.0, 80.0)
    online = OnlineMap(area, MapConfig(num_inducing=36, minibatch=256), depth_range=(-25.0, -10.0),
                       seed=0)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 50, 3000), rng.uniform(0, 80, 3000)
    online.add_beams(x, y, -20.0 + 0.05 * x + np.sin(y / 9.0), np.full((3000, 3), [0.01, 0, 0.01]))
    online.train(60)
    return online.snapshot()


def _value_and_gradient(model, points, pending):
    acquisition = qUpperConfidenceBound(
        model, beta=100.0, sampler=SobolQMCNormalSampler(torch.Size([64]), seed=3),
        X_pending=pending)
    x = points.clone().requires_grad_(True)
    value = acquisition(x)
    (gradient,) = torch.autograd.grad(value.sum(), x)
    return value.detach(), gradient


@pytest.mark.parametrize("shape", [(64, 3, 2), (2, 3, 2), (1, 1, 2), (5, 4, 2)])
@pytest.mark.parametrize("with_pending", [False, True])
def test_the_dense_posterior_gives_gpytorchs_qucb_values_and_gradients_to_the_bit(
        posterior, shape, with_pending):
    """The planner's decisions, and so every recorded survey, depend on it."""
    generator = torch.Generator().manual_seed(sum(shape))
    points = torch.rand(*shape, generator=generator, dtype=torch.float64) * 90.0 + 5.0
    if shape[1] > 1:
        points[:, 1] = points[:, 0]  # coincident points: a singular batch covariance
    pending = torch.tensor([[60.0, 40.0]], dtype=torch.float64) if with_pending else None
    dense = _value_and_gradient(PosteriorModel(posterior), points, pending)
    reference = _value_and_gradient(_GPyTorchSampled(posterior), points, pending)
    assert torch.equal(dense[0], reference[0])
    assert torch.equal(dense[1], reference[1])
    assert torch.isfinite(dense[1]).all()


def test_the_dense_posterior_is_the_one_the_planner_samples(posterior):
    points = torch.tensor([[[10.0, 10.0], [70.0, 60.0]]], dtype=torch.float64)
    assert type(PosteriorModel(posterior).posterior(points)) is DenseGPyTorchPosterior


class _CountingPosterior:
    """A plug-in's posterior (no ``closed_form_gradient``) that counts joint evaluations."""

    def __init__(self, posterior):
        self._posterior = posterior
        self.joint_calls = 0

    def joint_relative(self, points):
        self.joint_calls += 1
        return self._posterior.joint_relative(points)


def _optimise(posterior, q, **options):
    # BoTorch picks the restarts among the raw samples with torch's global generator.
    with torch.random.fork_rng():
        torch.manual_seed(0)
        return optimise_ucb(posterior, np.array([[5.0, 5.0], [95.0, 75.0]]), 100.0, q, seed=4,
                            num_restarts=2, raw_samples=32, maxiter=40, mc_samples=64,
                            **options)


def _evaluations(posterior, q, **options):
    counting = _CountingPosterior(posterior)
    candidates, value = _optimise(counting, q, **options)
    return counting.joint_calls, candidates, value


def test_a_looser_mc_tolerance_stops_qucb_sooner_and_leaves_the_analytic_ucb_alone(posterior):
    full, _, full_value = _evaluations(posterior, 3)
    loose, _, loose_value = _evaluations(posterior, 3, mc_ftol=1e-3)
    assert loose < full
    assert loose_value >= 0.9 * full_value  # it stops near the optimum, not at the start
    analytic = [_evaluations(posterior, 1, mc_ftol=f) for f in (0.0, 1e-3)]
    assert analytic[0][0] == analytic[1][0]
    np.testing.assert_array_equal(analytic[0][1], analytic[1][1])


def test_the_closed_form_gradient_reaches_the_same_optimum_to_rounding(posterior):
    runs = [_optimise(posterior, 3, closed_form_gradient=flag) for flag in (False, True)]
    assert runs[1][1] == pytest.approx(runs[0][1], rel=1e-6)
    # A plug-in posterior without the argument is differentiated by autograd instead.
    assert _evaluations(posterior, 3, closed_form_gradient=True)[0] > 0
