"""Campaigns: one independent survey run per (scenario, planner, seed), resumable.

Each run is written into a private temporary folder under ``DIR/.incomplete`` and moved into
place (``DIR/SCENARIO/PLANNER/seedNNN``) by a single rename only once it is complete, so a
folder in place is always a finished run. Started again, a campaign skips finished runs and
redoes everything else; leftovers of killed runs are deleted first. A run that fails is recorded
in ``DIR/failed/`` with its error and does not stop the others.

Backend: a local process pool (one worker per core by default, one torch thread per worker).
"""

from __future__ import annotations

import json
import os
import shutil
import time
import traceback
import uuid
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners.registry import MAP_PLANNERS, PLANNERS
from bathyplan.world.scenarios import load_scenario

INCOMPLETE = ".incomplete"


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign."""

    scenario: str
    planner: str
    seed: int

    @property
    def relative(self) -> Path:
        """Where the finished run lives inside the campaign folder."""
        return Path(self.scenario) / self.planner / f"seed{self.seed:03d}"

    @property
    def label(self) -> str:
        return f"{self.scenario}/{self.planner}/seed{self.seed:03d}"


def campaign_runs(scenarios: Sequence[str], planners: Sequence[str], seeds: int
                  ) -> list[RunSpec]:
    """Every (scenario, planner, seed), seeds 0..seeds-1, after checking the names."""
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise ConfigError(f"unknown planner(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(PLANNERS)}")
    if seeds < 1:
        raise ConfigError("--seeds must be at least 1")
    return [RunSpec(s, p, k) for s in scenarios for p in planners for k in range(seeds)]


def run_one(spec: RunSpec, root: Path, config: RunConfig) -> dict[str, Any]:
    """Run one survey into a temporary folder and move it into place when complete."""
    import torch

    from bathyplan.survey.runner import run_to_folder

    final = root / spec.relative
    if (final / "summary.json").is_file():
        return {"run": spec.label, "status": "skipped"}
    torch.set_num_threads(1)  # one worker per core: more threads would oversubscribe
    staging = root / INCOMPLETE / f"{spec.label.replace('/', '__')}-{uuid.uuid4().hex[:8]}"
    started = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, seed=spec.seed)
        run_config = config.replace("survey", seed=spec.seed)
        info = run_to_folder(scenario, spec.planner, run_config, staging, figures=False)
        final.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging, final)  # atomic on one file system: never a half-written run
        return {"run": spec.label, "status": "done", "wall_s": time.perf_counter() - started,
                "rmse_final_m": info.get("rmse_final_m")}
    except Exception as exc:
        shutil.rmtree(staging, ignore_errors=True)
        failed = root / "failed"
        failed.mkdir(exist_ok=True)
        record = {"run": spec.label, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                  "traceback": traceback.format_exc()}
        (failed / f"{spec.label.replace('/', '__')}.json").write_text(json.dumps(record, indent=2))
        return record


def run_campaign(
    specs: Sequence[RunSpec], root: Path, config: RunConfig, workers: int | None = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run (or resume) a campaign; returns one status record per run.

    Budgets: map-based planners without a budget get their scenario's lawn-mower length,
    computed once here so every seed of a scenario shares it.
    """
    root.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(root / INCOMPLETE, ignore_errors=True)  # leftovers of killed runs
    shutil.rmtree(root / "failed", ignore_errors=True)  # failures are retried
    budgets = _budgets(specs, config)
    workers = workers or os.cpu_count() or 1
    pending = list(specs)
    results: list[dict[str, Any]] = []
    counts = {"done": 0, "skipped": 0, "failed": 0}
    bar = tqdm(total=len(specs), unit="run", disable=not progress, desc="campaign")
    with ProcessPoolExecutor(max_workers=workers) as pool:
        running = {}
        while pending or running:
            while pending and len(running) < workers:
                spec = pending.pop(0)
                run_config = budgets.get(spec.scenario, config) if spec.planner in MAP_PLANNERS \
                    else config
                running[pool.submit(run_one, spec, root, run_config)] = spec
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                running.pop(future)
                result = future.result()
                results.append(result)
                counts[result["status"]] += 1
                bar.update(1)
                bar.set_postfix_str(f"done {counts['done']} skipped {counts['skipped']} "
                                    f"running {len(running)} failed {counts['failed']}")
    bar.close()
    (root / "campaign.json").write_text(json.dumps(
        {"runs": [s.label for s in specs], "results": results}, indent=2))
    return results


def _budgets(specs: Sequence[RunSpec], config: RunConfig) -> dict[str, RunConfig]:
    if config.survey.budget is not None:
        return {}
    from bathyplan.survey.runner import default_budget

    out = {}
    for name in sorted({s.scenario for s in specs if s.planner in MAP_PLANNERS}):
        out[name] = config.replace("survey", budget=default_budget(load_scenario(name), config))
    return out
