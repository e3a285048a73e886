"""``bathyplan report DIR``: figures and tables of a campaign, recomputed from its run folders.

- Figure 3 of the paper per scenario: mean, best and worst RMSE against distance per planner
  (best and worst by final RMSE), with the lawn-mower's final level marked.
- Figure 4: the map posterior and path at a third, two thirds and all of the lawn-mower's length,
  the non-myopic planner (or the first other planner) against the lawn-mower, from the saved map
  checkpoints of seed 0.
- Table II: each planner component's time (mean ± std over all plans) and t_r.
- A summary per scenario and planner (docs/design.md, "Evaluation"): distance to finish, the first d with
  RMSE(d) <= RMSE_LM(final) + 0.01 RMSE(0), and the saving 1 - d_finish / d_LM; the residual
  error gap (final RMSE minus the lawn-mower's) as a share of RMSE(0); final coverage; and the
  share of plans per outcome; the median planning iteration t_r and the median wall over simulated
  time, whole and onboard. Written to ``report.md`` and ``summary.csv``.
- Intervals over seeds per informative planner: the 95 % interval of its mean saving and of
  its final RMSE minus the lawn-mower's of the same seed (:func:`seed_spread`), also given
  beside those two targets.
- Calibration per scenario and planner: the worst run's least share of cells within 2 sigma
  over its checkpoints (as its ``metrics.csv`` scored it), how many runs have a checkpoint under
  90 %, and the highest RMSE(d) / RMSE(0).
- How far the saving could go: per planner, the coverage at which its runs reached the level,
  the seabed's sweep bound at that coverage (the least distance any path needs to sweep that
  share: ``sweep_bound_m`` in each run's summary, or for runs made before it was recorded,
  recomputed once from the run's scenario and kept as ``sweep_bound.json``), the runs' swath
  use (that least distance over their own) and the saving ceiling it implies.
- Where the final error is: per planner, the final map's cells, share of squared error and RMSE
  in bands of distance to the nearest beam (``final_error_by_beam_distance`` in each run's
  summary; for runs made before it was recorded, recomputed once from ``map_final.pt`` and
  ``beams.npz`` and kept in the run folder as ``final_error_by_beam_distance.json``).
- Where the error is as the survey goes: per planner, at half the lawn-mower's length and where
  each run first reaches the level, the coverage, the RMSE over swept seabed and the gaps'
  share of the squared error (``rmse_swept_m`` and ``gap_error_share`` in ``metrics.csv``;
  left out for runs made before they were recorded): whether what keeps a map above the level
  is the map's error on the seabed it has seen or the seabed it has not.
- The seabed's fine relief: the RMS of its relief finer than 2, 5 and 10 m over the area,
  about the error of a map that smooths the seabed at that scale (recomputed from the first
  run's scenario).
"""

from __future__ import annotations

import csv
import itertools
import json
import sys
import tomllib
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from scipy import stats

from bathyplan.errors import DataError
from bathyplan.experiments.archive import figure4_moments, nearest_checkpoints
from bathyplan.registry import make_map
from bathyplan.survey.coverage import SWEEP_BOUND_SHARES
from bathyplan.survey.mapping import BEAM_DISTANCE_BANDS_M, SWEPT_M, read_metrics
from bathyplan.survey.outputs import platform_label, read_plans
from bathyplan.world.bathymetry import fine_relief_rms
from bathyplan.world.scenarios import seabed_per_seed

TIMING = (("optimise_q_s", "optimise q candidates"), ("condition_q_s", "condition q maps"),
          ("heading_s", "optimise heading"), ("total_s", "whole iteration t_r"))


def load_runs(root: Path, derived: bool = True) -> dict[tuple[str, str], list[dict]]:
    """Finished runs grouped by (scenario, planner): metrics, summary and plans of each, and
    with ``derived`` their error bands and sweep bounds (recomputed and kept in a run's folder
    where its summary lacks them; without ``derived`` both are None and nothing is written)."""
    runs: dict[tuple[str, str], list[dict]] = {}
    bounds: dict[str, list[float] | None] = {}
    for summary_path in sorted(root.glob("*/*/seed*/summary.json")):
        folder = summary_path.parent
        if not (folder / "metrics.csv").is_file():
            continue
        scenario, planner = folder.parent.parent.name, folder.parent.name
        summary = _read_json(summary_path)
        runs.setdefault((scenario, planner), []).append({
            "seed": folder.name, "folder": folder,
            "metrics": read_metrics(folder / "metrics.csv"),
            "summary": summary, "plans": read_plans(folder / "plans.jsonl"),
            "error_bands": error_bands(folder, summary) if derived else None,
            "sweep_bound": sweep_bound_of(folder, summary, bounds) if derived else None})
    if not runs:
        raise DataError(f"{root} holds no finished runs with metrics")
    return runs


ERROR_BANDS_FILE = "final_error_by_beam_distance.json"
"""Where the report keeps the error bands it recomputed for a run whose summary lacks them."""


