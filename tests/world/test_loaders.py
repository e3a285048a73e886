import json
import tomllib
from pathlib import Path

import hyo2.bag
import numpy as np
import pytest
import rasterio
import xarray as xr
from rasterio.transform import from_origin

from bathyplan.errors import DataError
from bathyplan.world.loaders import load_bag, load_bathymetry

SAMPLES = Path(hyo2.bag.__file__).parent / "samples"


def test_sh2007_shape_cell_and_georeference(sh2007):
    assert sh2007.shape == (1246, 841)
    assert sh2007.cell_size == 0.5
    assert sh2007.georef.origin_easting == pytest.approx(360972.75)
    assert sh2007.georef.origin_northing == pytest.approx(4769371.75)
    assert sh2007.georef.origin_northing + sh2007.height == pytest.approx(4769994.75)
    assert "32619" in sh2007.georef.crs_wkt


def test_sh2007_known_cells(sh2007):
    # Values of the HDF5 dataset (row 0 = south), no-data 1e6 at the corners.
    assert np.isnan(sh2007.elevation[0, 0]) and np.isnan(sh2007.elevation[1245, 840])
    assert sh2007.elevation[600, 400] == pytest.approx(-12.546537, abs=1e-5)
    assert sh2007.elevation[148, 220] == pytest.approx(-12.854558, abs=1e-5)
    assert sh2007.elevation[1100, 700] == pytest.approx(-14.759754, abs=1e-5)
    assert int(np.isfinite(sh2007.elevation).sum()) == 721704
    low, high = sh2007.elevation_range
    assert -19.6 < low < -19.4 and -9.6 < high < -9.4
    # Sampling at a cell centre returns the cell.
    x, y = (400 + 0.5) * 0.5, (600 + 0.5) * 0.5
    assert sh2007.sample(x, y) == pytest.approx(-12.546537, abs=1e-5)


@pytest.mark.parametrize("name", ["sh2007", "bdb_01", "bdb_02"])
def test_bag_loader_matches_gdal(name, sh2007_path):
    path = sh2007_path if name == "sh2007" else SAMPLES / f"{name}.bag"
    ours = load_bag(path)
    with rasterio.open(path) as ds:
        gdal = ds.read(1).astype(np.float64)[::-1]  # GDAL is north-up; ours is south-up
        gdal[gdal >= 1e6 * 0.99] = np.nan
        transform = ds.transform
    np.testing.assert_array_equal(np.isnan(ours.elevation), np.isnan(gdal))
    np.testing.assert_allclose(ours.elevation, gdal, equal_nan=True)
    assert ours.cell_size == pytest.approx(transform.a)
    assert ours.georef.origin_easting == pytest.approx(transform.c)
    assert ours.georef.origin_northing + ours.height == pytest.approx(transform.f)


def test_corrupt_bag_is_refused():
    with pytest.raises(DataError, match="cannot read as BAG"):
        load_bathymetry(SAMPLES / "fake_00.bag")


def _grid():
    y, x = np.mgrid[0:20, 0:30]
    return (-15.0 + 0.01 * x - 0.02 * y).astype(np.float32)  # row 0 = south


def test_geotiff_round_trip(tmp_path):
    grid = _grid()
    grid[3, 4] = -9999.0
    path = tmp_path / "g.tif"
    with rasterio.open(path, "w", driver="GTiff", width=30, height=20, count=1, dtype="float32",
                       crs="EPSG:32619", transform=from_origin(5000.0, 8010.0, 0.5, 0.5),
                       nodata=-9999.0) as ds:
        ds.write(grid[::-1], 1)
    bathy = load_bathymetry(path)
    assert bathy.shape == (20, 30) and bathy.cell_size == 0.5
    assert bathy.georef.origin_easting == 5000.0 and bathy.georef.origin_northing == 8000.0
    assert np.isnan(bathy.elevation[3, 4])
    assert bathy.elevation[5, 7] == pytest.approx(grid[5, 7])
    assert "32619" in bathy.georef.crs_wkt


