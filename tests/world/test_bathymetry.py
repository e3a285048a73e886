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
