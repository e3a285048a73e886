import math

import numpy as np
import pytest
from scipy.stats import chi2

from bathyplan.errors import ConfigError
from bathyplan.world.navigation import DriftSimulator, NavigationConfig
from bathyplan.world.vehicle import DubinsPath, Pose


def _survey_poses(dt=0.5, speed=0.8):
    path = DubinsPath([Pose(0, 0, math.pi / 2), Pose(0, 300, math.pi / 2),
                       Pose(20, 300, -math.pi / 2), Pose(20, 0, -math.pi / 2)], 10.0)
    return path.sample(np.arange(0.0, path.length, speed * dt)), path.length


def test_covariance_is_consistent_with_the_simulated_error():
    """Share of true errors inside the 95 % ellipse over many seeds (NEES test)."""
    poses, _ = _survey_poses()
    config = NavigationConfig()
    threshold = chi2.ppf(0.95, df=2)
    inside = []
    for seed in range(400):
        sim = DriftSimulator(config, 0.8, np.random.default_rng(seed))
        # Two chunks, to check that the state carries over between calls.
        half = len(poses) // 2
        sim.propagate(poses[:half], 0.5)
        nav = sim.propagate(poses[half:], 0.5)
        for k in (len(nav.true) // 3, -1):
            error = nav.true[k, :2] - nav.estimated[k, :2]
            nees = error @ np.linalg.solve(nav.covariance[k, :2, :2], error)
            inside.append(nees <= threshold)
    share = float(np.mean(inside))
    assert 0.90 <= share <= 0.99, share


def test_default_drift_is_about_a_thousandth_of_distance():
    # On a straight line the biases accumulate (on a lawn-mower they partly cancel).
    length = 1000.0
    poses = DubinsPath([Pose(0, 0, 0.3), Pose(length * math.cos(0.3), length * math.sin(0.3),
                                              0.3)], 10.0).sample(np.arange(0.0, length, 0.4))
    errors = []
    for seed in range(200):
        nav = DriftSimulator(NavigationConfig(), 0.8, np.random.default_rng(seed)).propagate(
            poses, 0.5)
        errors.append(np.hypot(*(nav.true[-1, :2] - nav.estimated[-1, :2])))
    rms_per_axis = np.sqrt(np.mean(np.square(errors)) / 2)
    assert 0.0005 * length < rms_per_axis < 0.002 * length


def test_zero_drift_keeps_the_true_pose_on_the_estimate():
    poses, _ = _survey_poses()
    nav = DriftSimulator(NavigationConfig.none(), 0.8, np.random.default_rng(0)).propagate(
        poses, 0.5)
    np.testing.assert_allclose(nav.true, nav.estimated, atol=1e-9)


def _nees_share(config, seeds=300, dt=0.5):
    """Share of pose errors (x, y, heading) inside their 95 % ellipsoid, at several moments."""
    poses, _ = _survey_poses(dt=dt)
    threshold = chi2.ppf(0.95, df=3)
    inside = []
    for seed in range(seeds):
        sim = DriftSimulator(config, 0.8, np.random.default_rng(seed))
        third = len(poses) // 3
        chunks = [sim.propagate(poses[k:k + third], dt) for k in range(0, len(poses), third)]
        for nav in chunks:
            for k in (0, len(nav.true) // 2, -1):
                error = nav.true[k] - nav.estimated[k]
                nees = error @ np.linalg.solve(nav.covariance[k], error)
                inside.append(nees <= threshold)
    return float(np.mean(inside)), sim


@pytest.mark.parametrize("profile", ["dvl-ins", "dead-reckoning", "usbl"])
def test_every_profile_has_a_covariance_consistent_with_its_errors(profile):
    share, sim = _nees_share(NavigationConfig(profile=profile))
    assert 0.92 <= share <= 0.98, share
    if profile == "usbl":
        assert sim.fixes >= 20  # the checks straddle many fixes


def test_a_fix_bounds_the_error():
    poses, _ = _survey_poses()
    errors = {}
    for profile in ("dvl-ins", "usbl"):
        final = []
        for seed in range(100):
            nav = DriftSimulator(NavigationConfig(profile=profile, fix_std=0.1 if profile == "usbl"
                                                  else None), 0.8,
                                 np.random.default_rng(seed)).propagate(poses, 0.5)
            final.append(np.hypot(*(nav.true[-1, :2] - nav.estimated[-1, :2])))
        errors[profile] = np.sqrt(np.mean(np.square(final)))
    assert errors["usbl"] < 0.5 * errors["dvl-ins"]


def test_gauss_markov_errors_have_their_variance_and_correlation_time():
    config = NavigationConfig(profile="none", heading_gm_std=0.01, heading_gm_time=50.0)
    dt, n = 0.5, 200_000
    sim = DriftSimulator(config, 0.8, np.random.default_rng(0))
    poses = np.zeros((n, 3))
    poses[:, 0] = 0.8 * dt * np.arange(n)
    heading_error = sim.propagate(poses, dt).true[:, 2]
    assert np.std(heading_error) == pytest.approx(0.01, rel=0.1)
    lag = int(50.0 / dt)
    centred = heading_error - heading_error.mean()
    autocorrelation = np.mean(centred[:-lag] * centred[lag:]) / np.var(centred)
    assert autocorrelation == pytest.approx(math.exp(-1.0), abs=0.08)


def test_a_profile_value_can_be_overridden_and_an_unknown_profile_is_refused():
    config = NavigationConfig(profile="dead-reckoning", heading_bias_std=0.0)
    assert config.heading_bias_std == 0.0 and config.speed_scale_std == 0.02
    with pytest.raises(ConfigError, match="profile"):
        NavigationConfig(profile="gps")


def test_a_run_configuration_switched_to_another_profile_takes_its_values():
    from bathyplan.config import RunConfig

    config = RunConfig().replace("navigation", profile="dead-reckoning")
    assert config.navigation == NavigationConfig(profile="dead-reckoning")
    assert config.navigation.heading_bias_std == 0.01