def test_every_format_takes_depth_positive_down_and_says_what_it_assumed(tmp_path, capsys,
                                                                         sh2007_path):
    depths = -_grid()  # all positive: depths, or a seabed above its datum
    path = tmp_path / "d.tif"
    with rasterio.open(path, "w", driver="GTiff", width=30, height=20, count=1, dtype="float32",
                       crs="EPSG:32619", transform=from_origin(5000.0, 8010.0, 0.5, 0.5)) as ds:
        ds.write(depths[::-1], 1)
    as_is = load_bathymetry(path)
    assert "no value is negative" in capsys.readouterr().err
    np.testing.assert_allclose(as_is.elevation, depths)
    flipped = load_bathymetry(path, positive_down=True)
    np.testing.assert_allclose(flipped.elevation, -depths)
    assert capsys.readouterr().err == ""
    np.save(tmp_path / "d.npy", depths[::-1])
    np.testing.assert_allclose(
        load_bathymetry(tmp_path / "d.npy", cell_size=1.0, positive_down=True).elevation, -depths)
    bag = load_bathymetry(sh2007_path)
    negated = load_bathymetry(sh2007_path, positive_down=True)
    assert "BAG stores elevations" in capsys.readouterr().err
    np.testing.assert_array_equal(np.isnan(negated.elevation), np.isnan(bag.elevation))
    assert np.nanmax(negated.elevation) == pytest.approx(-np.nanmin(bag.elevation))


def test_netcdf_depth_positive_down(tmp_path):
    grid = _grid()
    xs = 100.0 + (np.arange(30) + 0.5) * 2.0
    ys = 200.0 + (np.arange(20) + 0.5) * 2.0
    ds = xr.Dataset({"depth": (("y", "x"), -grid[::-1])}, coords={"x": xs, "y": ys[::-1]})
    path = tmp_path / "g.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    bathy = load_bathymetry(path)
    assert bathy.cell_size == 2.0
    assert bathy.georef.origin_easting == pytest.approx(100.0)
    assert bathy.georef.origin_northing == pytest.approx(200.0)
    np.testing.assert_allclose(bathy.elevation, grid)


def test_xyz_points_are_binned_by_mean(tmp_path):
    path = tmp_path / "p.xyz"
    rows = ["easting,northing,elevation", "10.1,20.1,-5", "10.4,20.3,-7", "11.2,20.2,-8",
            "10.2,21.4,-9", "11.9,21.9,-10"]
    path.write_text("\n".join(rows))
    bathy = load_bathymetry(path, cell_size=1.0)
    assert bathy.shape == (2, 2)
    assert bathy.georef.origin_easting == 10.0 and bathy.georef.origin_northing == 20.0
    np.testing.assert_allclose(bathy.elevation, [[-6.0, -8.0], [-9.0, -10.0]])
    depths = load_bathymetry(path, cell_size=1.0, positive_down=True)
    np.testing.assert_allclose(depths.elevation, -bathy.elevation)


def test_numpy_needs_a_cell_size(tmp_path):
    path = tmp_path / "g.npy"
    np.save(path, _grid()[::-1])
    with pytest.raises(DataError, match="cell size"):
        load_bathymetry(path)
    np.testing.assert_allclose(load_bathymetry(path, cell_size=0.5).elevation, _grid())
    npz = tmp_path / "g.npz"
    np.savez(npz, elevation=_grid()[::-1], cell_size=0.25, origin_easting=7.0)
    bathy = load_bathymetry(npz)
    assert bathy.cell_size == 0.25 and bathy.georef.origin_easting == 7.0


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("missing.bag", None, "not found"),
        ("survey.las", b"LASF", "unknown bathymetry format"),
        ("broken.tif", b"not a tiff", "cannot read as GeoTIFF"),
        ("broken.nc", b"garbage", "cannot read as netCDF"),
        ("broken.xyz", b"1 2 3\n4 five 6\n", "not a number"),
        ("broken.npy", b"nope", "cannot read as NumPy"),
        ("empty.bag", b"", "cannot read as BAG"),
    ],
)
def test_bad_files_raise_data_errors(tmp_path, name, content, message):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(DataError, match=message):
        load_bathymetry(path, cell_size=1.0)


