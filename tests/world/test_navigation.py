import math

import numpy as np
from scipy.stats import chi2

from bathyplan.config import NavigationConfig
from bathyplan.world.navigation import DriftSimulator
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
    nav = DriftSimulator(NavigationConfig(0, 0, 0, 0), 0.8, np.random.default_rng(0)).propagate(
        poses, 0.5)
    np.testing.assert_allclose(nav.true, nav.estimated, atol=1e-9)
