"""The survey loop: drives the vehicle along the planner's paths on a simulated clock.

Time advances in whole pings (``1 / ping_rate`` s, ``speed / ping_rate`` m). The loop works in
vectorised chunks of pings: it samples the estimated poses along the current path, propagates the
navigation drift, casts the pings against the ground truth from the true poses and stores the
beams. When less than ``replan_distance`` of path remains it asks the planner for the next path,
which starts at the end pose of the current one, so the vehicle never stops and the path has no
gap. The survey ends when the planner has no more paths or the distance budget is spent.

The planner, the map and the beams sit in a :class:`~bathyplan.survey.live.LiveSession`, the
object a real vehicle would talk to; the loop plays the vehicle. After each chunk it hands the
session the chunk's beams, calls the observers' ``before_training`` (if they have one), has the
session train the map for the chunk's duration, then calls the observers. ``chunks.csv`` (when
``chunk_log`` is given) records each chunk's end, so a replay through a session can feed the
same beams in the same batches (``examples/replay_run.py``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bathyplan.config import RunConfig
from bathyplan.planners.base import Planner
from bathyplan.survey.coverage import CoverageTracker
from bathyplan.survey.live import LiveSession, fixed_clock_deadline
from bathyplan.world.navigation import DriftSimulator
from bathyplan.world.scenarios import Scenario
from bathyplan.world.sonar import Beams, BeamStore, Multibeam
from bathyplan.world.vehicle import DubinsPath

TRAJECTORY_FIELDS = (
    "time", "distance", "beams",
    "est_x", "est_y", "est_yaw", "true_x", "true_y", "true_yaw",
    "cov_xx", "cov_xy", "cov_yy", "cov_yawyaw",
)


@dataclass
class ChunkEvent:
    """What one chunk of pings produced, for observers (the online map, metrics).

    Attributes:
        beams: the chunk's new beams.
        time: simulated time at the end of the chunk, s.
        distance: distance travelled at the end of the chunk, m.
        duration: simulated seconds the chunk spans.
        coverage: share of the area swept so far.
    """

    beams: Beams
    time: float
    distance: float
    duration: float
    coverage: float


@dataclass
class SurveyResult:
    """Everything a survey produced.

    Attributes:
        trajectory: arrays keyed by :data:`TRAJECTORY_FIELDS`, at the trajectory rate.
        beams: all stored beams.
        plans: each plan's record, in order, with the time and distance it was made at, and
            what flying it achieved (``flown_m``, ``swept_m2_per_m``: new seabed per metre).
        paths: the planned paths, in order.
        distance, duration: distance travelled (m) and simulated time (s).
        coverage: final share of area cells swept by a swath.
        end_reason: ``"pattern complete"`` or ``"budget reached"``.
        wall_time: seconds the simulation took.
    """

    trajectory: dict[str, np.ndarray]
    beams: BeamStore
    plans: list[dict[str, Any]]
    paths: list[DubinsPath]
    distance: float
    duration: float
    coverage: float
    end_reason: str
    wall_time: float
    coverage_grid: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0), bool))


class _TrajectoryLog:
    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {name: [] for name in TRAJECTORY_FIELDS}

    def add(self, **columns: np.ndarray) -> None:
        for name, values in columns.items():
            self.rows[name].append(np.asarray(values))

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: (np.concatenate(parts) if parts else np.zeros(0))
                for name, parts in self.rows.items()}


CHUNK_FIELDS = ("pings_end", "beams_end", "duration_s")


def run_survey(
    scenario: Scenario,
    planner: Planner | LiveSession,
    config: RunConfig,
    progress: bool = False,
    expected_distance: float | None = None,
    observers: list[Callable[[ChunkEvent], None]] | None = None,
    stop_every: float | None = None,
    plan_log: Path | None = None,
    chunk_log: Path | None = None,
) -> SurveyResult:
    """Simulate a survey.

    Args:
        scenario: seabed, area and start pose.
        planner: proposes the paths: a session (with its map), or a planner that needs none.
        config: vehicle, sonar, drift and loop settings; ``config.survey.seed`` seeds everything.
        progress: show a progress bar on stderr.
        expected_distance: the progress bar's total, m (default: the budget, if any).
        observers: called after every chunk of pings with its :class:`ChunkEvent`.
        stop_every: chunks end at every multiple of this distance (m), so that observers see
            the survey exactly at those distances (metric checkpoints).
        plan_log: a JSON-lines file that each plan's record is appended to as it is made.
        chunk_log: a CSV file of each chunk's end (:data:`CHUNK_FIELDS`), for replays.

    Returns:
        The survey's trajectories, beams, plans and summary numbers.
    """
    wall_start = time.perf_counter()
    cfg = config.survey
    rng = np.random.default_rng(cfg.seed)
    dt = 1.0 / config.sonar.ping_rate
    ds = config.vehicle.speed * dt
    budget = math.inf if cfg.budget is None else cfg.budget
    budget_pings = math.inf if cfg.budget is None else math.ceil(cfg.budget / ds - 1e-9)
    chunk_pings = max(1, round(cfg.chunk_duration * config.sonar.ping_rate))
    trajectory_stride = max(1, round(config.sonar.ping_rate / cfg.trajectory_rate))

    session = planner if isinstance(planner, LiveSession) else LiveSession(scenario.area, planner)
    planner = session.planner
    drift = DriftSimulator(config.navigation, config.vehicle.speed, rng)
    sonar = Multibeam(config.sonar, scenario.bathymetry, config.vehicle.depth, rng)
    store = session.beams
    coverage = CoverageTracker(scenario.bathymetry, scenario.area, ds)
    log = _TrajectoryLog()
    plans: list[dict[str, Any]] = []
    paths: list[DubinsPath] = []
    observers = observers or []

    pings_done = 0
    sim_time = 0.0

    def request_plan(start_pose, time_available: float) -> DubinsPath | None:
        t0 = time.perf_counter()
        if cfg.clock == "wall":
            deadline = t0 + time_available / cfg.hardware_factor
        else:
            deadline = fixed_clock_deadline(time_available, cfg.fixed_plan_time)
        plan = session.next_path(start_pose, deadline, distance=pings_done * ds, time_s=sim_time,
                                 remaining_budget=budget - pings_done * ds)
        elapsed = time.perf_counter() - t0
        if plan is None:
            return None
        if plan.path.length < ds:
            raise RuntimeError(f"planner {planner.name!r} returned a path of "
                               f"{plan.path.length:.3g} m, shorter than one ping step")
        record = {"index": len(plans), "time": round(sim_time, 3),
                  "distance": round(pings_done * ds, 3),
                  "start": [round(v, 4) for v in (start_pose.x, start_pose.y, start_pose.yaw)],
                  "path_length": round(plan.path.length, 3), **plan.record}
        record["time_available_s"] = round(time_available, 3) if math.isfinite(
            time_available) else None
        if cfg.clock == "wall" and elapsed * cfg.hardware_factor > time_available:
            record["late_s"] = round(elapsed * cfg.hardware_factor - time_available, 3)
        plans.append(record)
        paths.append(plan.path)
        return plan.path

    # Each plan's line is written once its path has been flown (or the survey ended), with
    # the new seabed it swept, so the log is complete line by line even if the run dies.
    area_m2 = scenario.area.size_m2
    flown: dict[str, Any] = {"index": 0, "distance": 0.0, "coverage": 0.0}

    def close_plan(distance: float, fraction: float) -> None:
        k = flown["index"]
        if k >= len(plans):
            return
        length = distance - flown["distance"]
        plans[k]["flown_m"] = round(length, 3)
        plans[k]["swept_m2_per_m"] = round(
            (fraction - flown["coverage"]) * area_m2 / length, 4) if length > 0 else 0.0
        if plan_log is not None:
            with plan_log.open("a") as fh:
                fh.write(json.dumps(plans[k]) + "\n")
        flown.update(index=k + 1, distance=distance, coverage=fraction)

    current = request_plan(scenario.start, math.inf)  # before the survey: no time limit
    if current is None:
        raise RuntimeError(f"planner {planner.name!r} returned no path from the start pose")
    pending: DubinsPath | None = None
    planner_done = False
    s_on_path = 0.0
    end_reason = "pattern complete"
    total = expected_distance or cfg.budget
    bar = tqdm(total=round(total) if total else None, unit="m", disable=not progress,
               desc=f"{planner.name} survey", dynamic_ncols=True,
               bar_format=("{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total} m "
                           "[{elapsed}<{remaining}{postfix}]") if total else
                          "{desc}: {n:.0f} m [{elapsed}{postfix}]")
    chunk_file = chunk_log.open("w") if chunk_log is not None else None
    if chunk_file is not None:
        chunk_file.write(",".join(CHUNK_FIELDS) + "\n")
    try:
        while True:
            remaining_on_path = current.length - s_on_path
            if pending is None and not planner_done and remaining_on_path <= cfg.replan_distance:
                pending = request_plan(current.end, remaining_on_path / config.vehicle.speed)
                planner_done = pending is None
            if remaining_on_path <= 1e-9:
                if pending is None:
                    break
                close_plan(pings_done * ds, coverage.fraction)
                s_on_path -= current.length
                current, pending = pending, None
                continue
            pings_to_end = math.ceil((remaining_on_path - 1e-9) / ds)
            pings_to_replan = (math.ceil((remaining_on_path - cfg.replan_distance) / ds)
                               if pending is None and not planner_done else math.inf)
            pings_to_stop = math.inf
            if stop_every:
                next_stop = (math.floor(pings_done * ds / stop_every + 1e-9) + 1) * stop_every
                pings_to_stop = max(1, math.ceil(next_stop / ds - 1e-9) - pings_done)
            n = int(min(chunk_pings, pings_to_end, max(pings_to_replan, 1),
                        budget_pings - pings_done, pings_to_stop))
            if n <= 0:
                end_reason = "budget reached"
                break
            s = s_on_path + ds * np.arange(n)
            navigation = drift.propagate(current.sample(s), dt)
            beams = sonar.ping(navigation)
            session.add_beams(beams.x, beams.y, beams.z, beams.omega)
            coverage.add(beams.true_xy, beams.pings)

            ping_ids = pings_done + np.arange(n)
            keep = ping_ids % trajectory_stride == 0
            if keep.any():
                cov = navigation.covariance[keep]
                beams_before = np.searchsorted(beams.pings, np.nonzero(keep)[0])
                log.add(time=ping_ids[keep] * dt, distance=ping_ids[keep] * ds,
                        beams=len(store) - len(beams) + beams_before,
                        est_x=navigation.estimated[keep, 0], est_y=navigation.estimated[keep, 1],
                        est_yaw=navigation.estimated[keep, 2], true_x=navigation.true[keep, 0],
                        true_y=navigation.true[keep, 1], true_yaw=navigation.true[keep, 2],
                        cov_xx=cov[:, 0, 0], cov_xy=cov[:, 0, 1], cov_yy=cov[:, 1, 1],
                        cov_yawyaw=cov[:, 2, 2])
            pings_done += n
            sim_time = pings_done * dt
            s_on_path += n * ds
            event = ChunkEvent(beams, sim_time, pings_done * ds, n * dt, coverage.fraction)
            for observer in observers:
                if hasattr(observer, "before_training"):
                    observer.before_training(event)
            session.train_for(n * dt)
            for observer in observers:
                observer(event)
            if chunk_file is not None:
                chunk_file.write(f"{pings_done},{len(store)},{n * dt!r}\n")
            if bar.total is not None and bar.n + n * ds > bar.total:
                bar.total = math.ceil(bar.n + n * ds)
            bar.update(n * ds)
            bar.set_postfix_str(f"beams {len(store):,} cov {100 * coverage.fraction:.1f}%",
                                refresh=False)
            if pings_done >= budget_pings:
                end_reason = "budget reached"
                break
    finally:
        bar.close()
        if chunk_file is not None:
            chunk_file.close()
    close_plan(pings_done * ds, coverage.fraction)
    while flown["index"] < len(plans):  # planned but never flown (the budget ran out)
        close_plan(pings_done * ds, coverage.fraction)

    return SurveyResult(
        trajectory=log.arrays(), beams=store, plans=plans, paths=paths,
        distance=pings_done * ds, duration=sim_time, coverage=coverage.fraction,
        end_reason=end_reason, wall_time=time.perf_counter() - wall_start,
        coverage_grid=coverage.covered & coverage.area_mask,
    )
