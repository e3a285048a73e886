"""Campaigns: one independent survey run per (scenario, planner, seed), resumable.

Each run is written into a private temporary folder under ``DIR/.incomplete`` and moved into
place (``DIR/SCENARIO/PLANNER/seedNNN``) by a single rename only once it is complete, so a
folder in place is always a finished run. Started again, a campaign skips finished runs made
with the same settings (their ``summary.json`` holds the sha256 of the resolved settings) and
redoes everything else; leftovers of killed runs are deleted first. A finished run made with
other settings is refused with the difference named, or redone with ``force``. A run that fails
is recorded in ``DIR/failed/`` with its error and does not stop the others.

Runs are ordered seed by seed (every scenario and planner of seed 0, then of seed 1, ...), so a
campaign stopped part-way compares the planners on the same seeds.

A campaign folder is marked (``.bathyplan-campaign``) when the campaign creates it; a folder that
is not empty and not marked is refused, so the campaign only ever deletes what it made. Workers
watch their parent and exit when it dies, so killing the campaign's main process stops them.

Backends: a local process pool (one worker per core by default, one torch thread per worker),
or Ray (a local instance, or ``address`` to join a running cluster: see
:mod:`bathyplan.experiments.ray_backend`); a seed gives the same results on both in the ``fixed``
clock mode.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
import tomllib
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
from bathyplan.registry import available_planners, needs_map, unread_sections
from bathyplan.world.scenarios import load_scenario, seabed_per_seed

INCOMPLETE = ".incomplete"
MARKER = ".bathyplan-campaign"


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


def parse_seeds(text: str) -> list[int]:
    """The seeds named by ``--seeds``: a count ``N`` (seeds 0..N-1), or a comma-separated list
    of seeds and inclusive ranges (``7-9``, ``0,3,5-6``), for running part of a campaign on
    another machine or finishing chosen seeds first.

    Raises:
        ConfigError: not of that form, a range that runs backwards, a seed named twice, or no
            seed at all.
    """
    text = text.strip()
    if text.isdigit():
        return list(range(int(text)))
    seeds: list[int] = []
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        if not first.isdigit() or (dash and not last.isdigit()):
            raise ConfigError(f"--seeds {text!r}: give a count (10), or seeds and ranges "
                              "(0,3,7-9)")
        low, high = int(first), int(last) if dash else int(first)
        if high < low:
            raise ConfigError(f"--seeds {text!r}: the range {part.strip()} runs backwards")
        seeds.extend(range(low, high + 1))
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise ConfigError(f"--seeds {text!r} names seed(s) {', '.join(map(str, repeated))} "
                          "twice")
    return seeds


def campaign_runs(scenarios: Sequence[str], planners: Sequence[str],
                  seeds: int | Sequence[int]) -> list[RunSpec]:
    """Every (scenario, planner, seed), after checking the names.

    Args:
        seeds: a count (seeds 0..seeds-1) or the seeds themselves.
    """
    known = available_planners()
    unknown = [p for p in planners if p not in known]
    if unknown:
        raise ConfigError(f"unknown planner(s) {', '.join(unknown)}; choose from "
                          f"{', '.join(known)}")
    chosen = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    if not chosen:
        raise ConfigError("--seeds must name at least one seed")
    return [RunSpec(s, p, k) for k in chosen for s in scenarios for p in planners]


def run_settings(spec: RunSpec, config: RunConfig) -> RunConfig:
    """The resolved settings of one run: the campaign's, with the run's seed."""
    return config.replace("survey", seed=spec.seed)


def finished_fingerprint(folder: Path) -> str | None:
    """The settings fingerprint of a finished run folder (``""`` if it has none, ``None`` if the
    folder is not a finished run)."""
    path = folder / "summary.json"
    if not path.is_file():
        return None
    try:
        return str(json.loads(path.read_text()).get("settings_sha256", ""))
    except (OSError, ValueError, AttributeError):
        return ""


def run_one(spec: RunSpec, root: Path, config: RunConfig, redo: bool = False
            ) -> dict[str, Any]:
    """Run one survey into a temporary folder and move it into place when complete.

    Args:
        config: the run's resolved settings (:func:`run_settings`).
        redo: replace a finished run made with other settings (else it is skipped).
    """
    import torch

    from bathyplan.survey.folders import replace_folder
    from bathyplan.survey.runner import run_to_folder, settings_fingerprint

    final = root / spec.relative
    found = finished_fingerprint(final)
    wanted = settings_fingerprint(spec.scenario, spec.planner, config)
    if found is not None and (found == wanted or not redo):
        return {"run": spec.label, "status": "skipped"}
    torch.set_num_threads(1)  # one worker per core: more threads would oversubscribe
    staging = root / INCOMPLETE / f"{spec.label.replace('/', '__')}-{uuid.uuid4().hex[:8]}"
    started = time.perf_counter()
    try:
        scenario = load_scenario(spec.scenario, seed=spec.seed)
        info = run_to_folder(scenario, spec.planner, config, staging, figures=False)
        final.parent.mkdir(parents=True, exist_ok=True)
        replace_folder(staging, final)  # renames only: never a half-written run in place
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


def _die_with_parent(parent: int) -> None:
    """Worker initialiser: exit as soon as the campaign's main process is gone (a SIGKILL of
    the main process alone would otherwise leave workers that later move runs into place)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, daemon=True, name="die-with-parent").start()


