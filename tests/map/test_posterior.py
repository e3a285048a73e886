import dataclasses

import numpy as np
import pytest
import torch

from bathyplan.map.base import mean_elevation, standardised_mean
from bathyplan.map.posterior import PointSet, PosteriorStack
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


@pytest.mark.parametrize("shape", [(64, 3, 2), (2, 3, 2), (5, 1, 2)])
def test_the_closed_form_gradient_is_autograds_to_rounding_with_the_same_values(shape):
    online = _prior_map()
    posterior = online.posterior().condition(*_data(100, 4)[:2], _data(100, 4)[2] + 15.0)
    generator = torch.Generator().manual_seed(sum(shape))
    points = torch.rand(*shape, generator=generator, dtype=torch.float64) * 45.0
    if shape[1] > 1:
        points[:, 1] = points[:, 0]  # coincident points
    weights = [torch.randn(s, generator=generator, dtype=torch.float64)
               for s in (shape[:-1], (*shape[:-1], shape[-2]))]
    results = []
    for closed_form in (False, True):
        x = points.clone().requires_grad_(True)
        mean, cov = posterior.joint(x, closed_form_gradient=closed_form)
        ((mean * weights[0]).sum() + (cov * weights[1]).sum()).backward()
        results.append((mean.detach(), cov.detach(), x.grad))
    (mean0, cov0, grad0), (mean1, cov1, grad1) = results
    np.testing.assert_allclose(mean1, mean0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(cov1, cov0, rtol=0, atol=1e-14)
    assert torch.isfinite(grad1).all()
    np.testing.assert_allclose(grad1, grad0, rtol=1e-10, atol=1e-14)
    assert grad0.abs().max() > 1e-3  # the comparison compares something


def test_the_closed_form_gradient_passes_gradcheck():
    online = _prior_map()
    posterior = online.posterior().condition(*_data(60, 5)[:2], _data(60, 5)[2] + 15.0)
    points = (torch.rand(2, 3, 2, generator=torch.Generator().manual_seed(0),
                         dtype=torch.float64) * 40.0).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: posterior.joint(p, closed_form_gradient=True),
                                    (points,))


def test_a_stacks_closed_form_gradient_is_autograds_row_by_row_and_passes_gradcheck():
    """Each row of a batch on its own conditioning: the closed form's values are autograd's
    path's to rounding, and so is its gradient, with coincident points in the batch."""
    online = _prior_map()
    base = online.posterior()
    maps = [base.condition(*_data(60, seed)[:2], _data(60, seed)[2] + 15.0) for seed in (5, 6)]
    stack = PosteriorStack(maps)
    generator = torch.Generator().manual_seed(3)
    points = torch.rand(4, 3, 2, generator=generator, dtype=torch.float64) * 45.0
    points[:, 1] = points[:, 0]
    which = torch.tensor([0, 1, 1, 0])
    weights = [torch.randn(4, 3, generator=generator, dtype=torch.float64),
               torch.randn(4, 3, 3, generator=generator, dtype=torch.float64)]
    results = []
    for closed_form in (False, True):
        x = points.clone().requires_grad_(True)
        mean, cov = stack.joint_relative(x, which, closed_form_gradient=closed_form)
        ((mean * weights[0]).sum() + (cov * weights[1]).sum()).backward()
        results.append((mean.detach(), cov.detach(), x.grad))
    (mean0, cov0, grad0), (mean1, cov1, grad1) = results
    np.testing.assert_allclose(mean1, mean0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(cov1, cov0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(grad1, grad0, rtol=1e-10, atol=1e-13)
    assert grad0.abs().max() > 1e-3
    # Row by row, the stack is each map's own joint posterior.
    for row, k in enumerate(which.tolist()):
        alone_mean, alone_cov = maps[k].joint_relative(points[row], closed_form_gradient=True)
        np.testing.assert_allclose(mean1[row], alone_mean, rtol=0, atol=1e-13)
        np.testing.assert_allclose(cov1[row], alone_cov, rtol=0, atol=1e-13)
    x = (torch.rand(2, 3, 2, generator=generator, dtype=torch.float64) * 40.0
         ).requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda p: stack.joint_relative(p, torch.tensor([1, 0]), closed_form_gradient=True), (x,))


def test_mean_only_predictions_are_the_full_predictions_means_to_the_bit():
    online = _prior_map()
    posterior = online.posterior().condition(*_data(100, 4)[:2], _data(100, 4)[2] + 15.0)
    x, y = np.meshgrid(np.linspace(0.0, 50.0, 13), np.linspace(0.0, 40.0, 7))
    assert np.array_equal(mean_elevation(posterior, x, y), posterior.predict(x, y)[0])
    assert np.array_equal(standardised_mean(posterior, x, y),
                          posterior.predict_standardised(x, y)[0])

    class _PlugIn:  # a posterior with only the protocol's methods
        predict = posterior.predict
        predict_standardised = posterior.predict_standardised

    assert np.array_equal(mean_elevation(_PlugIn(), x, y), posterior.predict(x, y)[0])
    assert np.array_equal(standardised_mean(_PlugIn(), x, y),
                          posterior.predict_standardised(x, y)[0])


def test_a_point_set_predicts_to_the_bit_and_shares_its_rows_only_with_the_same_kernel():
    online = _prior_map()
    posterior = dataclasses.replace(online.posterior(), batch=40)  # several batches
    child = posterior.condition(*_data(100, 4)[:2], _data(100, 4)[2] + 15.0)
    x, y = np.meshgrid(np.linspace(0.0, 60.0, 13), np.linspace(0.0, 60.0, 11))
    points = PointSet(x, y)
    for source in (posterior, child, posterior):
        anomaly, sigma = source.predict_relative_at(points)
        reference = source.predict_relative(x, y)
        assert anomaly.shape == x.shape
        assert np.array_equal(anomaly, reference[0]) and np.array_equal(sigma, reference[1])
    rows = points.rows(child)
    assert points.rows(posterior) is rows  # the conditioned map kept the kernel
    other = dataclasses.replace(child, lengthscale=child.lengthscale * 1.5)
    assert points.rows(other) is not rows
    assert np.array_equal(other.predict_relative_at(points)[1], other.predict_relative(x, y)[1])
    moved = dataclasses.replace(other, origin=other.origin + 5.0)  # another frame, same tensor
    assert np.array_equal(moved.predict_relative_at(points)[1], moved.predict_relative(x, y)[1])
