import math

import numpy as np
import pytest
from scipy.stats import chi2

from bathyplan.world.bathymetry import Bathymetry
from bathyplan.world.navigation import DriftSimulator, NavigationConfig, NavigationSample
from bathyplan.world.sonar import BeamStore, Multibeam, Sonar, SonarConfig, SwathGeometry
from bathyplan.world.vehicle import DubinsPath, Pose


def _plane(a: float, b: float, c: float, size=200.0, cell=0.5) -> Bathymetry:
    n = round(size / cell)
    xs = (np.arange(n) + 0.5) * cell
    xx, yy = np.meshgrid(xs, xs)
    return Bathymetry(a * xx + b * yy + c, cell)


def _exact_nav(poses: np.ndarray) -> NavigationSample:
    return NavigationSample(poses, poses.copy(), np.zeros((len(poses), 3, 3)))


RNG = np.random.default_rng(0)


def _sonar(bathy, noise=0.0, beams=64):
    return Multibeam(SonarConfig(n_beams=beams, range_noise_std=noise), bathy, 1.0)


def test_flat_seabed_gives_the_analytic_footprint():
    bathy = _plane(0.0, 0.0, -16.0)
    sonar = _sonar(bathy)
    poses = np.array([[100.0, 100.0, math.pi / 2], [100.0, 100.04, math.pi / 2]])
    beams = sonar.ping(_exact_nav(poses), RNG)
    assert len(beams) == 128
    altitude = 15.0
    expected_x = 100.0 + altitude * np.tan(sonar.angles)  # heading north: starboard is east
    np.testing.assert_allclose(beams.x[:64], expected_x, atol=1e-4)
    np.testing.assert_allclose(beams.y[:64], 100.0, atol=1e-4)
    np.testing.assert_allclose(beams.z, -16.0, atol=1e-4)
    swath = beams.x[:64].max() - beams.x[:64].min()
    assert swath == pytest.approx(2 * sonar.geometry.half_width(np.asarray(15.0)), rel=1e-4) \
        == pytest.approx(30.0)
    assert isinstance(sonar, Sonar) and isinstance(sonar.geometry, SwathGeometry)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_sloping_seabed_hits_lie_on_the_plane_and_the_ray(yaw):
    a, b, c = 0.08, -0.05, -15.0
    bathy = _plane(a, b, c)
    sonar = _sonar(bathy)
    poses = np.array([[100.0, 90.0, yaw]])
    beams = sonar.ping(_exact_nav(poses), RNG)
    assert len(beams) == 64
    np.testing.assert_allclose(beams.z, a * beams.x + b * beams.y + c, atol=1e-4)
    # Each hit lies in the beam's direction from the sonar.
    dx, dy, dz = beams.x - 100.0, beams.y - 90.0, beams.z + 1.0
    along = dx * np.cos(yaw) + dy * np.sin(yaw)
    across = dx * np.sin(yaw) - dy * np.cos(yaw)
    np.testing.assert_allclose(along, 0.0, atol=1e-4)
    np.testing.assert_allclose(np.arctan2(across, -dz), sonar.angles, atol=1e-5)


def test_beams_that_miss_the_grid_are_dropped_not_stored_as_nan():
    bathy = _plane(0.0, 0.0, -16.0, size=40.0)
    sonar = _sonar(bathy)
    beams = sonar.ping(_exact_nav(np.array([[2.0, 20.0, math.pi / 2]])), RNG)  # west edge
    assert 0 < len(beams) < 64
    assert np.isfinite(beams.x).all() and (beams.x >= 0).all()


def test_range_noise_enters_depth_and_omega():
    bathy = _plane(0.0, 0.0, -16.0)
    noisy = _sonar(bathy, noise=0.1)
    poses = np.tile([[100.0, 100.0, 0.0]], (500, 1))
    beams = noisy.ping(_exact_nav(poses), np.random.default_rng(0))
    # Outer beam at 45 degrees: the depth sees cos 45 of the range noise.
    assert np.std(beams.z[::64] + 16.0) == pytest.approx(0.1 * math.sqrt(0.5), rel=0.15)
    np.testing.assert_allclose(beams.omega[::64, 0], 0.0, atol=1e-12)  # heading east: no x part
    np.testing.assert_allclose(beams.omega[::64, 2], 0.1**2 * 0.5, rtol=1e-5)


def test_omega_is_consistent_with_the_georeferencing_error():
    bathy = _plane(0.02, 0.01, -16.0)
    path = DubinsPath([Pose(20, 20, 0.4), Pose(150, 80, 1.2)], 10.0)
    poses = path.sample(np.arange(0.0, path.length, 0.4))
    config = NavigationConfig(0.5, 0.01, 0.01, 0.05, profile="none")  # large drift: the heading term matters
    threshold = chi2.ppf(0.95, df=2)
    inside = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        nav = DriftSimulator(config, 0.8, rng).propagate(poses, 0.5)
        last = NavigationSample(nav.estimated[-1:], nav.true[-1:], nav.covariance[-1:])
        beams = Multibeam(SonarConfig(range_noise_std=0.0), bathy, 1.0).ping(last, rng)
        error = np.stack([beams.x, beams.y], 1) - beams.true_xy
        for k in (0, 32, 63):
            om = np.array([[beams.omega[k, 0], beams.omega[k, 1]],
                           [beams.omega[k, 1], beams.omega[k, 2]]], dtype=np.float64)
            inside.append(error[k] @ np.linalg.solve(om, error[k]) <= threshold)
    assert 0.90 <= np.mean(inside) <= 0.99


def test_beam_store_grows_geometrically_and_keeps_every_beam():
    bathy = _plane(0.0, 0.0, -16.0)
    sonar = _sonar(bathy, beams=10)
    store = BeamStore(initial_capacity=16)
    capacities = set()
    expected = []
    for k in range(20):
        beams = sonar.ping(_exact_nav(np.array([[50.0 + k, 100.0, 0.0]] * 3)), RNG)
        store.append(beams)
        expected.append(beams.x)
        capacities.add(store.capacity)
    assert len(store) == 600
    assert sorted(capacities) == [32, 64, 128, 256, 512, 1024]
    np.testing.assert_array_equal(store.field("x"), np.concatenate(expected))
    assert store.field("x").dtype == np.float32