def error_bands(folder: Path, summary: dict) -> list[dict] | None:
    """The run's final error by distance to the beams (see the module docstring); ``None`` for a
    run without a final map (``--no-map``)."""
    if "final_error_by_beam_distance" in summary:
        return summary["final_error_by_beam_distance"]
    cached = folder / ERROR_BANDS_FILE
    if cached.is_file():
        try:
            return json.loads(cached.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            pass  # recomputed below
    if not (folder / "map_final.pt").is_file():
        return None
    from bathyplan.survey.evaluate import final_error_by_beam_distance

    try:
        bands = final_error_by_beam_distance(folder)
    except DataError as exc:  # left out of the table, whose "runs" column then says so
        print(f"bathyplan: {folder}: no final error by beam distance ({exc})", file=sys.stderr)
        return None
    cached.write_text(json.dumps(bands, indent=1) + "\n")
    return bands


SWEEP_BOUND_FILE = "sweep_bound.json"
"""Where the report keeps the sweep bound it recomputed for a run whose summary lacks it."""


def _valid_bound(value: object) -> list[float] | None:
    """``value`` if it is a sweep bound (a number per share of ``SWEEP_BOUND_SHARES``)."""
    if (isinstance(value, list) and len(value) == len(SWEEP_BOUND_SHARES)
            and all(isinstance(v, int | float) for v in value)):
        return [float(v) for v in value]
    return None


def sweep_bound_of(folder: Path, summary: dict, known: dict[str, list[float] | None]
                   ) -> list[float] | None:
    """The least distance that sweeps each share of the run's area
    (:func:`~bathyplan.survey.coverage.sweep_bound` at
    :data:`~bathyplan.survey.coverage.SWEEP_BOUND_SHARES`): ``sweep_bound_m`` in the summary,
    or for runs made before it was recorded, recomputed from the run's scenario and kept in the
    run folder as ``sweep_bound.json``. ``known`` caches it by the run's scenario and sonar
    settings. ``None`` where the scenario cannot be rebuilt."""
    if "sweep_bound_m" in summary:
        return _valid_bound(summary["sweep_bound_m"])
    cached = folder / SWEEP_BOUND_FILE
    if cached.is_file():
        try:
            bound = _valid_bound(json.loads(cached.read_text()))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            bound = None
        if bound is not None:
            return bound
    try:
        data = tomllib.loads((folder / "config.toml").read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    # The bound depends on the seabed, the area and the swath, not on the planner or the seed.
    key = json.dumps([data.get(k) for k in ("scenario", "vehicle", "sonar")], sort_keys=True)
    if key not in known:
        from bathyplan.survey.evaluate import load_run_scenario
        from bathyplan.survey.runner import scenario_sweep_bound

        try:
            known[key] = scenario_sweep_bound(*load_run_scenario(folder))
        except DataError as exc:
            print(f"bathyplan: {folder}: no sweep bound ({exc})", file=sys.stderr)
            known[key] = None
    if known[key] is not None:
        cached.write_text(json.dumps(known[key]) + "\n")
    return known[key]


def error_band_table(runs: dict[tuple[str, str], list[dict]], scenario: str) -> list[str]:
    """Markdown rows: per planner, each distance band's mean share of the cells and of the
    squared error, and its RMSE over the runs (root mean square of the runs' RMSEs)."""
    edges = list(itertools.pairwise(BEAM_DISTANCE_BANDS_M))
    names = [f"{lo:g}–{hi:g} m" if np.isfinite(hi) else f"≥ {lo:g} m" for lo, hi in edges]
    lines = []
    for (name, planner), group in sorted(runs.items()):
        bands = [r["error_bands"] for r in group if r["error_bands"]]
        if name != scenario or not bands:
            continue
        cells = []
        for lo, _ in edges:
            found = [next((b for b in run if b["from_m"] == lo), None) for run in bands]
            held = [b for b in found if b is not None]
            share = np.mean([b["cells_share"] if b else 0.0 for b in found])
            error = np.mean([b["squared_error_share"] if b else 0.0 for b in found])
            rmse = np.sqrt(np.mean([b["rmse_m"] ** 2 for b in held])) if held else np.nan
            cells.append(f"{100 * share:.1f} % / {100 * error:.0f} % / {_number(rmse, 3)}"
                         if held else "—")
        lines.append(f"| {planner} | {len(bands)} | " + " | ".join(cells) + " |")
    if not lines:
        return []
    return ["Where the final error is, by distance to the nearest beam (cells / share of the "
            "squared error / RMSE in m):", "",
            "| planner | runs | " + " | ".join(names) + " |",
            "| --- | --- | " + " | ".join("---" for _ in names) + " |", *lines, ""]


def _split_at(run: dict, index: int) -> tuple[float, float, float, float]:
    """(coverage, RMSE, RMSE over swept seabed, gaps' share of the squared error) at a
    checkpoint of the run."""
    m = run["metrics"]
    return (float(m["coverage"][index]), float(m["rmse_m"][index]),
            float(m["rmse_swept_m"][index]), float(m["gap_error_share"][index]))


def _split_cells(mean: np.ndarray) -> list[str]:
    """The four cells of a mean :func:`_split_at`: coverage, RMSE, swept RMSE, gaps' share."""
    coverage, rmse, swept, gaps = (float(v) for v in mean)
    return [f"{100 * coverage:.1f} %", _number(rmse, 3), _number(swept, 3),
            f"{100 * gaps:.0f} %"]


def error_split_table(runs: dict[tuple[str, str], list[dict]], scenario: str) -> list[str]:
    """Markdown rows: per planner, the error split (:func:`_split_at`, means over the runs) at
    half the lawn-mower's length and at each run's first checkpoint at the level. Runs whose
    ``metrics.csv`` predates the split are left out; nothing without a lawn-mower."""
    lawnmower = runs.get((scenario, "lawnmower"))
    if not lawnmower:
        return []
    level, length = lawnmower_levels(lawnmower, seabed_per_seed(scenario))
    lines = []
    for (name, planner), group in sorted(runs.items()):
        split = [r for r in group if "rmse_swept_m" in r["metrics"]]
        if name != scenario or not split:
            continue
        half, reached = [], []
        for run in split:
            distance = run["metrics"]["distance_m"]
            half.append(_split_at(run, int(np.argmin(np.abs(
                distance - 0.5 * value_for_run(length, run))))))
            k = first_at_level(run["metrics"], value_for_run(level, run))
            if k is not None:
                reached.append((float(distance[k]), *_split_at(run, k)))
        at_half = _split_cells(np.nanmean(np.array(half), axis=0))
        at_level = (["never"] + ["—"] * 4 if not reached else
                    [_number(float(np.mean([r[0] for r in reached])), 0),
                     *_split_cells(np.nanmean(np.array(reached), axis=0)[1:])])
        lines.append(f"| {planner} | {len(split)} | " + " | ".join(at_half) + " | "
                     f"{len(reached)} | " + " | ".join(at_level) + " |")
    if not lines:
        return []
    return [f"Where the error is as the survey goes, at half the lawn-mower's length and where "
            f"each run first reaches the level: coverage, RMSE (m), RMSE over swept seabed "
            f"(cells within {SWEPT_M:g} m of a beam, m) and the gaps' share of the squared "
            "error, means over the runs. A map held above the level by its swept seabed needs "
            "a better map, one held by its gaps a better path:", "",
            "| planner | runs | half way: coverage | RMSE | on swept seabed | gaps' share | "
            "runs at the level | distance (m) | coverage | RMSE | on swept seabed | "
            "gaps' share |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
            *lines, ""]


def fine_relief_lines(runs: dict[tuple[str, str], list[dict]], scenario: str) -> list[str]:
    """Markdown: the scenario's seabed relief finer than :data:`FINE_RELIEF_SCALES_M`, over its
    area (:func:`~bathyplan.world.bathymetry.fine_relief_rms`), beside the lawn-mower's final
    RMSE; on a procedural scenario the mean over the seeds' seabeds (one per seed). Nothing
    (and a line on stderr) when a run's bathymetry cannot be read."""
    from bathyplan.survey.evaluate import load_run_scenario

    group = next(g for (name, _), g in sorted(runs.items()) if name == scenario)
    folders = [group[0]["folder"]]
    if seabed_per_seed(scenario):
        first_of_seed: dict[str, Path] = {}
        for _, g in sorted(runs.items()):
            for run in g:
                first_of_seed.setdefault(run["seed"], run["folder"])
        folders = [first_of_seed[seed] for seed in sorted(first_of_seed)]
    reliefs = []
    for folder in folders:
        try:
            world, _ = load_run_scenario(folder)
        except DataError as exc:
            print(f"bathyplan: {scenario}: no fine relief ({exc})", file=sys.stderr)
            return []
        reliefs.append(fine_relief_rms(world.bathymetry, world.area.cell_mask(world.bathymetry)))
    relief = {scale: float(np.mean([r[scale] for r in reliefs])) for scale in reliefs[0]}
    over = (f"; the mean over the {len(reliefs)} seeds' seabeds" if len(reliefs) > 1 else "")
    lawnmower = runs.get((scenario, "lawnmower"))
    beside = (f"; the lawn-mower's mean final RMSE here is "
              f"{np.mean([r['summary']['rmse_final_m'] for r in lawnmower]):.3f} m"
              if lawnmower else "")
    return [f"Seabed relief finer than {' / '.join(f'{s:g}' for s in relief)} m (the depth "
            f"minus its Gaussian smoothing of that standard deviation, RMS over the area"
            f"{over}): {' / '.join(f'{v:.3f}' for v in relief.values())} m{beside}. That is "
            "about the error of a map that smooths the seabed at that scale, on any path.", ""]


def _read_json(path: Path) -> dict:
    try:
        value = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not a readable summary ({exc})") from None
    if not isinstance(value, dict) or not isinstance(value.get("distance_m"), int | float):
        raise DataError(f"{path}: not a bathyplan run summary")
    return value


def first_at_level(metrics: dict[str, np.ndarray], threshold: float) -> int | None:
    """Index of the first checkpoint with RMSE <= threshold (None if never)."""
    hit = np.nonzero(metrics["rmse_m"] <= threshold)[0]
    return int(hit[0]) if hit.size else None


def distance_to_finish(metrics: dict[str, np.ndarray], threshold: float) -> float:
    """First distance with RMSE <= threshold (NaN if never)."""
    k = first_at_level(metrics, threshold)
    return float(metrics["distance_m"][k]) if k is not None else float("nan")


FINISH_MARGIN = 0.01
"""Distance to finish: RMSE within the lawn-mower's final level + this share of RMSE(0)."""

# The project's targets (docs/design.md, "Evaluation"), checked by :func:`targets_table`.
SAVING_TARGET = 0.5
"""Mean distance saving of the non-myopic planner against the lawn-mower."""
MYOPIC_REACH_TARGET = 0.8
"""Share of seeds on which the myopic planner reaches the lawn-mower's level."""
SWEEP_TARGET_M2_PER_M = 2.0
"""Least new seabed per metre over any 200 m of an informative run before 90 % coverage."""
T_R_TARGET_S = 1.0
"""Median planning iteration of the non-myopic planner (depth 2, q = 3)."""
REALTIME_TARGET = 0.1
"""Median wall over simulated time of a non-myopic survey, whole."""
RMSE_RATIO_TARGET = 1.1
"""RMSE(d) / RMSE(0) that no checkpoint of any run may exceed."""


def _number(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if np.isfinite(value) else "—"


def sweep_rates(metrics: dict[str, np.ndarray], area_m2: float, window: float = 200.0,
                until: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
    """New seabed per metre (m^2/m) over each ``window`` m of path that ends before ``until``
    coverage, from the checkpoints' coverage.

    Returns:
        (k,) distances where the windows start, m, and (k,) their rates.
    """
    d, cov = metrics["distance_m"], metrics["coverage"]
    starts, rates = [], []
    for k, start in enumerate(d):
        end = np.searchsorted(d, start + window - 1e-6)
        if end >= len(d) or cov[end] >= until:
            continue
        starts.append(start)
        rates.append((cov[end] - cov[k]) * area_m2 / (d[end] - start))
    return np.asarray(starts, dtype=float), np.asarray(rates, dtype=float)


def least_sweep_rate(metrics: dict[str, np.ndarray], area_m2: float, window: float = 200.0,
                     until: float = 0.9) -> float:
    """Least new seabed per metre (m^2/m) over any ``window`` m of path before ``until`` coverage.

    From the checkpoints' coverage; NaN when the run never spans a whole window before it.
    """
    rates = sweep_rates(metrics, area_m2, window, until)[1]
    return float(rates.min()) if rates.size else float("nan")


def slow_only_after_level(metrics: dict[str, np.ndarray], area_m2: float,
                          threshold: float) -> bool:
    """Whether a run's every 200 m under :data:`SWEEP_TARGET_M2_PER_M` before 90 % coverage
    starts after its map first reached ``threshold`` (the lawn-mower's level): the slow
    stretches then come when what is left to sweep no longer decides the comparison. False
    for a run without such a stretch."""
    starts, rates = sweep_rates(metrics, area_m2)
    slow = starts[rates < SWEEP_TARGET_M2_PER_M]
    reached = distance_to_finish(metrics, threshold)
    return bool(slow.size) and bool(np.isfinite(reached)) and bool(slow.min() >= reached)


def lawnmower_level(lawnmower: list[dict]) -> float:
    """The level a planner must reach: the lawn-mower runs' mean final RMSE plus
    :data:`FINISH_MARGIN` of their mean RMSE(0)."""
    final = float(np.mean([r["metrics"]["rmse_m"][-1] for r in lawnmower]))
    rmse0 = float(np.mean([r["metrics"]["rmse_m"][0] for r in lawnmower]))
    return final + FINISH_MARGIN * rmse0


PerRun = float | Mapping[str, float]
"""A level or a length for every run alike, or each seed's own (keyed by the run's seed)."""


def value_for_run(value: PerRun, run: dict) -> float:
    """``value`` for this run: itself, or its seed's (NaN for a seed without one)."""
    if isinstance(value, Mapping):
        return float(value.get(run["seed"], float("nan")))
    return float(value)


def lawnmower_levels(lawnmower: list[dict], per_seed: bool) -> tuple[PerRun, PerRun]:
    """The level and the length the runs of a scenario are measured against.

    On a seabed every seed shares (a real one), the lawn-mower runs' mean level
    (:func:`lawnmower_level`) and mean length; where each seed draws its own seabed (a
    procedural scenario), each seed's own lawn-mower's (the same formula on that one run), so a
    run is compared with the lawn-mower of its own seabed. Returns (level, length)."""
    if not per_seed:
        return (lawnmower_level(lawnmower),
                float(np.mean([r["summary"]["distance_m"] for r in lawnmower])))
    return ({r["seed"]: lawnmower_level([r]) for r in lawnmower},
            {r["seed"]: float(r["summary"]["distance_m"]) for r in lawnmower})


def plan_times(plans: list[dict], key: str = "total_s") -> list[float]:
    """``timing[key]`` of the plans that timed it and planned: less the initial plan, the
    perimeter opening and the endgame plans that ran neither the tree nor the UCB optimum (the
    tour's own trigger skips both; t_r is the time of the planner's optimisation, and counting
    those plans would lower its median by the share of the survey the tour flies)."""
    return [p["timing"][key] for p in plans
            if p.get("outcome") not in ("initial", "opening") and key in p.get("timing", {})
            and not _skipped_optimisation(p)]


def _skipped_optimisation(plan: dict) -> bool:
    """An endgame plan flown without the tree or the UCB optimum."""
    layers = plan.get("layers", {})
    return plan.get("outcome") == "endgame" and "tree" not in layers and "myopic" not in layers


def _plan_diagnostics(group: list[dict]) -> dict[str, float]:
    """Median path length over straight-line distance, new seabed swept per metre, and the
    least sweep rate over 200 m before 90 % coverage (worst run)."""
    ratios = [p["length_ratio"] for r in group for p in r["plans"] if "length_ratio" in p]
    swept = [p["swept_m2_per_m"] for r in group for p in r["plans"]
             if p.get("flown_m", 0) > 0 and "swept_m2_per_m" in p]
    least = [least_sweep_rate(r["metrics"], r["summary"]["area_ha"] * 1e4) for r in group]
    least = [v for v in least if np.isfinite(v)]
    under = sum(v < SWEEP_TARGET_M2_PER_M for v in least)
    return {"median_length_ratio": float(np.median(ratios)) if ratios else float("nan"),
            "median_swept_m2_per_m": float(np.median(swept)) if swept else float("nan"),
            "least_sweep_m2_per_m": float(min(least)) if least else float("nan"),
            "runs_under_sweep_target": under}


def _training_step_s(summary: dict) -> float:
    """Wall time of one map training step in a run (0 when not recorded)."""
    steps = summary.get("train_steps") or 0
    training = summary.get("wall_times_s", {}).get("training", 0.0)
    return training / steps if steps and training > 0 else 0.0


def _speed(group: list[dict]) -> dict[str, float]:
    """Median planning iteration t_r over the plans that timed one (in seconds, and in the
    same run's map training steps: the host slows both alike), and the median over runs of
    wall over simulated time, whole and onboard (less the metrics and logs; NaN for runs
    recorded before it was)."""
    t_r = [t for r in group for t in plan_times(r["plans"])]
    cpu = [t for r in group for t in plan_times(r["plans"], "total_cpu_s")]
    in_steps = [t / step for r in group if (step := _training_step_s(r["summary"])) > 0
                for t in plan_times(r["plans"])]
    whole = [r["summary"].get("realtime_factor") for r in group]
    onboard = [r["summary"].get("onboard_realtime_factor") for r in group]
    whole_cpu = [r["summary"].get("cpu_realtime_factor") for r in group]

    def median(values: list) -> float:
        kept = [float(v) for v in values if isinstance(v, int | float)]
        return float(np.median(kept)) if kept and len(kept) == len(values) else float("nan")

    return {"median_t_r_s": median(t_r) if t_r else float("nan"),
            "median_t_r_cpu_s": float(np.median(cpu)) if cpu else float("nan"),
            "median_t_r_steps": float(np.median(in_steps)) if in_steps else float("nan"),
            "runs_with_cpu_times": sum(
                any("total_cpu_s" in p.get("timing", {}) for p in r["plans"]) for r in group),
            "median_realtime_factor": median(whole),
            "median_onboard_realtime_factor": median(onboard),
            "median_cpu_realtime_factor": median(whole_cpu)}


def _optimiser(group: list[dict]) -> dict[str, float]:
    """BoTorch's own fail-safes over the group's plans: the share of acquisition optimisations
    it ran again from new initial conditions, the share that failed again, and the failed
    fitting attempts of the heading GP per plan. NaN when no plan recorded them (runs made
    before they were, and planners without an optimiser)."""
    logs = [p["optimiser"] for r in group for p in r["plans"] if "optimiser" in p]
    calls = sum(log["acquisitions"] for log in logs)
    if not calls:
        return {"acquisitions_retried": float("nan"), "acquisitions_failed_twice": float("nan"),
                "fit_retries_per_plan": float("nan"),
                "evaluations_per_acquisition": float("nan")}
    counted = [log for log in logs if "evaluations" in log]  # recorded since 2026-12-17
    counted_calls = sum(log["acquisitions"] for log in counted)
    return {"acquisitions_retried": sum(log["retried"] for log in logs) / calls,
            "acquisitions_failed_twice": sum(log["failed_twice"] for log in logs) / calls,
            "fit_retries_per_plan": sum(log["fit_retries"] for log in logs) / len(logs),
            "evaluations_per_acquisition": (sum(log["evaluations"] for log in counted)
                                            / counted_calls if counted_calls else float("nan"))}


CALIBRATION_TARGET = 0.9
"""The share of cells within 2 sigma a calibrated map keeps at every checkpoint (docs/design.md,
"Map")."""


def _calibration(group: list[dict]) -> dict[str, float]:
    """The worst run's least share of cells within 2 sigma over its checkpoints, how many runs
    have a checkpoint under :data:`CALIBRATION_TARGET`, and the highest RMSE(d) / RMSE(0)."""
    least = [float(np.min(r["metrics"]["within_2sigma"])) for r in group
             if "within_2sigma" in r["metrics"] and len(r["metrics"]["within_2sigma"])]
    ratio = [float(np.max(r["metrics"]["rmse_m"] / r["metrics"]["rmse_m"][0])) for r in group]
    return {"least_within_2sigma": min(least) if least else float("nan"),
            "runs_under_calibration_target": sum(v < CALIBRATION_TARGET for v in least),
            "max_rmse_ratio": max(ratio)}


NO_REACH = dict.fromkeys(("coverage_at_level", "least_distance_to_level_m",
                          "swath_use_to_level", "saving_ceiling"), float("nan"))
""":func:`reach_efficiency` of a group none of whose runs reach the level."""


def reach_efficiency(group: list[dict], threshold: PerRun, lm_length: PerRun
                     ) -> dict[str, float]:
    """How the runs that reach the level got there, against the seabed's sweep bound.

    Over those runs: the mean coverage at the first checkpoint at the level; the mean least
    distance that sweeps that share of the area (the sweep bound, interpolated between
    :data:`~bathyplan.survey.coverage.SWEEP_BOUND_SHARES`); the swath use, the mean of that
    least distance over the distance the run took; and the saving ceiling, 1 - that least
    distance / the lawn-mower's length: the most any path could save if the map needed the
    same coverage to reach the level. NaN without reaching runs (or without their bounds).
    ``threshold`` and ``lm_length``: see :data:`PerRun`."""
    coverage, least, use, ceiling = [], [], [], []
    for run in group:
        metrics = run["metrics"]
        k = first_at_level(metrics, value_for_run(threshold, run))
        if k is None:
            continue
        share = float(metrics["coverage"][k])
        coverage.append(share)
        if run["sweep_bound"] is not None:
            bound = float(np.interp(share, SWEEP_BOUND_SHARES, run["sweep_bound"]))
            least.append(bound)
            ceiling.append(1.0 - bound / value_for_run(lm_length, run))
            distance = float(metrics["distance_m"][k])
            use.append(bound / distance if distance > 0 else float("nan"))
    if not coverage:
        return dict(NO_REACH)
    return {"coverage_at_level": float(np.mean(coverage)),
            "least_distance_to_level_m": float(np.mean(least)) if least else float("nan"),
            "swath_use_to_level": float(np.nanmean(use)) if use else float("nan"),
            "saving_ceiling": float(np.mean(ceiling)) if ceiling else float("nan")}


CONFIDENCE = 0.95
"""Confidence level of the intervals over seeds."""
BOOTSTRAP_RESAMPLES = 9_999
BOOTSTRAP_SEED = 0
"""The bootstrap's own seed: a report recomputed from the same runs gives the same intervals."""
NO_SPREAD = dict.fromkeys(("saving_ci_low", "saving_ci_high", "final_rmse_diff_m",
                           "final_rmse_diff_ci_low", "final_rmse_diff_ci_high"), float("nan"))
""":func:`seed_spread` where there is nothing to compare."""


def mean_interval(values: list[float] | np.ndarray) -> tuple[float, float]:
    """The :data:`CONFIDENCE` interval of the mean of ``values`` (one per seed): SciPy's BCa
    bootstrap, seeded by :data:`BOOTSTRAP_SEED`. (NaN, NaN) for fewer than three values, whose
    spread says nothing; the value itself twice where all values are equal.

    Seeds are the unit of replication: each is one draw of the navigation noise, the map's
    minibatches and the planner's restarts, so the interval is what another ten seeds might
    give, on this host's rounding (docs/design.md, "Reproducibility")."""
    data = np.asarray(values, dtype=np.float64)
    data = data[np.isfinite(data)]
    if len(data) < 3:
        return float("nan"), float("nan")
    if np.ptp(data) == 0.0:
        return float(data[0]), float(data[0])
    result = stats.bootstrap((data,), np.mean, confidence_level=CONFIDENCE,
                             n_resamples=BOOTSTRAP_RESAMPLES, method="BCa",
                             rng=np.random.default_rng(BOOTSTRAP_SEED))
    low, high = result.confidence_interval
    return float(low), float(high)


def seed_spread(group: list[dict], lawnmower: list[dict], threshold: PerRun,
                lm_length: PerRun) -> dict[str, float]:
    """How far the group's means could move with other seeds.

    - The saving (1 - d_finish / ``lm_length``) over the runs that reach ``threshold``: the
      interval of its mean.
    - The final RMSE minus the lawn-mower's of the same seed (paired: a seed gives every
      planner the same random streams, the map's initial inducing points among them): the
      mean difference and its interval, how many seeds pair and on how many the planner's map
      ends better.
    """
    savings = [1.0 - d / value_for_run(lm_length, r) for r in group
               if np.isfinite(d := distance_to_finish(r["metrics"], value_for_run(threshold, r)))]
    low, high = mean_interval(savings)
    final_lm = {r["seed"]: float(r["metrics"]["rmse_m"][-1]) for r in lawnmower}
    diffs = [float(r["metrics"]["rmse_m"][-1]) - final_lm[r["seed"]] for r in group
             if r["seed"] in final_lm]
    diff_low, diff_high = mean_interval(diffs)
    return {"saving_ci_low": low, "saving_ci_high": high,
            "final_rmse_diff_m": float(np.mean(diffs)) if diffs else float("nan"),
            "final_rmse_diff_ci_low": diff_low, "final_rmse_diff_ci_high": diff_high,
            "paired_seeds": len(diffs), "seeds_better_than_lawnmower": sum(d < 0 for d in diffs)}


def interval_text(low: float, high: float, digits: int, signed: bool = False) -> str:
    """'[low, high]' with ``digits`` decimals (a sign on each with ``signed``); '—' without an
    interval."""
    if not (np.isfinite(low) and np.isfinite(high)):
        return "—"
    style = f"{'+' if signed else ''}.{digits}f"
    return f"[{low:{style}}, {high:{style}}]"


def summarise(runs: dict[tuple[str, str], list[dict]]) -> list[dict]:
    """One row per (scenario, planner), means over seeds."""
    rows = []
    for (scenario, planner), group in sorted(runs.items()):
        lawnmower = runs.get((scenario, "lawnmower"))
        rmse0 = float(np.mean([r["metrics"]["rmse_m"][0] for r in group]))
        finish = saving = gap = float("nan")
        efficiency = dict(NO_REACH)
        spread: dict[str, float] = {**NO_SPREAD, "paired_seeds": 0,
                                    "seeds_better_than_lawnmower": 0}
        threshold: PerRun = float("nan")
        finishes: list[float] = []
        if lawnmower:
            lm_final = float(np.mean([r["metrics"]["rmse_m"][-1] for r in lawnmower]))
            lm_rmse0 = float(np.mean([r["metrics"]["rmse_m"][0] for r in lawnmower]))
            threshold, lm_length = lawnmower_levels(lawnmower, seabed_per_seed(scenario))
            finishes = [distance_to_finish(r["metrics"], value_for_run(threshold, r)) for r in group]
            finish = float(np.nanmean(finishes)) if np.isfinite(finishes).any() else float("nan")
            savings = [1.0 - d / value_for_run(lm_length, r) for r, d in zip(group, finishes, strict=True)
                       if np.isfinite(d)]
            saving = (float(np.mean(savings)) if savings and planner != "lawnmower"
                      else float("nan"))
            gap = (np.mean([r["metrics"]["rmse_m"][-1] for r in group]) - lm_final) / lm_rmse0
            efficiency = reach_efficiency(group, threshold, lm_length)
            if planner == "lawnmower":
                efficiency["saving_ceiling"] = float("nan")
            else:
                spread = seed_spread(group, lawnmower, threshold, lm_length)
        adaptive = runs.get((scenario, "adaptive"))
        saving_adaptive = float("nan")
        if adaptive and planner not in ("lawnmower", "adaptive"):
            adaptive_length = float(np.mean([r["summary"]["distance_m"] for r in adaptive]))
            saving_adaptive = 1.0 - finish / adaptive_length
        slow_after_level = (sum(slow_only_after_level(r["metrics"], r["summary"]["area_ha"] * 1e4,
                                                      value_for_run(threshold, r)) for r in group)
                            if lawnmower else 0)
        outcomes = Counter(p.get("outcome", "lawnmower") for r in group for p in r["plans"])
        total = sum(outcomes.values())
        rows.append({
            "scenario": scenario, "planner": planner, "seeds": len(group),
            "rmse0_m": rmse0,
            "final_rmse_m": float(np.mean([r["metrics"]["rmse_m"][-1] for r in group])),
            "distance_to_finish_m": finish, "saving": saving, "residual_gap": gap,
            "saving_vs_adaptive": saving_adaptive,
            "distance_m": float(np.mean([r["summary"]["distance_m"] for r in group])),
            "finished_runs": int(np.isfinite(finishes).sum()),
            "final_coverage": float(np.mean([r["summary"]["coverage"] for r in group])),
            **_plan_diagnostics(group),
            "runs_under_sweep_target_only_after_level": slow_after_level,
            **efficiency,
            **spread,
            **_calibration(group),
            **_speed(group),
            **_optimiser(group),
            **{f"plans_{k.replace(' ', '_')}": v / total for k, v in sorted(outcomes.items())},
        })
    return rows


def figure3(runs: dict[tuple[str, str], list[dict]], scenario: str, path: Path) -> None:
    """Mean, best and worst RMSE against distance per planner on one scenario."""
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    colours = {"lawnmower": "tab:purple", "myopic": "tab:red", "nonmyopic": "tab:blue"}
    for (name, planner), group in sorted(runs.items()):
        if name != scenario:
            continue
        grid = np.unique(np.concatenate([r["metrics"]["distance_m"] for r in group]))
        curves = np.array([np.interp(grid, r["metrics"]["distance_m"], r["metrics"]["rmse_m"],
                                     right=np.nan) for r in group])
        colour = colours.get(planner, None)
        ax.plot(grid, np.nanmean(curves, 0), color=colour, lw=1.8, label=f"{planner} (mean)")
        finals = [r["metrics"]["rmse_m"][-1] for r in group]
        for k, style in ((int(np.argmin(finals)), ":"), (int(np.argmax(finals)), "--")):
            ax.plot(grid, curves[k], color=colour, lw=0.9, ls=style)
        if planner == "lawnmower":
            ax.axhline(float(np.mean(finals)), color=colour, lw=0.8, ls="-.",
                       label="lawn-mower final level")
    ax.plot([], [], color="grey", ls=":", label="best run")
    ax.plot([], [], color="grey", ls="--", label="worst run")
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("RMSE against ground truth (m)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{scenario}: map error against distance", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure4(root: Path, scenario: str, planner: str, path: Path) -> bool:
    """Time-lapse of map mean, its sigma and the path, ``planner`` against the lawn-mower
    (seed 0): for each, a row of means and a row of sigmas (depth sigma, one colour scale;
    without the slope floor, which needs the beams, so that an archive draws the same figure).

    Returns False when the runs or their checkpoints are missing.
    """
    from bathyplan.survey.evaluate import load_run_scenario
    from bathyplan.survey.outputs import map_window, predict_window, window_extent

    folders = [root / scenario / name / "seed000" for name in (planner, "lawnmower")]
    if not all((f / "checkpoints").is_dir() and any((f / "checkpoints").iterdir())
               for f in folders):
        return False
    world, config = load_run_scenario(folders[1])
    length = json.loads((folders[1] / "summary.json").read_text())["distance_m"]
    moments = figure4_moments(length)
    rows, cols = map_window(world)
    extent = window_extent(world, rows, cols)
    truth = world.bathymetry.elevation[rows, cols]
    vmin, vmax = np.nanpercentile(truth, [1, 99])
    fig, axes = plt.subplots(4, 4, figsize=(16, 16), sharex=True, sharey=True)
    sigma_max = None
    for index, folder in enumerate(folders):
        row, sigma_row = 2 * index, 2 * index + 1
        online = make_map(world, config)
        track = np.loadtxt(folder / "trajectory_true.csv", delimiter=",", skiprows=1, ndmin=2)
        axes[row, 0].imshow(truth, origin="lower", extent=extent, vmin=vmin, vmax=vmax)
        axes[row, 0].set_title("ground truth", fontsize=9)
        axes[sigma_row, 0].axis("off")
        for k, (distance, checkpoint) in enumerate(nearest_checkpoints(folder, moments), start=1):
            online.load(checkpoint)
            mean, std = predict_window(online, world)
            sigma_max = sigma_max or float(np.nanpercentile(std, 99))
            done = track[track[:, 1] <= distance]
            for ax, image, kwargs, what in (
                    (axes[row, k], mean, {"vmin": vmin, "vmax": vmax}, "mean"),
                    (axes[sigma_row, k], std, {"vmin": 0.0, "vmax": sigma_max, "cmap": "magma"},
                     "σ")):
                ax.imshow(image, origin="lower", extent=extent, **kwargs)
                ax.plot(done[:, 2], done[:, 3], color="black" if what == "mean" else "white",
                        lw=0.7)
                ax.set_title(f"{folder.parent.name}: {what} after {distance:,.0f} m", fontsize=9)
    for ax in axes.ravel():
        ax.set_aspect("equal")
    fig.suptitle(f"{scenario}: map posterior mean and σ with the path, seed 0", fontsize=11)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return True


def targets_table(rows: list[dict], scenario: str) -> list[str]:
    """Markdown lines: each of the project's targets on ``scenario``, the measured figure, and
    whether it is met (on the runs at hand: a campaign still running can meet a target only
    provisionally). Empty without a lawn-mower and a non-myopic or myopic planner."""
    by = {r["planner"]: r for r in rows if r["scenario"] == scenario}
    lawnmower = by.get("lawnmower")
    informative = [by[p] for p in ("nonmyopic", "myopic") if p in by]
    if lawnmower is None or not informative:
        return []
    checks: list[tuple[str, str, bool]] = []
    nm, my = by.get("nonmyopic"), by.get("myopic")
    if nm is not None:
        diff_interval = interval_text(nm.get("final_rmse_diff_ci_low", np.nan),
                                      nm.get("final_rmse_diff_ci_high", np.nan), 4, signed=True)
        checks += [
            ("non-myopic reaches the lawn-mower's level on every seed",
             f"{nm['finished_runs']} of {nm['seeds']}", nm["finished_runs"] == nm["seeds"]),
            (f"non-myopic mean saving ≥ {100 * SAVING_TARGET:.0f} %",
             (f"{100 * nm['saving']:.1f} %" if np.isfinite(nm["saving"]) else "never")
             + (f", {100 * CONFIDENCE:.0f} % interval over seeds "
                f"{interval_text(100 * nm['saving_ci_low'], 100 * nm['saving_ci_high'], 1)} %"
                if np.isfinite(nm.get("saving_ci_low", np.nan)) else "")
             + (f" (ceiling at the coverage it needed: {100 * ceiling:.1f} %)"
                if np.isfinite(ceiling := nm.get("saving_ceiling", np.nan)) else ""),
             bool(nm["saving"] >= SAVING_TARGET)),
            ("non-myopic final RMSE no worse than the lawn-mower's",
             f"{nm['final_rmse_m']:.4f} m against {lawnmower['final_rmse_m']:.4f} m"
             + (f"; same seed: {nm['final_rmse_diff_m']:+.4f} m, {100 * CONFIDENCE:.0f} % "
                f"interval {diff_interval} m"
                if np.isfinite(nm.get("final_rmse_diff_ci_low", np.nan)) else ""),
             nm["final_rmse_m"] <= lawnmower["final_rmse_m"]),
            (f"non-myopic median t_r ≤ {T_R_TARGET_S:g} s",
             f"{nm['median_t_r_s']:.2f} s (CPU {_number(nm['median_t_r_cpu_s'], 2)} s, "
             f"recorded in {nm['runs_with_cpu_times']} of {nm['seeds']} runs)",
             bool(nm["median_t_r_s"] <= T_R_TARGET_S)),
            (f"non-myopic median wall / simulated time ≤ {REALTIME_TARGET:g}",
             f"{nm['median_realtime_factor']:.3f} (onboard "
             f"{nm['median_onboard_realtime_factor']:.3f}, CPU "
             f"{_number(nm['median_cpu_realtime_factor'], 3)})",
             bool(nm["median_realtime_factor"] <= REALTIME_TARGET))]
    if my is not None:
        checks.append((f"myopic reaches the level on ≥ {100 * MYOPIC_REACH_TARGET:.0f} % of "
                       "seeds", f"{my['finished_runs']} of {my['seeds']}",
                       my["finished_runs"] >= MYOPIC_REACH_TARGET * my["seeds"]))
    under = sum(r["runs_under_sweep_target"] for r in informative)
    after = sum(r["runs_under_sweep_target_only_after_level"] for r in informative)
    checks.append((f"no informative run sweeps < {SWEEP_TARGET_M2_PER_M:g} m²/m over 200 m "
                   "before 90 % coverage",
                   f"{under} of {sum(r['seeds'] for r in informative)} runs do"
                   + (f"; in {after} of them only after the map reached the level"
                      if under else ""), under == 0))
    everyone = [r for r in rows if r["scenario"] == scenario]
    low = sum(r["runs_under_calibration_target"] for r in everyone)
    checks += [
        (f"every run keeps ≥ {100 * CALIBRATION_TARGET:.0f} % of cells within 2σ at every "
         "checkpoint", f"{low} of {sum(r['seeds'] for r in everyone)} runs do not; least "
         f"{100 * min(r['least_within_2sigma'] for r in everyone):.2f} %", low == 0),
        (f"RMSE(d) ≤ {RMSE_RATIO_TARGET:g} × RMSE(0) throughout",
         f"highest {max(r['max_rmse_ratio'] for r in everyone):.2f}",
         max(r["max_rmse_ratio"] for r in everyone) <= RMSE_RATIO_TARGET)]
    lines = ["| target | measured | |", "| --- | --- | --- |"]
    lines += [f"| {what} | {figure} | {'met' if ok else '**missed**'} |"
              for what, figure, ok in checks]
    return [*lines, ""]


def spread_table(rows: list[dict], scenario: str) -> list[str]:
    """Markdown lines: per informative planner on ``scenario``, the interval over seeds of its
    mean saving and of its final RMSE minus the lawn-mower's of the same seed
    (:func:`seed_spread`). Empty without a lawn-mower or another planner."""
    chosen = [r for r in rows if r["scenario"] == scenario and r["planner"] != "lawnmower"]
    if not chosen or not any(r["scenario"] == scenario and r["planner"] == "lawnmower"
                             for r in rows):
        return []
    lines = ["", f"Over seeds: {100 * CONFIDENCE:.0f} % intervals of the means (SciPy's BCa "
             f"bootstrap, {BOOTSTRAP_RESAMPLES:,} resamples, seeds as the replicates; '—' "
             "under three seeds). The final RMSE is compared with the lawn-mower's of the same "
             "seed:", "",
             "| planner | saving (runs that reach) | its interval | final RMSE minus the "
             "lawn-mower's (m) | its interval (m) | seeds ending better than the lawn-mower |",
             "| --- | --- | --- | --- | --- | --- |"]
    for row in chosen:
        saving = f"{100 * row['saving']:.1f} %" if np.isfinite(row["saving"]) else "never"
        diff = (f"{row['final_rmse_diff_m']:+.4f}" if np.isfinite(row["final_rmse_diff_m"])
                else "—")
        lines.append(
            f"| {row['planner']} | {saving} | "
            f"{interval_text(100 * row['saving_ci_low'], 100 * row['saving_ci_high'], 1)} % | "
            f"{diff} | "
            f"{interval_text(row['final_rmse_diff_ci_low'], row['final_rmse_diff_ci_high'], 4, signed=True)}"
            f" | {row['seeds_better_than_lawnmower']} of {row['paired_seeds']} |")
    return lines


def timing_table(runs: dict[tuple[str, str], list[dict]]) -> list[tuple[str, str, str]]:
    """(planner, component, 'mean ± std s') over all plans that timed that component."""
    out = []
    for planner in sorted({p for _, p in runs}):
        plans = [p for (_, name), group in runs.items() if name == planner for r in group
                 for p in r["plans"] if "timing" in p]
        for key, label in TIMING:
            values = [p["timing"][key] for p in plans if key in p["timing"]]
            if values:
                out.append((planner, label, f"{np.mean(values):.3f} ± {np.std(values):.3f}"))
    return out


def platform_lines(runs: dict[tuple[str, str], list[dict]]) -> list[str]:
    """Markdown: how many runs each computing platform made (``summary.json``'s ``platform``),
    and, if there is more than one, that their runs are not bit-comparable."""
    counts = Counter(platform_label(r["summary"].get("platform"))
                     for group in runs.values() for r in group)
    listed = "; ".join(f"{label}: {n} run{'s' * (n != 1)}" for label, n in counts.most_common())
    lines = [f"Computing platforms: {listed}.", ""]
    if len(counts) > 1:
        lines += ["The runs come from more than one platform (or some did not record theirs). "
                  "A seed repeats a run bit for bit only where the float32 kernels round the "
                  "same (the numerics fingerprint): elsewhere the map's rounding differs from "
                  "the first training steps on, and so do the decisions (docs/design.md, "
                  "\"Reproducibility\"). Both are valid samples of the run; they are not the "
                  "same sample.", ""]
    return lines


def write_report(root: Path) -> Path:
    """Write ``report.md``, its figures and ``summary.csv``; returns the report's path."""
    runs = load_runs(root)
    rows = summarise(runs)
    with (root / "summary.csv").open("w", newline="") as fh:
        keys = sorted({k for row in rows for k in row}, key=lambda k: (k.startswith("plans_"), k))
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        # A quantity that has no value (a planner that never reached the level) is left empty.
        writer.writerows({k: "" if isinstance(v, float) and not np.isfinite(v) else v
                          for k, v in row.items()} for row in rows)
    lines = [f"# Campaign report: {root}", "", *platform_lines(runs)]
    for scenario in sorted({s for s, _ in runs}):
        figure = root / f"figure3_{scenario}.png"
        figure3(runs, scenario, figure)
        lines += [f"## {scenario}", "", f"![Figure 3]({figure.name})", ""]
        planners = {p for s, p in runs if s == scenario}
        other = "nonmyopic" if "nonmyopic" in planners else next(
            (p for p in sorted(planners) if p != "lawnmower"), None)
        if other and "lawnmower" in planners:
            lapse = root / f"figure4_{scenario}.png"
            if figure4(root, scenario, other, lapse):
                lines += [f"![Figure 4]({lapse.name})", ""]
        lines += [
                  "| planner | seeds | final RMSE (m) | runs reaching the lawn-mower level | "
                  "distance flown (m) | distance to finish (m) | saving | saving against the "
                  "adaptive lines | residual gap (% RMSE(0)) | final coverage | "
                  "path / straight line | new seabed (m²/m) | least over 200 m (m²/m) | "
                  "plans per outcome |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- "
                  "| --- |"]
        for row in (r for r in rows if r["scenario"] == scenario):
            shares = ", ".join(f"{k[6:].replace('_', ' ')} {100 * v:.0f} %"
                               for k, v in row.items() if k.startswith("plans_"))
            finish = (f"{row['distance_to_finish_m']:.0f}"
                      if np.isfinite(row["distance_to_finish_m"]) else "never")
            saving = (f"{100 * row['saving']:.1f} %" if np.isfinite(row["saving"])
                      else ("—" if row["planner"] == "lawnmower" else "never"))
            versus = (f"{100 * row['saving_vs_adaptive']:.1f} %"
                      if np.isfinite(row["saving_vs_adaptive"]) else "—")
            lines.append(
                f"| {row['planner']} | {row['seeds']} | {row['final_rmse_m']:.3f} | "
                f"{row['finished_runs']} of {row['seeds']} | {row['distance_m']:.0f} | {finish} | "
                f"{saving} | {versus} | "
                f"{100 * row['residual_gap']:.2f} | {100 * row['final_coverage']:.1f} % | "
                f"{_number(row['median_length_ratio'], 2)} | "
                f"{_number(row['median_swept_m2_per_m'], 1)} | "
                f"{_number(row['least_sweep_m2_per_m'], 1)} | "
                f"{shares} |")
        lines += ["", "How far the saving could go: the coverage at which the runs reached the "
                  "level, the least distance that sweeps as much of this seabed with this sonar "
                  "(the sweep bound: the full swath, deepest seabed first, no overlap, no "
                  "turns), the runs' own distance, their swath use (least / own) and the "
                  "saving ceiling (1 − least / the lawn-mower's length; means over the runs "
                  "that reach the level):", "",
                  "| planner | coverage at the level | least distance to it (m) | distance to "
                  "the level (m) | swath use | saving ceiling |",
                  "| --- | --- | --- | --- | --- | --- |"]
        for row in (r for r in rows if r["scenario"] == scenario):
            coverage = (f"{100 * row['coverage_at_level']:.1f} %"
                        if np.isfinite(row["coverage_at_level"]) else "never")
            use = (f"{100 * row['swath_use_to_level']:.0f} %"
                   if np.isfinite(row["swath_use_to_level"]) else "—")
            ceiling = (f"{100 * row['saving_ceiling']:.1f} %"
                       if np.isfinite(row["saving_ceiling"]) else "—")
            finish = (f"{row['distance_to_finish_m']:.0f}"
                      if np.isfinite(row["distance_to_finish_m"]) else "never")
            lines.append(f"| {row['planner']} | {coverage} | "
                         f"{_number(row['least_distance_to_level_m'], 0)} | {finish} | {use} | "
                         f"{ceiling} |")
        lines += spread_table(rows, scenario)
        lines += ["", "| planner | median t_r (s) | its CPU time (s) | in map steps | "
                  "wall / simulated time | "
                  "onboard (less the metrics and logs) | CPU / simulated time | acquisitions "
                  "BoTorch retried (failed twice) | heading fit retries per plan | "
                  "evaluations per acquisition |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for row in (r for r in rows if r["scenario"] == scenario):
            retried = (f"{100 * row['acquisitions_retried']:.1f} % "
                       f"({100 * row['acquisitions_failed_twice']:.1f} %)"
                       if np.isfinite(row["acquisitions_retried"]) else "—")
            lines.append(f"| {row['planner']} | {_number(row['median_t_r_s'], 3)} | "
                         f"{_number(row['median_t_r_cpu_s'], 3)} | "
                         f"{_number(row['median_t_r_steps'], 0)} | "
                         f"{_number(row['median_realtime_factor'], 3)} | "
                         f"{_number(row['median_onboard_realtime_factor'], 3)} | "
                         f"{_number(row['median_cpu_realtime_factor'], 3)} | {retried} | "
                         f"{_number(row['fit_retries_per_plan'], 2)} | "
                         f"{_number(row['evaluations_per_acquisition'], 1)} |")
        lines += ["", "| planner | least share of cells within 2σ (worst run) | runs with a "
                  f"checkpoint under {100 * CALIBRATION_TARGET:.0f} % | highest RMSE(d) / "
                  "RMSE(0) |", "| --- | --- | --- | --- |"]
        for row in (r for r in rows if r["scenario"] == scenario):
            least = (f"{100 * row['least_within_2sigma']:.2f} %"
                     if np.isfinite(row["least_within_2sigma"]) else "—")
            lines.append(f"| {row['planner']} | {least} | "
                         f"{row['runs_under_calibration_target']} of {row['seeds']} | "
                         f"{row['max_rmse_ratio']:.2f} |")
        lines.append("")
        targets = targets_table(rows, scenario)
        if targets:
            lines += [f"Targets on {scenario} (docs/design.md, \"Evaluation\"), on the runs "
                      "above:", "", *targets]
        lines += error_band_table(runs, scenario)
        lines += error_split_table(runs, scenario)
        lines += fine_relief_lines(runs, scenario)
    lines += ["## Table II: planner component times (s, mean ± std over plans)", "",
              "| planner | component | time |", "| --- | --- | --- |"]
    lines += [f"| {p} | {c} | {t} |" for p, c, t in timing_table(runs)]
    lines += ["", f"Distance to finish: the first d with RMSE(d) <= RMSE_LM(final) + "
              f"{FINISH_MARGIN:g} RMSE(0) (mean over the runs that reach it; 'never' if none); "
              "saving = 1 - d_finish / d_LM (RMSE_LM, RMSE(0) and d_LM the lawn-mower runs' "
              "means; on a procedural scenario, whose seeds are different seabeds, each run's "
              "own seed's lawn-mower); against the adaptive lines (when the campaign has "
              "them) 1 - d_finish / d_adaptive, d_adaptive being the adaptive pattern's length. "
              "Path / straight line and new seabed per metre are "
              "medians over plans; 'least over 200 m' is the worst run's least new seabed per "
              "metre over any 200 m of path before 90 % coverage (from the checkpoints). The "
              "share of cells within 2σ is as each run's metrics.csv scored it: runs made "
              "before the depth σ's slope floor (docs/design.md, \"Map\") score it without. "
              "BoTorch's retries: the share of acquisition optimisations it ran again from new "
              "initial conditions after an L-BFGS-B restart failed, and in brackets the share "
              "that failed again (it then keeps the best point found); '—' for runs made "
              "before plans recorded them. Evaluations per acquisition: the calls of the "
              "acquisition function (a batch of restarts with its gradient, the raw-sample "
              "batches included) per optimisation ('—' for runs made before 2026-12-17). "
              "t_r is over the plans that ran the planner's optimisation: an endgame plan "
              "on the tour's own trigger runs none and is left out (one on the trigger after "
              "the tree's edge ran the tree and counts). "
              "t_r in map steps: each plan's time over its run's wall time per map "
              "training step (the same computation in every run, so the host's speed "
              "cancels; at the 20 ms step the map targets, 1 s is 50 steps; runs trained on "
              "the direct ELBO ([map] training_loss = \"direct\" in their config.toml, the "
              "default of 2026-12-18 only) take about 0.8 of GPyTorch's time a step, "
              "so compare map steps only between runs of one kind). CPU times are "
              "the process's own (all its threads): on a shared machine the wall time also "
              "measures what else ran; '—' for runs made before they were recorded.", ""]
    report = root / "report.md"
    report.write_text("\n".join(lines))
    return report
