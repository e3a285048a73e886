import dataclasses
import math

import numpy as np
import pytest
import torch
from linear_operator.utils.errors import NotPSDError

from bathyplan.errors import ConfigError
from bathyplan.map.svgp import MapConfig, OnlineMap, prediction_settings
from bathyplan.world.area import SurveyArea

AREA = SurveyArea.rectangle(0.0, 100.0, 0.0, 80.0)


def _beams(n, seed=0, omega=0.01):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 100, n), rng.uniform(0, 80, n)
    z = -15.0 + np.sin(x / 8.0) + 0.02 * y
    return x, y, z, np.tile([omega, 0.0, omega], (n, 1))


def _map(**changes):
    config = MapConfig(num_inducing=32, minibatch=128, **changes)
    return OnlineMap(AREA, config, depth_range=(-20.0, -10.0), seed=0)


@pytest.mark.parametrize("cell", [0.0, 1.0])
def test_num_data_counts_beams_or_the_cells_that_hold_them(monkeypatch, cell):
    online = _map(independent_cell=cell)
    seen = []
    original = online._loss

    def spy(x, z):
        loss = original(x, z)
        seen.append((online.mll.num_data, online.num_data, x.shape[0]))
        return loss

    monkeypatch.setattr(online, "_loss", spy)
    for k in range(3):
        online.add_beams(*_beams(500 * (k + 1), seed=k))
        online.train(4)
    assert all(batch == 128 for *_, batch in seen)
    if cell == 0.0:  # every beam is an independent observation
        assert [s[0] for s in seen] == [500] * 4 + [1500] * 4 + [3000] * 4
        return
    cells = set()
    for k in range(3):  # beams in the same 1 m cell count once
        x, y, *_ = _beams(500 * (k + 1), seed=k)
        cells |= set(zip(np.floor(x).astype(int), np.floor(y).astype(int), strict=True))
    assert seen[-1][0] == len(cells) < 3000
    assert seen[0][0] < seen[4][0] < seen[-1][0]


def test_training_fits_a_smooth_seabed():
    online = _map(learning_rate=0.05)
    online.add_beams(*_beams(4000))
    x, y, z, _ = _beams(500, seed=9)
    before = np.sqrt(np.mean((online.predict(x, y)[0] - z) ** 2))
    online.train(300)
    after = np.sqrt(np.mean((online.predict(x, y)[0] - z) ** 2))
    assert after < 0.3 * before


def test_fast_prediction_matches_gpytorch_posterior():
    online = _map(dtype="float64")
    online.add_beams(*_beams(3000))
    online.train(50)
    x, y, _, _ = _beams(400, seed=3)
    mean, std = online.predict(x, y)
    ref_mean, ref_std = online.predict_gpytorch(x, y)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-8)
    np.testing.assert_allclose(std, ref_std, rtol=1e-3)


def test_prediction_is_batched_and_keeps_the_shape():
    online = _map(prediction_batch=1000)
    online.add_beams(*_beams(1000))
    xx, yy = np.meshgrid(np.linspace(0, 100, 70), np.linspace(0, 80, 50))
    mean, std = online.predict(xx, yy)
    assert mean.shape == std.shape == (50, 70)
    assert np.isfinite(mean).all() and (std > 0).all()
    # The mean alone is the same mean, to the bit.
    np.testing.assert_array_equal(online.predict_mean(xx, yy), mean)


def test_the_prediction_batch_changes_only_rounding_and_is_picked_by_device():
    online = _map()
    online.add_beams(*_beams(2000))
    online.train(20)
    xx, yy = np.meshgrid(np.linspace(0, 100, 90), np.linspace(0, 80, 70))
    with prediction_settings():
        posterior = online.posterior()
    whole = dataclasses.replace(posterior, batch=xx.size).predict(xx, yy)
    for batch in (1, 97, 1000):
        for a, b in zip(dataclasses.replace(posterior, batch=batch).predict(xx, yy), whole,
                        strict=True):
            # BLAS kernels differ with the rows of a batch: float32 rounding, no more.
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-4)
    assert MapConfig(num_inducing=250).prediction_rows() == 2048
    assert MapConfig(num_inducing=250, prediction_batch=500).prediction_rows() == 500
    with pytest.raises(ConfigError, match="prediction_batch"):
        MapConfig(prediction_batch=-1)


def test_saved_and_loaded_map_predicts_identically(tmp_path):
    online = _map()
    online.add_beams(*_beams(2000))
    online.train(30)
    online.save(tmp_path / "map.pt")
    other = OnlineMap(AREA, online.config, depth_range=(-20.0, -10.0), seed=5)
    other.load(tmp_path / "map.pt")
    x, y, _, _ = _beams(300, seed=4)
    for a, b in zip(online.predict(x, y), other.predict(x, y), strict=True):
        np.testing.assert_array_equal(a, b)
    snapshot = online.snapshot()
    online.train(10)
    assert not np.array_equal(snapshot.predict(x, y)[0], online.predict(x, y)[0])


