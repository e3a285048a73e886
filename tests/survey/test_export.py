import csv
import json

import numpy as np
import pytest
from rasterio.crs import CRS
from rasterio.warp import transform

from bathyplan.cli.main import main
from bathyplan.errors import DataError
from bathyplan.survey.export import export_run

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "100", "--stride", "8", "--no-figure"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "run"
    assert main(["survey", "--scenario", "sh2007-5ha", "--planner", "myopic", "--budget", "150",
                 *FAST, "--out", str(out)]) == 0
    return out


def _start_in_utm(run):
    first = np.loadtxt(run / "trajectory_estimated.csv", delimiter=",", skiprows=1, ndmin=2)[0]
    return first[5], first[6]  # easting, northing of the start


def test_geojson_holds_the_executed_and_planned_paths_and_round_trips_a_known_point(run):
    data = json.loads(export_run(run, "geojson").read_text())
    assert data["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in data["features"]]
    assert kinds[0] == "executed path" and "planned path" in kinds
    for feature in data["features"]:  # the GeoJSON (RFC 7946) structure of a LineString
        assert feature["type"] == "Feature" and feature["geometry"]["type"] == "LineString"
        coords = np.asarray(feature["geometry"]["coordinates"])
        assert coords.shape[1] == 2 and len(coords) >= 2
        assert np.all(np.abs(coords[:, 0]) <= 180) and np.all(np.abs(coords[:, 1]) <= 90)
    lon, lat = data["features"][0]["geometry"]["coordinates"][0]
    east, north = transform(CRS.from_epsg(4326), CRS.from_epsg(32619), [lon], [lat])
    assert (east[0], north[0]) == pytest.approx(_start_in_utm(run), abs=0.01)
    assert 43.0 < lat < 43.1 and -70.8 < lon < -70.6  # Portsmouth Harbor


def test_the_qgc_plan_has_the_fields_qgroundcontrol_reads(run):
    plan = json.loads(export_run(run, "qgc-plan", spacing=20.0).read_text())
    assert plan["fileType"] == "Plan" and plan["mission"]["version"] == 2
    items = plan["mission"]["items"]
    assert len(items) >= 150 / 20
    for k, item in enumerate(items):
        assert item["type"] == "SimpleItem" and item["command"] == 16 and item["frame"] == 3
        assert item["doJumpId"] == k + 1 and len(item["params"]) == 7
    assert plan["mission"]["plannedHomePosition"][:2] == pytest.approx(items[0]["params"][4:6])


def test_the_csv_holds_latitude_longitude_and_compass_heading(run):
    rows = list(csv.DictReader(export_run(run, "csv").open()))
    assert set(rows[0]) == {"latitude_deg", "longitude_deg", "heading_deg"}
    assert float(rows[0]["heading_deg"]) == pytest.approx(0.0, abs=0.01)  # it starts north


def test_a_run_on_a_grid_without_a_crs_cannot_be_exported(tmp_path):
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "100", "--no-map", *FAST,
                 "--out", str(out)]) == 0
    with pytest.raises(DataError, match="no CRS"):
        export_run(out, "geojson")
