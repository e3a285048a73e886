import numpy as np
import pytest
import torch

from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.world.area import SurveyArea

AREA = SurveyArea.rectangle(0.0, 60.0, 0.0, 60.0)


def _data(n, seed):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 60, n), rng.uniform(0, 60, n)
    return x, y, -15.0 + np.sin(x / 6.0) * np.cos(y / 9.0)


def _prior_map():
    online = OnlineMap(AREA, MapConfig(num_inducing=16, dtype="float64", uncertain_inputs=False),
                       depth_range=(-20.0, -10.0),
                       seed=0)
    x, y, z = _data(10, 0)
    online.add_beams(x, y, z, np.zeros((10, 3)))  # fixes the output standardisation only
    online.output_mean, online.output_scale = -15.0, 1.0
    model = online.model
    model.covar_module.base_kernel.lengthscale = 0.3
    model.covar_module.outputscale = 1.5
    online.likelihood.noise = 0.01
    dist = model.variational_strategy._variational_distribution
    with torch.no_grad():  # q(v) = the prior N(0, I)
        dist.variational_mean.zero_()
        dist.chol_variational_covar.copy_(torch.eye(16, dtype=torch.float64))
    online.reset_average()
    return online


def test_closed_form_conditioning_matches_a_map_refitted_on_the_same_data():
    online = _prior_map()
    first, second = _data(80, 1), _data(80, 2)
    fast = online.posterior()
    for x, y, z in (first, second):  # two conditioning steps, as down a tree branch
        fast = fast.condition(x, y, z + 15.0)

    # The slow way: optimise q on all the data with hyperparameters and inducing points frozen.
    x = np.concatenate([first[0], second[0]])
    y = np.concatenate([first[1], second[1]])
    z = np.concatenate([first[2], second[2]])
    for p in (*online.model.hyperparameters(), *online.likelihood.parameters()):
        p.requires_grad_(False)
    online.model.variational_strategy.inducing_points.requires_grad_(False)
    online._size = 0
    online.add_beams(x, y, z, np.zeros((len(z), 3)))
    online.config = MapConfig(num_inducing=16, dtype="float64", uncertain_inputs=False,
                              minibatch=len(z))
    online.optimizer = torch.optim.Adam(online.model.variational_parameters(), lr=0.05)
    online._rng = np.random.default_rng(0)
    # Full batch at every step, deterministic inputs: plain ELBO maximisation over q.
    online._minibatch = lambda: (
        torch.as_tensor((np.stack([x, y], 1) - online.origin) / online.scale),
        torch.as_tensor(z + 15.0))
    online.train(1500)
    slow = online.posterior()

    gx, gy = np.meshgrid(np.linspace(2, 58, 15), np.linspace(2, 58, 15))
    fast_mean, fast_std = fast.predict(gx, gy)
    slow_mean, slow_std = slow.predict(gx, gy)
    np.testing.assert_allclose(fast_mean, slow_mean, atol=0.02)
    np.testing.assert_allclose(fast_std, slow_std, atol=0.01)
    prior_std = online.posterior().outputscale ** 0.5
    assert fast_std.mean() < 0.75 * prior_std  # the data did shrink the uncertainty


def test_conditioning_on_the_posterior_mean_keeps_the_mean_and_shrinks_sigma():
    online = _prior_map()
    x, y, z = _data(200, 3)
    base = online.posterior().condition(x, y, z + 15.0)
    px, py = np.array([10.0, 30.0, 50.0]), np.array([50.0, 30.0, 10.0])
    mean, std = base.predict_standardised(px, py)
    fx, fy = np.full(40, 30.0) + np.linspace(-3, 3, 40), np.full(40, 30.0)
    fantasy = base.condition(fx, fy, base.predict_standardised(fx, fy)[0])
    mean2, std2 = fantasy.predict_standardised(px, py)
    np.testing.assert_allclose(mean2, mean, atol=1e-6)
    assert std2[1] < std[1] and std2[0] == pytest.approx(std[0], rel=0.05)


def test_joint_posterior_is_differentiable_and_matches_prediction():
    online = _prior_map()
    posterior = online.posterior().condition(*_data(100, 4)[:2], _data(100, 4)[2] + 15.0)
    pts = torch.tensor([[[10.0, 10.0], [10.0, 10.0], [40.0, 20.0]]], dtype=torch.float64,
                       requires_grad=True)
    mean, cov = posterior.joint(pts)
    ref_mean, ref_std = posterior.predict_standardised(np.array([10.0, 10.0, 40.0]),
                                                       np.array([10.0, 10.0, 20.0]))
    np.testing.assert_allclose(mean.detach().numpy()[0], ref_mean, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(np.diag(cov.detach().numpy()[0])), ref_std, atol=1e-9)
    (mean.sum() + cov.sum()).backward()
    assert torch.isfinite(pts.grad).all()  # coincident points do not give NaN gradients
