"""Re-evaluate a finished run from its saved map checkpoints (``bathyplan evaluate``)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError, DataError
from bathyplan.registry import make_map
from bathyplan.survey.mapping import (
    METRIC_FIELDS,
    BeamDistance,
    GroundTruthEvaluator,
    read_metrics,
    write_metrics,
)
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import NAMED_SCENARIOS, Scenario, load_scenario, user_scenario

_CHECKPOINT = re.compile(r"map_(\d+\.\d)m\.pt$")


def load_run_scenario(run_dir: Path) -> tuple[Scenario, RunConfig]:
    """Rebuild a run's scenario and configuration from its ``config.toml``."""
    path = run_dir / "config.toml"
    if not path.is_file():
        raise DataError(f"{run_dir} is not a run folder (no config.toml)")
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise DataError(f"{path}: not a readable run configuration ({exc})") from None
    try:
        config = RunConfig.from_dict(data)
    except ConfigError as exc:
        raise DataError(f"{path}: {exc}") from None
    table = data.get("scenario", {})
    name = table.get("name")
    if name in NAMED_SCENARIOS:
        return load_scenario(name, seed=config.survey.seed), config
    try:
        area = SurveyArea(tuple((float(x), float(y)) for x, y in table["polygon"]))
        source = str(table["source"])
        cell_size = None if table.get("cell_size") is None else float(table["cell_size"])
        positive_down = bool(table.get("positive_down", False))
    except (KeyError, TypeError, ValueError):
        raise DataError(f"{path}: the [scenario] table has no valid polygon and source") from None
    return user_scenario(source, area, cell_size=cell_size, positive_down=positive_down,
                         name=name), config


def checkpoint_files(run_dir: Path) -> list[tuple[float, Path]]:
    """The run's map checkpoints as (distance flown, file), in order.

    Raises:
        DataError: there is none.
    """
    checkpoints = sorted((float(m.group(1)), p) for p in (run_dir / "checkpoints").glob("*.pt")
                         if (m := _CHECKPOINT.search(p.name)))
    if not checkpoints:
        raise DataError(f"{run_dir} has no map checkpoints (a run with --no-map, or "
                        f"save_checkpoints = false)")
    return checkpoints


def evaluate_run(run_dir: Path, stride: int = 1, every: int = 1, out: Path | None = None) -> Path:
    """Recompute RMSE(d) and the map diagnostics from the checkpoints at another stride.

    The beams of each checkpoint are the first ``beams`` (its ``metrics.csv`` count) of the run's
    ``beams.npz``, in the order they were recorded: they give the near/far sigmas and the depth
    sigma's slope floor. Without ``beams.npz`` the near/far sigmas are copied from
    ``metrics.csv`` and the depth sigma has no floor. Coverage and beam counts are copied.
    Returns the path of the CSV written.
    """
    if stride < 1 or every < 1:
        raise ConfigError("--stride and --every must be positive")
    scenario, config = load_run_scenario(run_dir)
    checkpoints = checkpoint_files(run_dir)
    original = read_metrics(run_dir / "metrics.csv")
    evaluator = GroundTruthEvaluator(scenario, stride)
    online_map = make_map(scenario, config)
    beam_xy = _beam_positions(run_dir) if (run_dir / "beams.npz").is_file() else None
    seen = BeamDistance(scenario)
    added = 0  # checkpoints come in order: each adds the beams recorded since the last
    rows = []
    for distance, path in checkpoints[::every]:
        online_map.load(path)
        k = int(np.argmin(np.abs(original["distance_m"] - distance)))
        beams = None
        if beam_xy is not None and original["beams"][k] > 0:
            count = int(original["beams"][k])
            seen.add(*beam_xy[:, added:count])
            added, beams = max(added, count), seen
        scores = evaluator(online_map, beams)
        if distance == 0.0 and online_map.first_beams_mean is not None:
            scores = evaluator.as_prior_map(scores, online_map.first_beams_mean)
        if beams is None:
            scores["sigma_near_m"] = original.get("sigma_near_m", np.full(k + 1, np.nan))[k]
            scores["sigma_far_m"] = original.get("sigma_far_m", np.full(k + 1, np.nan))[k]
        values = {"distance_m": distance, "time_s": original["time_s"][k],
                  "beams": original["beams"][k], "coverage": original["coverage"][k],
                  "train_steps": online_map.steps, **scores}
        rows.append([values[f] for f in METRIC_FIELDS])
    out = out or run_dir / f"metrics_stride{stride}.csv"
    write_metrics(np.array(rows), out)
    return out


def _beam_positions(run_dir: Path) -> np.ndarray:
    """(2, n) local x and y of the run's beams, in the order they were recorded."""
    path = run_dir / "beams.npz"
    try:
        with np.load(path) as beams:
            return np.stack([beams["x"], beams["y"]]).astype(np.float64)
    except (OSError, KeyError, ValueError) as exc:
        raise DataError(f"{path}: not a readable beam file ({exc})") from None


def final_error_by_beam_distance(run_dir: Path, scenario: Scenario | None = None,
                                 config: RunConfig | None = None) -> list[dict[str, float | None]]:
    """The final map's error by distance to the beams, from the run's ``map_final.pt`` and
    ``beams.npz`` (for runs whose summary predates ``final_error_by_beam_distance``).

    Args:
        scenario, config: the run's, when the caller has them already (else from its
            ``config.toml``).

    Raises:
        DataError: the run has no final map or no beams.
    """
    if scenario is None or config is None:
        scenario, config = load_run_scenario(run_dir)
    final, beams_path = run_dir / "map_final.pt", run_dir / "beams.npz"
    if not (final.is_file() and beams_path.is_file()):
        raise DataError(f"{run_dir} has no map_final.pt and beams.npz to evaluate")
    online_map = make_map(scenario, config)
    online_map.load(final)
    distance = BeamDistance(scenario)
    distance.add(*_beam_positions(run_dir))
    evaluator = GroundTruthEvaluator(scenario, config.metrics.stride)
    return evaluator.by_beam_distance(online_map, distance)
