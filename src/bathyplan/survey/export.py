"""Export a run's paths for the field: GeoJSON (QGIS, web maps), a QGroundControl ``.plan``
mission (MAVLink waypoints, as ArduPilot-based survey vehicles load them) and a CSV of latitude,
longitude and heading (``bathyplan export``).

The executed path is the estimated trajectory, what the vehicle's navigation steered along; the
planned paths are rebuilt from each plan's start pose, viewpoint and arrival heading (the
map-based planners record them). Coordinates go from the grid's CRS to WGS84 with PROJ (through
rasterio), so a run on a grid without a CRS cannot be exported.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from bathyplan.errors import DataError
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.outputs import read_plans
from bathyplan.world.vehicle import DubinsPath, Pose

FORMATS = ("geojson", "qgc-plan", "csv")
MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_SUBMARINE = 12


def _to_wgs84(crs_wkt: str, easting: np.ndarray, northing: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    from rasterio.crs import CRS
    from rasterio.warp import transform

    lon, lat = transform(CRS.from_user_input(crs_wkt), CRS.from_epsg(4326), list(easting),
                         list(northing))
    return np.asarray(lon), np.asarray(lat)


def _executed(run: Path, spacing: float) -> np.ndarray:
    """(n, 3) estimated local x, y, yaw along the executed path, about ``spacing`` m apart."""
    path = run / "trajectory_estimated.csv"
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not a readable trajectory ({exc})") from None
    distance, xyz = table[:, 1], table[:, 2:5]
    keep = np.unique(np.searchsorted(distance, np.arange(0.0, distance[-1], spacing)))
    keep = np.union1d(keep, [len(distance) - 1])
    return xyz[keep]


def _planned(plans: list[dict[str, Any]], turning_radius: float, spacing: float
             ) -> list[tuple[dict[str, Any], np.ndarray]]:
    """Each plan that records its viewpoint and heading, with its path sampled (local x, y)."""
    out = []
    for record in plans:
        if "viewpoint" not in record or "heading" not in record or "start" not in record:
            continue
        start = Pose(*map(float, record["start"]))
        goal = Pose(float(record["viewpoint"][0]), float(record["viewpoint"][1]),
                    float(record["heading"]))
        path = DubinsPath([start, goal], turning_radius)
        poses = path.sample(np.arange(0.0, path.length, spacing))
        out.append((record, np.vstack([poses[:, :2], [[goal.x, goal.y]]])))
    return out


def export_run(run: Path, fmt: str, spacing: float = 10.0, out: Path | None = None) -> Path:
    """Write the run's paths in ``fmt`` (one of :data:`FORMATS`); returns the file written.

    Raises:
        DataError: the run folder is incomplete or its grid has no CRS.
    """
    if fmt not in FORMATS:
        raise DataError(f"unknown export format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    if not (spacing > 0 and math.isfinite(spacing)):
        raise DataError(f"--spacing must be positive, got {spacing!r}")
    if not (run / "summary.json").is_file():
        raise DataError(f"{run} is not a finished run folder (no summary.json)")
    scenario, config = load_run_scenario(run)
    georef = scenario.bathymetry.georef
    if not georef.crs_wkt:
        raise DataError(f"{run}: its grid has no CRS, so its paths have no latitude and "
                        f"longitude to export")
    executed = _executed(run, spacing)
    east, north = georef.to_projected(executed[:, 0], executed[:, 1])
    lon, lat = _to_wgs84(georef.crs_wkt, east, north)
    heading = (90.0 - np.degrees(executed[:, 2])) % 360.0  # compass: from north, clockwise
    suffix = {"geojson": ".geojson", "qgc-plan": ".plan", "csv": ".csv"}[fmt]
    out = out or run / f"mission{suffix}"
    if fmt == "csv":
        with out.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["latitude_deg", "longitude_deg", "heading_deg"])
            writer.writerows(zip(np.round(lat, 8), np.round(lon, 8), np.round(heading, 2),
                                 strict=True))
        return out
    if fmt == "geojson":
        features = [_line_feature(lon, lat, {"kind": "executed path",
                                             "source": "estimated trajectory"})]
        for record, xy in _planned(read_plans(run / "plans.jsonl"),
                                   config.vehicle.turning_radius, spacing):
            e, n = georef.to_projected(xy[:, 0], xy[:, 1])
            plon, plat = _to_wgs84(georef.crs_wkt, e, n)
            features.append(_line_feature(plon, plat, {
                "kind": "planned path", "plan": record.get("index"),
                "outcome": record.get("outcome")}))
        out.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
        return out
    out.write_text(json.dumps(_qgc_plan(lat, lon, config.vehicle.depth,
                                        config.vehicle.speed), indent=1))
    return out


def _line_feature(lon: np.ndarray, lat: np.ndarray, properties: dict[str, Any]) -> dict:
    coordinates = [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat, strict=True)]
    return {"type": "Feature", "properties": properties,
            "geometry": {"type": "LineString", "coordinates": coordinates}}


def _qgc_plan(lat: np.ndarray, lon: np.ndarray, depth: float, speed: float) -> dict:
    """A QGroundControl mission: one MAVLink NAV_WAYPOINT per sample, at minus the depth."""
    items = [{
        "type": "SimpleItem", "command": MAV_CMD_NAV_WAYPOINT,
        "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT, "autoContinue": True, "doJumpId": k + 1,
        "params": [0, 0, 0, None, round(float(la), 8), round(float(lo), 8), -depth],
        "Altitude": -depth, "AltitudeMode": 1, "AMSLAltAboveTerrain": None,
    } for k, (la, lo) in enumerate(zip(lat, lon, strict=True))]
    return {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "mission": {"version": 2, "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
                    "vehicleType": MAV_TYPE_SUBMARINE, "cruiseSpeed": speed, "hoverSpeed": speed,
                    "plannedHomePosition": [round(float(lat[0]), 8), round(float(lon[0]), 8),
                                            0],
                    "items": items},
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }
