"""GeoTIFFs as public archives have them: Web Mercator, geographic degrees, south-up rows,
non-square cells, no CRS at all. Each loads onto square cells in true ground metres."""

import json
import math

import numpy as np
import pytest
import rasterio
from rasterio.crs import CRS
from rasterio.transform import Affine
from rasterio.warp import transform as warp_points

from bathyplan.world.loaders import load_geotiff

UTM = CRS.from_epsg(32610)  # the zone of 123 W, where the fixtures lie (37 N)


def _surface(easting, northing, scale=1.0):
    """An analytic seabed in UTM ground metres: a slope and two gentle undulations, of
    wavelengths ``scale`` x 3 km and 2.5 km."""
    return (-20.0 + 0.002 * (easting - 560_000.0)
            + 3.0 * np.sin(2 * np.pi * easting / (3000.0 * scale))
            + 2.0 * np.cos(2 * np.pi * northing / (2500.0 * scale)))


def _write(path, crs, transform, shape, scale=1.0):
    rows, cols = shape
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    x, y = transform * (cc.ravel(), rr.ravel())
    east, north = warp_points(crs, UTM, x, y)
    z = _surface(np.asarray(east), np.asarray(north), scale).reshape(shape).astype(np.float32)
    with rasterio.open(path, "w", driver="GTiff", width=cols, height=rows, count=1,
                       dtype="float32", crs=crs, transform=transform) as ds:
        ds.write(z, 1)


def _check_recovers_the_surface(bathy, tolerance, scale=1.0):
    assert CRS.from_wkt(bathy.georef.crs_wkt) == UTM
    xs, ys = bathy.cell_centres()
    xx, yy = np.meshgrid(xs, ys)
    east, north = bathy.georef.to_projected(xx, yy)
    truth = _surface(east, north, scale)
    ok = np.isfinite(bathy.elevation)
    interior = np.zeros_like(ok)
    interior[5:-5, 5:-5] = True  # bilinear resampling blurs the edge cells
    error = np.abs(bathy.elevation - truth)[ok & interior]
    assert ok.mean() > 0.6 and error.size > 100
    assert np.percentile(error, 99) < tolerance, np.percentile(error, 99)


def _ground_distance_check(bathy, crs):
    """Two points 1 km apart on the ground are 1 km apart in the local frame."""
    east = np.array([560_500.0, 561_500.0])
    north = np.array([4_096_000.0, 4_096_000.0])
    x, y = bathy.georef.to_local(east, north)
    assert math.hypot(x[1] - x[0], y[1] - y[0]) == pytest.approx(1000.0, rel=1e-6)


def test_south_up_non_square_web_mercator_is_reprojected_to_utm(tmp_path, capsys):
    mercator = CRS.from_epsg(3857)
    x0, y0 = warp_points(UTM, mercator, [560_000.0], [4_094_000.0])
    # Row 0 at the south (positive y pixel size), cells 12.5 x 10 m of Web Mercator.
    transform = Affine(12.5, 0.0, x0[0], 0.0, 10.0, y0[0])
    path = tmp_path / "mercator.tif"
    _write(path, mercator, transform, (400, 300))
    bathy = load_geotiff(path)
    assert "reprojected" in capsys.readouterr().err
    # 10 Web Mercator metres are 10 cos(37 deg) = 8.0 ground metres: the finer axis is kept.
    assert bathy.cell_size == pytest.approx(10.0 * math.cos(math.radians(37.0)), rel=0.03)
    _check_recovers_the_surface(bathy, tolerance=0.05)
    _ground_distance_check(bathy, mercator)


@pytest.mark.parametrize(("degrees", "cells", "scale", "tolerance"),
                         [(0.001, 100, 1.0, 0.5), (0.01, 60, 10.0, 0.5)])
def test_geographic_degrees_are_reprojected_to_utm(tmp_path, degrees, cells, scale, tolerance):
    """0.001 degrees (about 89 x 111 m cells) and 0.01 degrees (about 0.9 x 1.1 km, over a
    seabed whose undulations are ten times longer, as a grid that coarse would hold)."""
    wgs84 = CRS.from_epsg(4326)
    lon, lat = warp_points(UTM, wgs84, [558_000.0], [4_104_000.0])
    transform = Affine(degrees, 0.0, lon[0], 0.0, -degrees, lat[0])
    path = tmp_path / "degrees.tif"
    _write(path, wgs84, transform, (cells, cells), scale)
    bathy = load_geotiff(path)
    assert bathy.cell_size == pytest.approx(degrees * 111_320 * math.cos(math.radians(37.0)),
                                            rel=0.05)
    _check_recovers_the_surface(bathy, tolerance, scale)
    _ground_distance_check(bathy, wgs84)


def test_a_raster_without_a_crs_is_taken_as_local_metres(tmp_path, capsys):
    path = tmp_path / "local.tif"
    z = np.full((50, 40), -12.0, dtype=np.float32)
    with rasterio.open(path, "w", driver="GTiff", width=40, height=50, count=1,
                       dtype="float32", transform=Affine(2.0, 0, 100.0, 0, -2.0, 300.0)) as ds:
        ds.write(z, 1)
    bathy = load_geotiff(path)
    assert "no CRS" in capsys.readouterr().err
    assert bathy.cell_size == 2.0 and bathy.shape == (50, 40)
    assert (bathy.georef.origin_easting, bathy.georef.origin_northing) == (100.0, 200.0)


@pytest.mark.parametrize("kind", ["mercator", "degrees"])
def test_a_survey_without_a_map_completes_on_a_reprojected_grid(tmp_path, kind):
    from bathyplan.cli.main import main

    if kind == "mercator":
        crs = CRS.from_epsg(3857)
        x0, y0 = warp_points(UTM, crs, [560_000.0], [4_094_000.0])
        transform, shape = Affine(12.5, 0.0, x0[0], 0.0, 10.0, y0[0]), (400, 300)
    else:
        crs = CRS.from_epsg(4326)
        x0, y0 = warp_points(UTM, crs, [558_000.0], [4_104_000.0])
        transform, shape = Affine(0.001, 0.0, x0[0], 0.0, -0.001, y0[0]), (100, 100)
    path = tmp_path / f"{kind}.tif"
    _write(path, crs, transform, shape)
    assert main(["survey", "--bathymetry", str(path), "--area", "1000,1400,1000,1300",
                 "--planner", "lawnmower", "--no-map", "--no-progress", "--no-figure",
                 "--budget", "300", "--beams", "16", "--ping-rate", "2",
                 "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["grid_crs"] == "EPSG:32610" and summary["distance_m"] >= 300