def claim_folder(root: Path, label: str = "campaign --out") -> None:
    """Create or reopen a folder marked as a campaign folder (a campaign's or an archive's).

    Args:
        label: how messages name the folder.

    Raises:
        ConfigError: ``root`` is a file, cannot be created, or is a non-empty folder that is not
            marked.
    """
    if root.exists() and not root.is_dir():
        raise ConfigError(f"{label} {root} exists and is not a folder")
    if root.is_dir() and any(root.iterdir()) and not (root / MARKER).is_file():
        raise ConfigError(f"{label} {root} is not empty and is not a campaign folder")
    try:
        root.mkdir(parents=True, exist_ok=True)
        (root / MARKER).write_text("bathyplan campaign folder\n")
    except OSError as exc:
        raise ConfigError(f"cannot create {label} {root}: {exc.strerror or exc}") from None


def prepare_folder(root: Path) -> None:
    """Create or reopen a campaign folder and delete the leftovers of its killed runs.

    Raises:
        ConfigError: see :func:`claim_folder`.
    """
    claim_folder(root)
    shutil.rmtree(root / INCOMPLETE, ignore_errors=True)  # leftovers of killed runs
    for record in (root / "failed").glob("*.json"):  # failures are retried
        record.unlink()


def settings_conflicts(jobs: Sequence[tuple[RunSpec, RunConfig]], root: Path
                       ) -> list[tuple[RunSpec, str]]:
    """Finished runs whose settings differ from the ones asked for, with the difference."""
    from bathyplan.survey.runner import settings_fingerprint

    conflicts = []
    for spec, config in jobs:
        found = finished_fingerprint(root / spec.relative)
        if found is None or found == settings_fingerprint(spec.scenario, spec.planner, config):
            continue
        conflicts.append((spec, _difference(root / spec.relative / "config.toml", config,
                                            spec.planner)))
    return conflicts