SMXML = """<?xml version="1.0"?>
<smXML:MD_Metadata xmlns:smXML="http://metadata.dgiwg.org/smXML"
    xmlns:gml="http://www.opengis.net/gml"><spatialRepresentationInfo><smXML:MD_Georectified>
<numberOfDimensions>2</numberOfDimensions><axisDimensionProperties><smXML:MD_Dimension>
<dimensionName>row</dimensionName><dimensionSize>{rows}</dimensionSize><resolution>
<smXML:Measure><smXML:value>{cell}</smXML:value><smXML:uom_r/></smXML:Measure></resolution>
</smXML:MD_Dimension></axisDimensionProperties><axisDimensionProperties><smXML:MD_Dimension>
<dimensionName>column</dimensionName><dimensionSize>{cols}</dimensionSize><resolution>
<smXML:Measure><smXML:value>{cell}</smXML:value><smXML:uom_r/></smXML:Measure></resolution>
</smXML:MD_Dimension></axisDimensionProperties><cellGeometry>point</cellGeometry><cornerPoints>
<gml:Point><gml:coordinates decimal="." cs="," ts=" ">{x0},{y0} {x1},{y1}</gml:coordinates>
</gml:Point></cornerPoints></smXML:MD_Georectified></spatialRepresentationInfo>
<referenceSystemInfo><smXML:MD_CRS><projection><smXML:RS_Identifier><code>UTM</code>
</smXML:RS_Identifier></projection><ellipsoid><smXML:RS_Identifier><code>WGS84</code>
</smXML:RS_Identifier></ellipsoid><datum><smXML:RS_Identifier><code>{datum}</code>
</smXML:RS_Identifier></datum><projectionParameters><smXML:MD_ProjectionParameters>
<zone>{zone}</zone><longitudeOfCentralMeridian>-69</longitudeOfCentralMeridian>
<falseEasting>500000</falseEasting></smXML:MD_ProjectionParameters></projectionParameters>
</smXML:MD_CRS></referenceSystemInfo></smXML:MD_Metadata>"""


def _bag_1x(path, grid, cell, sw, zone="19", datum="WGS84"):
    import h5py

    rows, cols = grid.shape
    xml = SMXML.format(rows=rows, cols=cols, cell=cell, x0=sw[0], y0=sw[1],
                       x1=sw[0] + (cols - 1) * cell, y1=sw[1] + (rows - 1) * cell, zone=zone,
                       datum=datum)
    with h5py.File(path, "w") as bag:
        root = bag.create_group("BAG_root")
        root.attrs["Bag Version"] = "1.4.0"
        root.create_dataset("elevation", data=np.where(np.isnan(grid), 1e6, grid).astype("f4"))
        root.create_dataset("metadata", data=np.frombuffer(xml.encode(), dtype="S1"))


def test_a_bag_1x_with_smxml_metadata_loads_like_the_same_data_in_bag_2(tmp_path, sh2007):
    sw = (sh2007.georef.origin_easting + 0.25, sh2007.georef.origin_northing + 0.25)
    _bag_1x(tmp_path / "old.bag", sh2007.elevation, 0.5, sw)
    old = load_bag(tmp_path / "old.bag")
    np.testing.assert_array_equal(old.elevation, sh2007.elevation)
    assert old.cell_size == sh2007.cell_size
    assert (old.georef.origin_easting, old.georef.origin_northing) == (
        sh2007.georef.origin_easting, sh2007.georef.origin_northing)
    assert rasterio.crs.CRS.from_user_input(old.georef.crs_wkt).to_epsg() == 32619


