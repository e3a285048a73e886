"""Campaigns: one independent survey run per (scenario, planner, seed), resumable.

Each run is written into a private temporary folder under ``DIR/.incomplete`` and moved into
place (``DIR/SCENARIO/PLANNER/seedNNN``) by a single rename only once it is complete, so a
folder in place is always a finished run. Started again, a campaign skips finished runs and
redoes everything else; leftovers of killed runs are deleted first. A run that fails is recorded
in ``DIR/failed/`` with its error and does not stop the others.

Backends: a local process pool (one worker per core by default, one torch thread per worker),
or Ray (``ray.init()`` of a local instance, or ``address`` to join a running cluster); a seed gives
the same results on both in the ``fixed`` clock mode.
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
    progress: bool = True, backend: str = "local", address: str | None = None,
) -> list[dict[str, Any]]:
    """Run (or resume) a campaign; returns one status record per run.

    Budgets: map-based planners without a budget get their scenario's lawn-mower length,
    computed once here so every seed of a scenario shares it.

    Args:
        backend: ``local`` (process pool) or ``ray``.
        address: Ray cluster address (``ray`` backend); default start a local instance.
    """
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; choose local or ray")
    root.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(root / INCOMPLETE, ignore_errors=True)  # leftovers of killed runs
    shutil.rmtree(root / "failed", ignore_errors=True)  # failures are retried
    budgets = _budgets(specs, config)
    jobs = [(spec, budgets.get(spec.scenario, config) if spec.planner in MAP_PLANNERS
             else config) for spec in specs]
    workers = workers or os.cpu_count() or 1
    bar = tqdm(total=len(specs), unit="run", disable=not progress, desc="campaign")
    counts = {"done": 0, "skipped": 0, "failed": 0}
    results: list[dict[str, Any]] = []
    started = time.perf_counter()

    def record(result: dict[str, Any], running: int) -> None:
        results.append(result)
        counts[result["status"]] += 1
        bar.update(1)
        finished = counts["done"] + counts["failed"]
        left = len(specs) - len(results)
        eta = (time.perf_counter() - started) / finished * left / max(workers, 1) * max(
            min(workers, left), 1) if finished else float("nan")
        bar.set_postfix_str(f"done {counts['done']} skipped {counts['skipped']} running "
                            f"{running} failed {counts['failed']} left ~{eta / 60:.1f} min")

    try:
        if backend == "ray":
            _run_on_ray(jobs, root, workers, address, record)
        else:
            _run_on_pool(jobs, root, workers, record)
    finally:
        bar.close()
    (root / "campaign.json").write_text(json.dumps(
        {"runs": [s.label for s in specs], "results": results}, indent=2))
    return results


def _run_on_pool(jobs, root: Path, workers: int, record) -> None:
    pending = list(jobs)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        running = {}
        while pending or running:
            while pending and len(running) < workers:
                spec, run_config = pending.pop(0)
                running[pool.submit(run_one, spec, root, run_config)] = spec
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in finished:
                running.pop(future)
                record(future.result(), len(running))


def _run_on_ray(jobs, root: Path, workers: int, address: str | None, record) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'bathyplan[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(run_one)
        refs = [remote.remote(spec, root, run_config) for spec, run_config in jobs]
        while refs:
            done, refs = ray.wait(refs, num_returns=1)
            record(ray.get(done[0]), len(refs))
    finally:
        if started_here:
            ray.shutdown()


def _budgets(specs: Sequence[RunSpec], config: RunConfig) -> dict[str, RunConfig]:
    if config.survey.budget is not None:
        return {}
    from bathyplan.survey.runner import default_budget

    out = {}
    for name in sorted({s.scenario for s in specs if s.planner in MAP_PLANNERS}):
        out[name] = config.replace("survey", budget=default_budget(load_scenario(name), config))
    return out