def _difference(stored: Path, config: RunConfig, planner: str) -> str:
    """The first few settings ``planner`` reads that differ between a run's ``config.toml``
    and ``config``."""
    try:
        old = tomllib.loads(stored.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return "its config.toml cannot be read"
    changes = []
    unread = unread_sections(planner)
    for section, values in config.to_dict().items():
        if section in unread:
            continue
        before = old.get(section, {})
        for key in sorted(set(values) | set(before)):
            if before.get(key) != values.get(key):
                changes.append(f"{section}.{key} {before.get(key, 'unset')} -> "
                               f"{values.get(key, 'unset')}")
    return ", ".join(changes[:3]) or "made by an older bathyplan (no settings fingerprint)"


def run_campaign(
    specs: Sequence[RunSpec], root: Path, config: RunConfig, workers: int | None = None,
    progress: bool = True, backend: str = "local", address: str | None = None,
    force: bool = False,
) -> list[dict[str, Any]]:
    """Run (or resume) a campaign; returns one status record per run.

    Budgets: map-based planners without a budget get their scenario's lawn-mower length,
    computed once here so every seed of a scenario shares it.

    Args:
        backend: ``local`` (process pool) or ``ray``.
        address: Ray cluster address (``ray`` backend); default start a local instance.
        force: redo finished runs made with other settings (else they are refused).

    Raises:
        ConfigError: finished runs differ in their settings (without ``force``), or the folder
            is not a campaign folder.
    """
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; choose local or ray")
    budgets = _budgets(specs, config)
    jobs = [(spec, run_settings(spec, budgets.get((spec.scenario, spec.seed), config)
                                if needs_map(spec.planner) else config)) for spec in specs]
    conflicts = settings_conflicts(jobs, root) if root.is_dir() else []
    if conflicts and not force:
        spec, difference = conflicts[0]
        raise ConfigError(
            f"campaign {root}: {len(conflicts)} finished run(s) were made with other settings "
            f"({spec.label}: {difference}); give --force to redo them, or another --out")
    prepare_folder(root)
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
        eta = "not known until a run finishes"
        if finished:
            per_run = (time.perf_counter() - started) / finished
            eta = f"~{per_run * left / max(workers, 1) * max(min(workers, left), 1) / 60:.1f} min"
        bar.set_postfix_str(f"done {counts['done']} skipped {counts['skipped']} running "
                            f"{running} failed {counts['failed']} left {eta}")

    try:
        if backend == "ray":
            from bathyplan.experiments.ray_backend import run_on_ray

            run_on_ray(run_one, jobs, root, workers, address, record, force)
        else:
            _run_on_pool(jobs, root, workers, record, force)
    finally:
        bar.close()
    (root / "campaign.json").write_text(json.dumps(
        {"runs": [s.label for s in specs], "results": results}, indent=2))
    return results


def _run_on_pool(jobs, root: Path, workers: int, record, force: bool) -> None:
    pending = list(jobs)
    with ProcessPoolExecutor(max_workers=workers, initializer=_die_with_parent,
                             initargs=(os.getpid(),)) as pool:
        running: dict[Any, Any] = {}
        try:
            while pending or running:
                while pending and len(running) < workers:
                    spec, run_config = pending.pop(0)
                    running[pool.submit(run_one, spec, root, run_config, force)] = spec
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in finished:
                    running.pop(future)
                    record(future.result(), len(running))
        except KeyboardInterrupt:
            # Stop the runs in flight now rather than let them finish: the executor has no
            # public way to, so its worker processes are killed. Their staging folders are
            # deleted when the campaign is resumed.
            for process in list(getattr(pool, "_processes", {}).values()):
                process.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _budgets(specs: Sequence[RunSpec], config: RunConfig
             ) -> dict[tuple[str, int], RunConfig]:
    """The settings of each (scenario, seed) with the budget resolved: the lawn-mower's length
    on that seed's seabed (a procedural scenario draws a new seabed per seed, and its
    lawn-mower's length with it; a real one is the same seabed for every seed)."""
    if config.survey.budget is not None:
        return {}
    from bathyplan.survey.runner import default_budget

    seabeds: dict[tuple[str, int | None], RunConfig] = {}
    out = {}
    for name, seed in sorted({(s.scenario, s.seed) for s in specs if needs_map(s.planner)}):
        seabed = (name, seed if seabed_per_seed(name) else None)
        if seabed not in seabeds:
            seabeds[seabed] = config.replace(
                "survey", budget=default_budget(load_scenario(name, seed=seed), config))
        out[name, seed] = seabeds[seabed]
    return out