def test_nan_and_absurd_beams_are_rejected_and_counted():
    online = _map()
    x, y, z, omega = _beams(100)
    z[3] = np.nan
    x[4] = np.inf
    z[5] = -45.0  # 25 m below the deepest ground truth
    omega[6, 0] = np.nan
    assert online.add_beams(x, y, z, omega) == 96
    assert online.events["rejected_beams"] == 4 and online.num_data == 96


def test_a_cholesky_failure_is_retried_with_more_jitter(monkeypatch):
    online = _map()
    online.add_beams(*_beams(500))
    original = online._loss
    calls = {"n": 0}

    def flaky(x, z):
        calls["n"] += 1
        if calls["n"] == 1:
            raise NotPSDError("injected")
        return original(x, z)

    monkeypatch.setattr(online, "_loss", flaky)
    online.train(5)
    assert online.events["cholesky_retries"] == 1 and online.steps == 5


def test_a_persistent_failure_restores_the_last_good_state(monkeypatch):
    online = _map()
    online.add_beams(*_beams(500))
    online.train(100)  # a good state is kept every 100 steps
    good = {k: v.clone() for k, v in online.model.state_dict().items()}
    with torch.no_grad():  # the iterate wanders off, as a diverging optimiser's would
        for param in online.model.parameters():
            param.add_(0.5)

    def broken(x, z):
        raise NotPSDError("injected")

    monkeypatch.setattr(online, "_loss", broken)
    online.train(3)
    assert online.events["restored_states"] == 3
    restored = online.model.state_dict()
    assert all(torch.equal(restored[k], v) for k, v in good.items())

    monkeypatch.setattr(online, "_loss", lambda x, z: torch.tensor(math.nan))
    online.train(2)
    assert online.events["nonfinite_losses"] == 2


@pytest.mark.parametrize("bad", [{"num_inducing": 0}, {"learning_rate": -1.0},
                                 {"dtype": "float16"}, {"device": "warp-drive"},
                                 {"training_loss": "fast"}])
def test_bad_map_settings_are_refused(bad):
    from bathyplan.errors import ConfigError

    with pytest.raises(ConfigError):
        MapConfig(**bad)


def test_snapshot_for_planners_is_float64_and_matches_the_map():
    online = _map()  # a float32 map
    online.add_beams(*_beams(2000))
    online.train(20)
    snapshot = online.snapshot()
    assert snapshot.dtype == torch.float64  # float32 covariances turn indefinite (qUCB Cholesky)
    x, y, _, _ = _beams(200, seed=6)
    np.testing.assert_allclose(snapshot.predict(x, y)[0], online.predict(x, y)[0], atol=2e-3)
    assert _map().snapshot() is None  # no beam yet: nothing to plan on


def _beams_in_one_half(n, seed=0):
    x, y, z, omega = _beams(n, seed)
    return 0.5 * x, y, z, omega  # x in [0, 50]: the right half never sees a beam


@pytest.mark.parametrize("travel", [0.5, math.inf])
def test_learned_inducing_points_stay_in_their_box(travel):
    online = _map(learning_rate=0.05, inducing_travel=travel)
    home = online.inducing_points().copy()
    online.add_beams(*_beams_in_one_half(3000))
    online.train(150)
    points = online.model.variational_strategy.inducing_points.detach().numpy() * online.scale
    assert np.all(points >= -1e-6) and np.all(points <= np.array([100.0, 80.0]) + 1e-6)
    moved = np.abs(points - home)
    assert moved.max() > 0.1  # they are learned
    if math.isfinite(travel):
        cell = np.array([100.0 / 6, 80.0 / 6])  # 32 points on a 100 x 80 m box: a 6 x 6 grid
        assert np.all(moved <= travel * cell + 1e-3)


def test_the_inducing_step_is_a_share_of_the_layout_cell():
    default = _map()
    assert [g["lr"] for g in default.optimizer.param_groups] == [default.config.learning_rate]
    online = _map(inducing_step=0.02)
    cell = np.mean([100.0 / 6, 80.0 / 6])  # 32 points on a 100 x 80 m box: a 6 x 6 grid

    def points():  # the iterate's, in metres (inducing_points() gives the average's)
        return online.model.variational_strategy.inducing_points.detach().numpy() * online.scale

    home = points().copy()
    online.add_beams(*_beams(2000))
    online.train(1)
    # Adam's first step moves every coordinate by its step size, whatever the gradient's size.
    assert np.abs(points() - home).max() == pytest.approx(0.02 * cell, rel=5e-3)
    online.train(20)
    assert np.abs(points() - home).max() <= 21 * 0.02 * cell * 3.2
    assert _map(learn_inducing=False, inducing_step=0.02).optimizer.param_groups[0]["lr"] == 0.02


