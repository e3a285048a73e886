"""The run folder: what a survey writes, in formats the field reads.

- ``config.toml``: the resolved configuration (scenario, planner and every parameter);
- ``trajectory_true.csv``, ``trajectory_estimated.csv``: poses over time (local frame and the
  grid's projected coordinates), with the navigation covariance in the estimated file;
- ``beams.npz``: the stored beams (float32, local frame) and the frame's origin;
- ``plans.jsonl``: one line per plan;
- ``summary.json``: distance, duration, beams, coverage, timing and the computing platform;
- ``survey.png``: the ground truth with the path and the swath footprint.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import platform
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

import bathyplan
from bathyplan.config import write_toml
from bathyplan.errors import DataError
from bathyplan.survey.loop import SurveyResult
from bathyplan.survey.mapping import BeamDistance, depth_sigma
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


def _layer_outcomes(plans: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """Per planner layer, how many plans had each outcome (ok, partial, failed, timeout)."""
    counts: dict[str, Counter] = {}
    for plan in plans:
        for layer, outcome in plan.get("layers", {}).items():
            counts.setdefault(layer, Counter())[outcome] += 1
    return {layer: dict(c) for layer, c in counts.items()}


def _optimiser_totals(plans: list[dict[str, Any]]) -> dict[str, int]:
    """The optimisers' own fail-safes (BoTorch's retries), summed over the plans that record
    them (``optimiser`` in plans.jsonl; empty for planners that run no optimiser)."""
    totals: Counter = Counter()
    for plan in plans:
        totals.update(plan.get("optimiser", {}))
    return dict(totals)


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields in Linux's ``/proc/cpuinfo`` (empty elsewhere)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    return fields


def _cache_sizes() -> str:
    """The first processor's caches, e.g. ``L1d 32K, L1i 32K, L2 512K, L3 32768K`` (Linux's
    sysfs; empty elsewhere): BLAS libraries choose their blocking by them."""
    sizes = []
    for index in sorted(Path("/sys/devices/system/cpu/cpu0/cache").glob("index*")):
        try:
            level = (index / "level").read_text().strip()
            kind = (index / "type").read_text().strip()
            size = (index / "size").read_text().strip()
        except OSError:
            continue
        suffix = {"Data": "d", "Instruction": "i"}.get(kind, "")
        sizes.append(f"L{level}{suffix} {size}")
    return ", ".join(sizes)


def numerics_fingerprint() -> str:
    """A digest of what this process's float32 kernels round to (12 hex digits).

    It runs, with the process's torch threads, the kernels the map's training leans on (a
    matrix product, a triangular solve and a Cholesky factor of its shapes, and ``exp``) on
    fixed inputs, and hashes the bits of the results. Two processes with different digests
    round differently, and so the same seed takes other decisions there; equal digests make
    bit-equal runs likely, not certain (other kernels and shapes are not tested). Processor
    names are not enough: two hosts both reported as "AMD EPYC" with AVX2 made different runs
    of one seed (docs/design.md, "Reproducibility"). About 10 ms.
    """
    generator = torch.Generator().manual_seed(0)
    a = torch.rand(250, 1024, generator=generator)
    b = torch.rand(1024, 250, generator=generator)
    gram = a @ b
    factor = torch.linalg.cholesky(gram @ gram.mT + 1e3 * torch.eye(250))
    results = (gram, torch.linalg.solve_triangular(factor, a, upper=False), factor,
               torch.exp(-8.0 * a))
    digest = hashlib.sha256()
    for tensor in results:
        digest.update(tensor.contiguous().numpy().tobytes())
    return digest.hexdigest()[:12]


def computing_platform() -> dict[str, Any]:
    """What the run's numbers depend on besides its settings and seed.

    The map trains in float32, and BLAS picks its kernels by processor (AVX2, AVX-512, ...)
    and its blocking by the caches: the same seed and settings repeat a run bit for bit on one
    machine, but where the rounding differs, it differs from the first training steps on and
    the survey takes other decisions (docs/design.md, "Reproducibility"). The report counts
    runs per platform, by :func:`platform_label`.
    """
    cpu = _cpuinfo()
    return {
        "processor": cpu.get("model name") or platform.processor() or platform.machine()
        or "unknown",
        "cpu_model": " ".join(f"{key} {cpu[key]}" for key in ("cpu family", "model", "stepping")
                              if key in cpu),
        "caches": _cache_sizes(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_threads": torch.get_num_threads(),
        "numerics": numerics_fingerprint(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "os": sys.platform,
        "bathyplan": bathyplan.__version__,
    }


def platform_label(record: dict[str, Any] | None) -> str:
    """One line naming a summary's platform (what decides the rounding and the speed);
    ``unrecorded`` for runs made before summaries held it. Records without a numerics
    fingerprint (before 2026-12-17) show the processor and torch alone; the CPU's family and
    model where recorded, since hosts of one name differ in speed (an AVX2 Zen 3 and an
    AVX-512 Zen 5, both "AMD EPYC", rounded alike and ran a survey 1.8 times apart)."""
    if not record:
        return "unrecorded"
    kind = record.get("cpu_capability", "?")
    if record.get("cpu_model"):
        kind += f"; {record['cpu_model']}"
    label = f"{record.get('processor', 'unknown')} ({kind}), torch {record.get('torch', '?')}"
    if record.get("numerics"):
        label += (f", {record.get('torch_threads', '?')} thread(s), "
                  f"numerics {record['numerics']}")
    return label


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
        "plan_outcomes": dict(Counter(p.get("outcome") for p in result.plans if "outcome" in p)),
        "layer_outcomes": _layer_outcomes(result.plans),
        "optimiser": _optimiser_totals(result.plans),
        "area_ha": round(scenario.area.size_m2 / 10_000, 4),
        "grid_cell_size_m": scenario.bathymetry.cell_size,
        "grid_crs": crs_name(scenario.bathymetry.georef.crs_wkt),
        "wall_time_s": round(result.wall_time, 3),
        "realtime_factor": round(result.wall_time / result.duration, 5) if result.duration else None,
        "wall_times_s": {name: round(t, 3) for name, t in result.wall_times.items()},
        "cpu_time_s": round(result.cpu_time, 3),
        "cpu_realtime_factor": round(result.cpu_time / result.duration, 5)
        if result.duration else None,
        "onboard_realtime_factor": round(
            (result.wall_time - result.wall_times.get("observers", 0.0)) / result.duration, 5)
        if result.duration else None,
        "navigation": navigation_error(result.trajectory),
        "platform": computing_platform(),
    }


CHI2_2D_95 = 5.991
"""95 % quantile of the chi-square distribution with 2 degrees of freedom."""


def navigation_error(trajectory: dict[str, np.ndarray]) -> dict[str, float | None]:
    """The horizontal position error of the estimated track against the true one.

    ``final_m`` and ``max_m``: the error's length at the end and its largest; ``final_nees``:
    e^T P^-1 e at the end, with P the navigation's 2 x 2 position covariance (about 2 on average
    for a consistent filter); ``nees_within_95``: the share of trajectory samples whose NEES is
    under the chi-square 95 % bound (0.95 when consistent). NEES is ``None`` where P is singular
    (navigation ``none``).
    """
    ex = trajectory["est_x"] - trajectory["true_x"]
    ey = trajectory["est_y"] - trajectory["true_y"]
    if len(ex) == 0:
        return {"final_m": None, "max_m": None, "final_nees": None, "nees_within_95": None}
    length = np.hypot(ex, ey)
    pxx, pxy, pyy = trajectory["cov_xx"], trajectory["cov_xy"], trajectory["cov_yy"]
    det = pxx * pyy - pxy**2
    ok = det > 1e-12 * np.maximum(pxx * pyy, 1e-300)
    nees = np.full(len(ex), np.nan)
    nees[ok] = (pyy[ok] * ex[ok] ** 2 - 2 * pxy[ok] * ex[ok] * ey[ok]
                + pxx[ok] * ey[ok] ** 2) / det[ok]
    return {
        "final_m": round(float(length[-1]), 4),
        "max_m": round(float(length.max()), 4),
        "final_nees": round(float(nees[-1]), 4) if ok[-1] else None,
        "nees_within_95": round(float(np.mean(nees[ok] <= CHI2_2D_95)), 4) if ok.any() else None,
    }


def crs_name(wkt: str | None) -> str | None:
    """``EPSG:n`` where the CRS has a code, else its WKT; ``None`` for local metres."""
    if not wkt:
        return None
    from rasterio.crs import CRS
    from rasterio.errors import CRSError

    try:
        code = CRS.from_user_input(wkt).to_epsg()
    except CRSError:
        return wkt
    return f"EPSG:{code}" if code else wkt


def write_run(
    result: SurveyResult,
    scenario: Scenario,
    planner: str,
    resolved_config: dict[str, Any],
    out: Path,
    figure: bool = True,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Write the run folder and return the summary (``extra`` is merged into it)."""
    out.mkdir(parents=True, exist_ok=True)
    write_toml(resolved_config, out / "config.toml")
    write_trajectories(result, scenario, out)
    georef = scenario.bathymetry.georef
    arrays: dict[str, Any] = {**result.beams.as_dict(), "origin_easting": georef.origin_easting,
                              "origin_northing": georef.origin_northing}
    np.savez_compressed(out / "beams.npz", **arrays)
    if not (out / "plans.jsonl").exists():  # the loop may have logged the plans live
        with (out / "plans.jsonl").open("w") as fh:
            for record in result.plans:
                fh.write(json.dumps(record) + "\n")
    info = {**summary(result, scenario, planner), **(extra or {})}
    if figure:
        from bathyplan.survey.figures import survey_figure

        survey_figure(result, scenario, planner, out / "survey.png")
    # Last: a folder with a summary is a complete run.
    (out / "summary.json").write_text(
        json.dumps(finite_or_null(info), indent=2, allow_nan=False) + "\n")
    return info


