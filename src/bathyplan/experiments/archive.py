"""``bathyplan archive DIR DEST``: a campaign's light copy, for sharing, committing or resuming.

A finished sh2007 run folder holds about 120 MB, almost all of it the beams and the map
checkpoints. The report needs none of that: it reads each run's ``summary.json``,
``metrics.csv`` and ``plans.jsonl``, and Figure 4 reads three checkpoints and the true track of
seed 0. The archive keeps exactly those (and each run's ``config.toml``, so a run can be
re-evaluated or redone with its settings), under the same layout, marked as a campaign folder:

- ``bathyplan report DEST`` gives the same tables and figures as ``bathyplan report DIR``;
- ``bathyplan campaign ... --out DEST`` resumes the campaign: archived runs count as finished
  (their ``summary.json`` holds the settings fingerprint) and only the missing runs are made,
  in full.

Archiving again into the same archive adds the runs finished since and leaves the others.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from bathyplan.errors import ConfigError, DataError
from bathyplan.experiments.campaign import MARKER, claim_folder

RUN_FILES = ("config.toml", "metrics.csv", "plans.jsonl", "summary.json")
"""What every archived run keeps (``summary.json`` is copied last: it marks the run finished)."""

FIGURE_RUN_FILES = ("trajectory_true.csv",)
"""What the seed-0 runs keep besides, with their Figure 4 checkpoints."""


def figure4_moments(length_m: float) -> list[float]:
    """The distances Figure 4 shows: a third, two thirds and all of the lawn-mower's length."""
    return [length_m / 3.0, 2.0 * length_m / 3.0, length_m]


def nearest_checkpoints(folder: Path, moments: list[float]) -> list[tuple[float, Path]]:
    """The run's map checkpoints nearest to each moment, as (distance, file), in order."""
    checkpoints = sorted((float(p.stem[4:-1]), p) for p in (folder / "checkpoints").glob(
        "map_*m.pt"))
    if not checkpoints:
        return []
    return [min(checkpoints, key=lambda c: abs(c[0] - moment)) for moment in moments]


def archive_campaign(root: Path, dest: Path) -> tuple[int, int]:
    """Copy the light files of every finished run of the campaign ``root`` into ``dest``.

    Returns:
        (runs copied, runs already in the archive and left as they are).

    Raises:
        DataError: ``root`` is not a campaign folder.
        ConfigError: ``dest`` is ``root`` or inside it, is a file, or is a non-empty folder that
            is not a campaign folder.
    """
    root, dest = root.resolve(), dest.resolve()
    if not (root / MARKER).is_file():
        raise DataError(f"{root} is not a campaign folder (no {MARKER})")
    if dest == root or root in dest.parents:
        raise ConfigError(f"the archive {dest} must lie outside the campaign {root}")
    claim_folder(dest, "the archive")
    copied = kept = 0
    for summary in sorted(root.glob("*/*/seed*/summary.json")):
        folder = summary.parent
        relative = folder.relative_to(root)
        target = dest / relative
        finished = (target / "summary.json").is_file()
        target.mkdir(parents=True, exist_ok=True)
        if folder.name == "seed000" and not (target / "checkpoints").is_dir():
            # Also for a run archived before its scenario's lawn-mower seed 0 had finished.
            _copy_figure_files(root, folder, target)
        if finished:
            kept += 1
            continue
        for name in RUN_FILES:
            if (folder / name).is_file():
                shutil.copy2(folder / name, target / name)
        copied += 1
    return copied, kept


def _copy_figure_files(root: Path, folder: Path, target: Path) -> None:
    length = _lawnmower_length(root / folder.parent.parent.name)
    if length is None:
        return
    for name in FIGURE_RUN_FILES:
        if (folder / name).is_file():
            shutil.copy2(folder / name, target / name)
    checkpoints = nearest_checkpoints(folder, figure4_moments(length))
    if checkpoints:
        (target / "checkpoints").mkdir(exist_ok=True)
        for _, path in checkpoints:
            shutil.copy2(path, target / "checkpoints" / path.name)


def _lawnmower_length(scenario_folder: Path) -> float | None:
    """The distance of the scenario's lawn-mower seed 0 (what Figure 4's moments follow)."""
    summary = scenario_folder / "lawnmower" / "seed000" / "summary.json"
    try:
        return float(json.loads(summary.read_text())["distance_m"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
