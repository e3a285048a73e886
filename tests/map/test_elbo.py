import gpytorch
import numpy as np
import pytest
import torch

from bathyplan.map import elbo
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.world.area import SurveyArea

AREA = SurveyArea.rectangle(0.0, 100.0, 0.0, 80.0)


def _trained_map(dtype="float64", **changes):
    config = MapConfig(num_inducing=40, minibatch=200, dtype=dtype, **changes)
    online = OnlineMap(AREA, config, depth_range=(-20.0, -10.0), seed=0)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, 3000), rng.uniform(0, 80, 3000)
    online.add_beams(x, y, -15.0 + np.sin(x / 8.0) + 0.02 * y, np.tile([0.01, 0, 0.01], (3000, 1)))
    online.train(60)  # away from the initial state, so every term is in play
    online.model.train()
    online.likelihood.train()
    return online


def _value_and_gradients(online, loss):
    params = [*online.model.parameters(), *online.likelihood.parameters()]
    for param in params:
        param.grad = None
    value = loss()
    value.backward()
    return value.detach(), [param.grad.clone() for param in params]


def _both_losses(online, num_data=1234):
    """(value, gradients) of the direct loss and of GPyTorch's ELBO on one minibatch."""
    x, z = online._minibatch()
    online.mll.num_data = num_data
    direct = _value_and_gradients(online, lambda: elbo.variational_elbo_loss(
        online.model, online.likelihood, x, z, num_data))
    return direct, _value_and_gradients(online, lambda: -online.mll(online.model(x), z))


@pytest.mark.parametrize("learn_inducing", [True, False])
def test_direct_loss_is_gpytorchs_elbo_value_and_gradients(learn_inducing):
    online = _trained_map(learn_inducing=learn_inducing, training_loss="direct")
    assert online._direct_loss
    direct, reference = _both_losses(online)
    torch.testing.assert_close(direct[0], reference[0], rtol=1e-12, atol=0)
    for ours, theirs in zip(direct[1], reference[1], strict=True):
        torch.testing.assert_close(ours, theirs, rtol=1e-9, atol=1e-12)


def test_the_kl_term_is_divided_by_num_data():
    online = _trained_map()
    x, z = online._minibatch()
    loss = [float(elbo.variational_elbo_loss(online.model, online.likelihood, x, z, n).detach())
            for n in (100, 200)]
    online.mll.num_data = 100
    assert loss[0] == pytest.approx(float(-online.mll(online.model(x), z).detach()), rel=1e-12)
    assert loss[0] > loss[1]  # the KL is positive, and halves with twice the data


def test_matern_gradient_is_the_derivative():
    x1 = torch.randn(7, 2, dtype=torch.float64, requires_grad=True)
    x2 = torch.randn(5, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: elbo.Matern52.apply(a, b, False), (x1, x2))
    assert torch.autograd.gradcheck(lambda a: elbo.Matern52.apply(a, a, True), (x1,))
    kernel = gpytorch.kernels.MaternKernel(nu=2.5).double()
    kernel.lengthscale = 1.0
    torch.testing.assert_close(elbo.Matern52.apply(x1, x2, False),
                               kernel(x1, x2).to_dense(), rtol=1e-12, atol=1e-14)


def test_float32_loss_is_gpytorchs_to_float32_rounding():
    online = _trained_map("float32")
    direct, reference = _both_losses(online)
    torch.testing.assert_close(direct[0], reference[0], rtol=1e-5, atol=0)
    for ours, theirs in zip(direct[1], reference[1], strict=True):
        assert float((ours - theirs).norm()) <= 1e-2 * float(theirs.norm()) + 1e-6


def test_trained_by_the_direct_loss_the_map_is_initialised_as_gpytorch_initialises_it():
    """GPyTorch initialises the variational distribution on its strategy's first call; a map
    trained without that call must not be reset to the prior by a later one."""
    maps = [_trained_map(training_loss=loss) for loss in ("direct", "gpytorch")]
    for online in maps:
        assert bool(online.model.variational_strategy.variational_params_initialized)
    x, z = maps[0]._minibatch()
    before = float(elbo.variational_elbo_loss(maps[0].model, maps[0].likelihood, x, z, 100).detach())
    maps[0].model(x)  # a GPyTorch call
    after = float(elbo.variational_elbo_loss(maps[0].model, maps[0].likelihood, x, z, 100).detach())
    assert after == before
    # The first steps draw the same initial distribution, so the maps start alike.
    grid = np.meshgrid(np.linspace(0, 100, 30), np.linspace(0, 80, 30))
    (mean_a, _), (mean_b, _) = (online.predict(*grid) for online in maps)
    assert np.abs(mean_a - mean_b).max() < 0.05


def test_natural_gradient_uses_gpytorchs_loss():
    online = OnlineMap(AREA, MapConfig(num_inducing=16, natural_gradient=True),
                       depth_range=(-20.0, -10.0))
    assert not elbo.supports(online.model) and not online._direct_loss