@dataclass(frozen=True)
class RecordedBeams:
    """A run's beams as the survey fed them to the map (``beams.npz``, ``chunks.csv``).

    Attributes:
        x, y, z: (n,) beam positions, local frame, m (z elevation, positive up).
        omega: (n, 3) uncertain-input covariance entries [xx, xy, yy], m^2.
        chunks: per chunk of pings, (pings flown, beams stored, duration s) at its end.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    omega: np.ndarray
    chunks: list[tuple[int, int, float]]


def read_recorded_beams(run_dir: Path) -> RecordedBeams:
    """The beams of a run and the chunks they came in, to feed a map again as the survey did.

    Raises:
        DataError: ``beams.npz`` or ``chunks.csv`` is missing or unreadable.
    """
    try:
        with np.load(run_dir / "beams.npz") as stored:
            # Read each array once: an NpzFile decompresses a whole array at every access.
            x, y, z = stored["x"], stored["y"], stored["z"]
            omega = np.column_stack([stored["omega_xx"], stored["omega_xy"], stored["omega_yy"]])
        with (run_dir / "chunks.csv").open() as fh:
            chunks = [(int(r["pings_end"]), int(r["beams_end"]), float(r["duration_s"]))
                      for r in csv.DictReader(fh)]
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"{run_dir}: cannot read the recorded beams ({exc})") from None
    return RecordedBeams(x, y, z, omega, chunks)


def read_plans(path: Path) -> list[dict]:
    """A run's plan records (one JSON object per line).

    Raises:
        DataError: the file is missing or a line is not a JSON object.
    """
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"{path}: cannot read the plans ({exc})") from None
    plans = []
    for number, line in enumerate(lines, 1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            record = None
        if not isinstance(record, dict):
            raise DataError(f"{path}, line {number}: not a plan record")
        plans.append(record)
    return plans


def finite_or_null(value: Any) -> Any:
    """``value`` with every NaN or infinite float, however deeply nested, replaced by ``None``
    (JSON has no NaN; ``null`` says "no value" to every reader)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_or_null(v) for v in value]
    if isinstance(value, np.generic):
        return finite_or_null(value.item())
    return value


