"""Re-evaluate a finished run from its saved map checkpoints (``bathyplan evaluate``)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import numpy as np

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError, DataError
from bathyplan.map.svgp import OnlineMap
from bathyplan.survey.mapping import GroundTruthEvaluator, read_metrics, write_metrics
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import NAMED_SCENARIOS, Scenario, load_scenario, user_scenario

_CHECKPOINT = re.compile(r"map_(\d+\.\d)m\.pt$")


def load_run_scenario(run_dir: Path) -> tuple[Scenario, RunConfig]:
    """Rebuild a run's scenario and configuration from its ``config.toml``."""
    path = run_dir / "config.toml"
    if not path.is_file():
        raise DataError(f"{run_dir} is not a run folder (no config.toml)")
    data = tomllib.loads(path.read_text())
    config = RunConfig.from_dict(data)
    table = data.get("scenario", {})
    name = table.get("name")
    if name in NAMED_SCENARIOS:
        return load_scenario(name, seed=config.survey.seed), config
    area = SurveyArea(tuple(tuple(map(float, p)) for p in table["polygon"]))
    return user_scenario(table["source"], area, name=name), config


def evaluate_run(run_dir: Path, stride: int = 1, every: int = 1, out: Path | None = None) -> Path:
    """Recompute RMSE(d) and mean sigma from the checkpoints at another stride.

    Coverage and beam counts are copied from the run's ``metrics.csv`` (they do not depend on the
    map). Returns the path of the CSV written.
    """
    if stride < 1 or every < 1:
        raise ConfigError("--stride and --every must be positive")
    scenario, config = load_run_scenario(run_dir)
    checkpoints = sorted((float(m.group(1)), p) for p in (run_dir / "checkpoints").glob("*.pt")
                         if (m := _CHECKPOINT.search(p.name)))
    if not checkpoints:
        raise DataError(f"{run_dir} has no map checkpoints")
    original = read_metrics(run_dir / "metrics.csv")
    evaluator = GroundTruthEvaluator(scenario, stride)
    online_map = OnlineMap(scenario.area, config.map, scenario.bathymetry.elevation_range)
    rows = []
    for distance, path in checkpoints[::every]:
        online_map.load(path)
        rmse, sigma = evaluator(online_map)
        k = int(np.argmin(np.abs(original["distance_m"] - distance)))
        rows.append([distance, original["time_s"][k], original["beams"][k], rmse,
                     original["coverage"][k], sigma, online_map.steps])
    out = out or run_dir / f"metrics_stride{stride}.csv"
    write_metrics(np.array(rows), out)
    return out
