"""The run folder: what a survey writes, in formats the field reads.

- ``config.toml``: the resolved configuration (scenario, planner and every parameter);
- ``trajectory_true.csv``, ``trajectory_estimated.csv``: poses over time (local frame and the
  grid's projected coordinates), with the navigation covariance in the estimated file;
- ``beams.npz``: the stored beams (float32, local frame) and the frame's origin;
- ``plans.jsonl``: one line per plan;
- ``summary.json``: distance, duration, beams, coverage and timing;
- ``survey.png``: the ground truth with the path and the swath footprint.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from bathyplan.config import write_toml
from bathyplan.survey.loop import SurveyResult
from bathyplan.world.scenarios import Scenario


def write_trajectories(result: SurveyResult, scenario: Scenario, out: Path) -> None:
    """Write the true and estimated trajectories as CSV."""
    traj = result.trajectory
    georef = scenario.bathymetry.georef
    for kind, columns in (("true", ("true_x", "true_y", "true_yaw")),
                          ("estimated", ("est_x", "est_y", "est_yaw"))):
        x, y, yaw = (traj[c] for c in columns)
        easting, northing = georef.to_projected(x, y)
        table = [traj["time"], traj["distance"], x, y, yaw, easting, northing]
        header = "time_s,distance_m,x_m,y_m,yaw_rad,easting_m,northing_m"
        fmt = ["%.2f", "%.3f", "%.4f", "%.4f", "%.6f", "%.3f", "%.3f"]
        if kind == "estimated":
            table += [traj["cov_xx"], traj["cov_xy"], traj["cov_yy"], traj["cov_yawyaw"],
                      traj["beams"]]
            header += ",cov_xx_m2,cov_xy_m2,cov_yy_m2,cov_yaw_rad2,beams"
            fmt += ["%.6e", "%.6e", "%.6e", "%.6e", "%d"]
        np.savetxt(out / f"trajectory_{kind}.csv", np.column_stack(table), delimiter=",",
                   header=header, comments="", fmt=fmt)


def summary(result: SurveyResult, scenario: Scenario, planner: str) -> dict[str, Any]:
    """The run's headline numbers."""
    return {
        "scenario": scenario.name,
        "planner": planner,
        "end_reason": result.end_reason,
        "distance_m": round(result.distance, 3),
        "duration_s": round(result.duration, 3),
        "beams": len(result.beams),
        "coverage": round(result.coverage, 5),
        "plans": len(result.plans),
        "area_ha": round(scenario.area.size_m2 / 10_000, 4),
        "wall_time_s": round(result.wall_time, 3),
        "realtime_factor": round(result.wall_time / result.duration, 5) if result.duration else None,
    }


def write_run(
    result: SurveyResult,
    scenario: Scenario,
    planner: str,
    resolved_config: dict[str, Any],
    out: Path,
    figure: bool = True,
) -> dict[str, Any]:
    """Write the run folder and return the summary."""
    out.mkdir(parents=True, exist_ok=True)
    write_toml(resolved_config, out / "config.toml")
    write_trajectories(result, scenario, out)
    georef = scenario.bathymetry.georef
    np.savez_compressed(out / "beams.npz", **result.beams.as_dict(),
                        origin_easting=georef.origin_easting,
                        origin_northing=georef.origin_northing)
    with (out / "plans.jsonl").open("w") as fh:
        for record in result.plans:
            fh.write(json.dumps(record) + "\n")
    info = summary(result, scenario, planner)
    (out / "summary.json").write_text(json.dumps(info, indent=2) + "\n")
    if figure:
        from bathyplan.survey.figures import survey_figure

        survey_figure(result, scenario, planner, out / "survey.png")
    return info