def test_a_bag_1x_reference_system_without_a_crs_is_one_clear_error(tmp_path):
    _bag_1x(tmp_path / "odd.bag", np.full((4, 4), -10.0), 1.0, (0.0, 0.0), datum="MLLW")
    with pytest.raises(DataError, match="cannot be mapped to a CRS"):
        load_bag(tmp_path / "odd.bag")


def _s102(path, depth, origin, spacing, epsg=32619):
    """An S-102 file as the standard lays it out (h5py; the fixture needs no s100py)."""
    import h5py

    rows, cols = depth.shape
    with h5py.File(path, "w") as f:
        f.attrs["productSpecification"] = "INT.IHO.S-102.2.2"
        f.attrs["horizontalCRS"] = epsg
        coverage = f.create_group("BathymetryCoverage/BathymetryCoverage.01")
        for key, value in (("gridOriginLongitude", origin[0]), ("gridOriginLatitude", origin[1]),
                           ("gridSpacingLongitudinal", spacing),
                           ("gridSpacingLatitudinal", spacing),
                           ("numPointsLongitudinal", cols), ("numPointsLatitudinal", rows)):
            coverage.attrs[key] = value
        values = np.zeros(depth.shape, dtype=[("depth", "f4"), ("uncertainty", "f4")])
        values["depth"] = np.where(np.isnan(depth), 1e6, depth)
        coverage.create_group("Group_001").create_dataset("values", data=values)


def test_an_s102_surface_loads_with_its_corner_cell_size_and_depths(tmp_path):
    rows, cols = 30, 40
    depth = 10.0 + 0.1 * np.arange(rows)[:, None] + 0.01 * np.arange(cols)[None, :]
    depth[0, 0] = np.nan
    _s102(tmp_path / "102US00_TEST.h5", depth, (361_000.0, 4_769_400.0), 2.0)
    bathy = load_bathymetry(tmp_path / "102US00_TEST.h5")
    assert bathy.cell_size == 2.0 and bathy.shape == (rows, cols)
    assert (bathy.georef.origin_easting, bathy.georef.origin_northing) == (360_999.0, 4_769_399.0)
    np.testing.assert_allclose(bathy.elevation[1:, 1:], -depth[1:, 1:], rtol=1e-6)
    assert np.isnan(bathy.elevation[0, 0])  # the fill value
    assert rasterio.crs.CRS.from_user_input(bathy.georef.crs_wkt).to_epsg() == 32619


def test_an_hdf5_file_that_is_not_s102_is_refused(tmp_path):
    import h5py

    with h5py.File(tmp_path / "other.h5", "w") as f:
        f.create_dataset("x", data=[1, 2])
    with pytest.raises(DataError, match="not S-102"):
        load_bathymetry(tmp_path / "other.h5")


@pytest.mark.parametrize("kind", ["bag1x", "s102"])
def test_survey_without_a_map_completes_on_each_new_format(tmp_path, kind):
    from bathyplan.cli.main import main

    grid = -15.0 - 0.02 * np.arange(120)[:, None] + np.zeros((1, 120))
    if kind == "bag1x":
        path = tmp_path / "old.bag"
        _bag_1x(path, grid, 1.0, (361_000.0, 4_769_400.0))
    else:
        path = tmp_path / "surface.h5"
        _s102(path, -grid, (361_000.0, 4_769_400.0), 1.0)
    assert main(["survey", "--bathymetry", str(path), "--area", "10,110,10,110",
                 "--planner", "lawnmower", "--no-map", "--no-progress", "--budget", "200",
                 "--beams", "16", "--ping-rate", "2", "--out", str(tmp_path / "run")]) == 0
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    config = tomllib.loads((tmp_path / "run" / "config.toml").read_text())["scenario"]
    assert config["grid_crs"] == summary["grid_crs"] == "EPSG:32619"
    assert config["grid_cell_size_m"] == summary["grid_cell_size_m"] == 1.0