def test_a_negative_inducing_step_is_refused():
    with pytest.raises(ConfigError):
        MapConfig(inducing_step=-0.1)


def _full_batch_loss(online):
    """-ELBO per beam over every beam, inputs at their means, of the model's iterate."""
    from bathyplan.map import elbo

    n = online.num_data
    x, z = (torch.as_tensor(a, dtype=online.dtype) for a in online._draw(np.arange(n)))
    with torch.no_grad():
        return float(elbo.variational_elbo_loss(online.model, online.likelihood, x, z,
                                                online._elbo_num_data()))


def test_the_variational_optimum_maximises_the_elbo_over_q():
    online = _map(dtype="float64", uncertain_inputs=False)
    online.add_beams(*_beams(3000))
    online.train(40)  # q far from its optimum after a few steps
    before = _full_batch_loss(online)
    online.set_variational_optimum(bin_side=0.01)
    at_optimum = _full_batch_loss(online)
    assert at_optimum < before - 1e-3
    distribution = online.model.variational_strategy._variational_distribution
    rng = np.random.default_rng(1)
    with torch.no_grad():
        mean, factor = (distribution.variational_mean.clone(),
                        distribution.chol_variational_covar.clone())
        for _ in range(3):  # any other q is worse
            distribution.variational_mean.copy_(mean + 0.05 * torch.as_tensor(
                rng.standard_normal(mean.shape)))
            distribution.chol_variational_covar.copy_(factor * 1.05)
            assert _full_batch_loss(online) > at_optimum
            distribution.variational_mean.copy_(mean)
            distribution.chol_variational_covar.copy_(factor)


@pytest.mark.parametrize("bin_side", [0.01, 0.125])
def test_the_optimum_is_what_predictions_use_and_training_goes_on_from_it(bin_side):
    online = _map(dtype="float64", uncertain_inputs=False)
    online.add_beams(*_beams(3000))
    online.train(40)
    online.set_variational_optimum(bin_side)
    posterior = online.posterior()
    prior = dataclasses.replace(posterior, mean_v=torch.zeros(32, dtype=torch.float64),
                                chol_s=torch.eye(32, dtype=torch.float64), _alpha=None,
                                _a=None, _cast={})
    x, y, z, _ = _beams(3000)
    standardised = (z - online.output_mean) / online.output_scale
    expected = prior.from_prior(x, y, standardised,
                                posterior.noise * 3000 / online._elbo_num_data())
    xt, yt, _, _ = _beams(200, seed=5)
    # Pooling the beams in bins of an eighth of a spacing moves the map by far less than its
    # sigma; with tiny bins it is the optimum over the beams themselves.
    share = 1e-4 if bin_side == 0.01 else 0.05
    mean, std = posterior.predict(xt, yt)
    ref_mean, ref_std = expected.predict(xt, yt)
    assert np.all(np.abs(mean - ref_mean) <= share * ref_std)
    np.testing.assert_allclose(std, ref_std, rtol=share)
    online.train(5)
    assert online.steps == 45 and np.all(np.isfinite(online.predict(xt, yt)[1]))


def test_from_prior_is_conditioning_the_prior_in_chunks():
    online = _map(dtype="float64")
    online.add_beams(*_beams(500))
    online.train(10)
    posterior = dataclasses.replace(online.posterior(), batch=64)
    prior = dataclasses.replace(posterior, mean_v=torch.zeros(32, dtype=torch.float64),
                                chol_s=torch.eye(32, dtype=torch.float64), _alpha=None,
                                _a=None, _cast={})
    x, y, z, _ = _beams(300, seed=2)
    values = (z - online.output_mean) / online.output_scale
    chunked = prior.from_prior(x, y, values, 0.05)
    whole = prior.condition(x, y, values, 0.05)
    np.testing.assert_allclose(chunked.mean_v.numpy(), whole.mean_v.numpy(), atol=1e-8)
    np.testing.assert_allclose((chunked.chol_s @ chunked.chol_s.mT).numpy(),
                               (whole.chol_s @ whole.chol_s.mT).numpy(), atol=1e-8)


def test_a_bad_bin_is_refused():
    online = _map()
    online.add_beams(*_beams(100))
    with pytest.raises(ConfigError):
        online.set_variational_optimum(bin_side=0.0)
