import numpy as np
import pytest

from bathyplan.errors import DataError
from bathyplan.world.bathymetry import Bathymetry, GeoReference


def plane(a=0.1, b=-0.05, c=-15.0, shape=(40, 60), cell=0.5):
    ny, nx = shape
    x = (np.arange(nx) + 0.5) * cell
    y = (np.arange(ny) + 0.5) * cell
    xx, yy = np.meshgrid(x, y)
    return Bathymetry(a * xx + b * yy + c, cell, GeoReference(1000.0, 2000.0, None))


def test_bilinear_sampling_is_exact_on_a_plane():
    bathy = plane()
    rng = np.random.default_rng(1)
    x = rng.uniform(0.25, bathy.width - 0.25, 1000)
    y = rng.uniform(0.25, bathy.height - 0.25, 1000)
    np.testing.assert_allclose(bathy.sample(x, y), 0.1 * x - 0.05 * y - 15.0, atol=1e-5)


def test_sampling_outside_grid_or_next_to_nodata_is_nan():
    bathy = plane()
    elevation = bathy.elevation.copy()
    elevation[10, 10] = np.nan
    holed = Bathymetry(elevation, 0.5)
    x_nodata = (10 + 0.5) * 0.5 + 0.1
    values = holed.sample(np.array([-1.0, 5.0, 100.0, x_nodata]),
                          np.array([5.0, -0.1, 5.0, x_nodata]))
    assert np.isnan(values).all()
    assert holed.nodata_mask.sum() == 1


def test_cell_centres_and_north_up_order():
    bathy = plane(shape=(3, 4))
    xs, ys = bathy.cell_centres()
    np.testing.assert_allclose(xs, [0.25, 0.75, 1.25, 1.75])
    np.testing.assert_allclose(ys, [0.25, 0.75, 1.25])
    assert bathy.north_up()[0, 0] == bathy.elevation[-1, 0]
    e, n = bathy.georef.to_projected(np.array([1.0]), np.array([2.0]))
    assert (e[0], n[0]) == (1001.0, 2002.0)


@pytest.mark.parametrize("grid", [np.zeros(5), np.full((3, 3), np.nan)])
def test_invalid_grids_are_refused(grid):
    with pytest.raises(DataError):
        Bathymetry(grid, 1.0)


def test_non_positive_cell_size_is_refused():
    with pytest.raises(DataError):
        Bathymetry(np.zeros((3, 3)), 0.0)


def test_fine_relief_of_a_plane_is_zero_and_of_a_sinusoid_follows_the_gaussian_filter():
    from bathyplan.world.bathymetry import fine_relief_rms

    cell, wavelength, amplitude = 0.5, 10.0, 2.0
    x = (np.arange(400) + 0.5) * cell
    xx, yy = np.meshgrid(x, x)
    mask = (xx > 40) & (xx < 160) & (yy > 40) & (yy < 160)  # 40 m from every grid edge
    flat = fine_relief_rms(Bathymetry(0.1 * xx - 0.05 * yy - 15.0, cell), mask, (2.0, 5.0))
    assert max(flat.values()) < 1e-3
    wavy = Bathymetry(-15.0 + amplitude * np.sin(2 * np.pi * xx / wavelength), cell)
    for scale, rms in fine_relief_rms(wavy, mask, (1.0, 2.0, 5.0)).items():
        kept = np.exp(-2 * np.pi ** 2 * scale ** 2 / wavelength ** 2)
        assert rms == pytest.approx(amplitude / np.sqrt(2) * (1 - kept), rel=0.02)


def test_fine_relief_leaves_no_data_out_and_refuses_a_wrong_mask():
    from bathyplan.world.bathymetry import fine_relief_rms

    bathy = plane(shape=(80, 80))
    elevation = bathy.elevation.copy()
    elevation[30:40, 30:40] = np.nan
    holed = Bathymetry(elevation, 0.5)
    mask = np.ones(holed.shape, dtype=bool)
    relief = fine_relief_rms(holed, mask, (2.0,))
    assert np.isfinite(relief[2.0]) and relief[2.0] < 0.05  # a plane, edges and hole included
    with pytest.raises(DataError, match="mask"):
        fine_relief_rms(holed, mask[:10], (2.0,))
    with pytest.raises(DataError, match="positive"):
        fine_relief_rms(holed, mask, (0.0,))
