import numpy as np
import pytest
import torch
from botorch.acquisition import qUpperConfidenceBound
from botorch.posteriors.gpytorch import GPyTorchPosterior
from botorch.sampling import SobolQMCNormalSampler

from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.acquisition import DenseGPyTorchPosterior, PosteriorModel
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