def map_window(scenario: Scenario, margin: float = 0.0) -> tuple[slice, slice]:
    """Rows and columns of the ground-truth grid covering the area's bounding box plus a margin
    (m), clipped to the grid."""
    bathy = scenario.bathymetry
    c = bathy.cell_size
    x0, y0, x1, y1 = scenario.area.bounds
    ny, nx = bathy.shape
    cols = slice(max(0, int(np.floor((x0 - margin) / c))), min(nx, int(np.ceil((x1 + margin) / c))))
    rows = slice(max(0, int(np.floor((y0 - margin) / c))), min(ny, int(np.ceil((y1 + margin) / c))))
    return rows, cols


def window_extent(scenario: Scenario, rows: slice, cols: slice) -> list[float]:
    """Local-frame [x_min, x_max, y_min, y_max] of a grid window (for ``imshow``)."""
    c = scenario.bathymetry.cell_size
    return [cols.start * c, cols.stop * c, rows.start * c, rows.stop * c]


def predict_window(online_map, scenario: Scenario, beams: BeamDistance | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and depth sigma (:func:`~bathyplan.survey.mapping.depth_sigma`: with the
    slope floor when ``beams`` are given) on the ground-truth cells of the area's bounding box.

    Returns:
        (mean, std), each (rows, cols) with row 0 at the south, NaN outside the area.
    """
    rows, cols = map_window(scenario)
    xs, ys = scenario.bathymetry.cell_centres()
    xx, yy = np.meshgrid(xs[cols], ys[rows])
    mean, std, _ = depth_sigma(online_map, xx, yy, beams)
    outside = ~scenario.area.contains(xx, yy)
    mean[outside] = np.nan
    std[outside] = np.nan
    return mean, std


def write_map_products(online_map, scenario: Scenario, out: Path,
                       beams: BeamDistance | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Write the final map as a two-band GeoTIFF (mean, depth sigma) in the grid's CRS and as
    .npz (``beams``: where the beams are, for the sigma's slope floor)."""
    import rasterio
    from rasterio.transform import from_origin

    mean, std = predict_window(online_map, scenario, beams)
    rows, cols = map_window(scenario)
    bathy = scenario.bathymetry
    c = bathy.cell_size
    west = bathy.georef.origin_easting + cols.start * c
    north = bathy.georef.origin_northing + rows.stop * c
    profile = {
        "driver": "GTiff", "width": mean.shape[1], "height": mean.shape[0], "count": 2,
        "dtype": "float32", "transform": from_origin(west, north, c, c), "nodata": np.nan,
        "compress": "deflate",
    }
    if bathy.georef.crs_wkt:
        profile["crs"] = rasterio.crs.CRS.from_user_input(bathy.georef.crs_wkt)
    with rasterio.open(out / "map.tif", "w", **profile) as ds:
        ds.write(mean[::-1].astype(np.float32), 1)
        ds.write(std[::-1].astype(np.float32), 2)
        ds.set_band_description(1, "posterior mean elevation (m, positive up)")
        ds.set_band_description(2, "posterior sigma of the depth, incl. unresolved structure (m)")
    np.savez_compressed(out / "map.npz", mean=mean.astype(np.float32), std=std.astype(np.float32),
                        x0=cols.start * c, y0=rows.start * c, cell_size=c,
                        origin_easting=bathy.georef.origin_easting,
                        origin_northing=bathy.georef.origin_northing)
    return mean, std
