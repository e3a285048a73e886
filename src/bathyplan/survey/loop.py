"""The survey loop: drives the vehicle along the planner's paths on a simulated clock.

Time advances in whole pings (``1 / ping_rate`` s, ``speed / ping_rate`` m). The loop works in
vectorised chunks of pings: it samples the estimated poses along the current path, propagates the
navigation drift, casts the pings against the ground truth from the true poses and stores the
beams. When less than ``replan_distance`` of path remains it asks the planner for the next path,
which starts at the end pose of the current one, so the vehicle never stops and the path has no
gap. The survey ends when the planner has no more paths or the distance budget is spent.

The planner, the map and the beams sit in a :class:`~bathyplan.survey.live.LiveSession`, the
object a real vehicle would talk to; :class:`SurveyLoop` plays the vehicle. After each chunk it
hands the session the chunk's beams, calls the observers' ``before_training`` (if they have
one), has the session train the map for the chunk's duration, then calls the observers. The
progress bar (:class:`ProgressBar`), the plan log (:class:`PlanLog`), the chunk log
(:class:`ChunkLog`: each chunk's end, so a replay through a session can feed the same beams in
the same batches, ``examples/replay_run.py``) and the map's metrics
(:class:`~bathyplan.survey.mapping.SurveyMapper`) are such observers.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bathyplan.config import RunConfig
from bathyplan.planners.base import Planner
from bathyplan.registry import make_sonar
from bathyplan.survey.coverage import CoverageTracker
from bathyplan.survey.live import LiveSession, fixed_clock_deadline
from bathyplan.world.navigation import DriftSimulator
from bathyplan.world.scenarios import Scenario
from bathyplan.world.sonar import Beams, BeamStore, Sonar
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
        pings_total, beams_total: pings flown and beams stored so far.
    """

    beams: Beams
    time: float
    distance: float
    duration: float
    coverage: float
    pings_total: int = 0
    beams_total: int = 0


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
        cpu_time: CPU seconds this process spent on it (all its threads): on a shared machine,
            what the work cost whatever else ran beside it.
        wall_times: where they went, s: ``planning`` (the planner's calls), ``training`` (the
            map's training steps) and ``observers`` (metrics against the ground truth,
            checkpoints, logs: work a vehicle would not do); the rest is the simulated
            vehicle, navigation and sonar.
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
    cpu_time: float
    wall_times: dict[str, float] = field(default_factory=dict)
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


class ProgressBar:
    """Observer: a tqdm bar of the distance flown, with the beams and coverage so far."""

    def __init__(self, name: str, total: float | None, enabled: bool = True) -> None:
        self._bar = tqdm(total=round(total) if total else None, unit="m", disable=not enabled,
                         desc=f"{name} survey", dynamic_ncols=True,
                         bar_format=("{desc}: {percentage:3.0f}%|{bar}| {n:.0f}/{total} m "
                                     "[{elapsed}<{remaining}{postfix}]") if total else
                         "{desc}: {n:.0f} m [{elapsed}{postfix}]")
        self._distance = 0.0

    def __call__(self, event: ChunkEvent) -> None:
        step = event.distance - self._distance
        self._distance = event.distance
        if self._bar.total is not None and self._bar.n + step > self._bar.total:
            self._bar.total = math.ceil(self._bar.n + step)
        self._bar.update(step)
        self._bar.set_postfix_str(f"beams {event.beams_total:,} cov "
                                  f"{100 * event.coverage:.1f}%", refresh=False)

    def close(self) -> None:
        self._bar.close()


class PlanLog:
    """Observer: appends each plan's record to a JSON-lines file once its path is flown, so the
    log is complete line by line even if the run dies."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, event: ChunkEvent) -> None:
        """Chunks are not logged here."""

    def plan_flown(self, record: dict[str, Any]) -> None:
        with self.path.open("a") as fh:
            fh.write(json.dumps(record) + "\n")


class ChunkLog:
    """Observer: each chunk's end (:data:`CHUNK_FIELDS`) as CSV, what a replay needs."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("w")
        self._file.write(",".join(CHUNK_FIELDS) + "\n")

    def __call__(self, event: ChunkEvent) -> None:
        self._file.write(f"{event.pings_total},{event.beams_total},{event.duration!r}\n")

    def close(self) -> None:
        self._file.close()


class SurveyLoop:
    """The simulated vehicle: flies the session's paths ping by ping, in chunks.

    Observers are called with each chunk's :class:`ChunkEvent` after the map has trained on it;
    an observer may also have ``before_training(event)`` (called once the chunk's beams reached
    the map, before its training), ``plan_flown(record)`` (a plan's record once its path is
    flown, with ``flown_m`` and ``swept_m2_per_m``) and ``close()`` (at the end, even after an
    error).

    Args:
        scenario: seabed, area and start pose.
        session: the planner, the map and the beams (:class:`~bathyplan.survey.live.LiveSession`).
        config: vehicle, sonar, drift and loop settings; ``config.survey.seed`` seeds everything.
        observers: see above.
        stop_every: chunks end at every multiple of this distance (m), so that observers see
            the survey exactly at those distances (metric checkpoints).
        sonar: what the vehicle pings with (default: ``[sonar] model`` from the registry).
    """

    def __init__(self, scenario: Scenario, session: LiveSession, config: RunConfig,
                 observers: list[Any] | None = None, stop_every: float | None = None,
                 sonar: Sonar | None = None) -> None:
        self.scenario = scenario
        self.session = session
        self.config = config
        self.observers = list(observers or [])
        self.stop_every = stop_every
        cfg = config.survey
        self._rng = np.random.default_rng(cfg.seed)
        self.dt = 1.0 / config.sonar.ping_rate
        self.ds = config.vehicle.speed * self.dt
        self.budget = math.inf if cfg.budget is None else cfg.budget
        self._budget_pings = math.inf if cfg.budget is None else math.ceil(
            cfg.budget / self.ds - 1e-9)
        self._chunk_pings = max(1, round(cfg.chunk_duration * config.sonar.ping_rate))
        self._trajectory_stride = max(1, round(config.sonar.ping_rate / cfg.trajectory_rate))
        self._drift = DriftSimulator(config.navigation, config.vehicle.speed, self._rng)
        self._sonar = sonar if sonar is not None else make_sonar(scenario, config)
        self._coverage = CoverageTracker(scenario.bathymetry, scenario.area, self.ds)
        self._log = _TrajectoryLog()
        self.plans: list[dict[str, Any]] = []
        self.paths: list[DubinsPath] = []
        self.pings = 0
        self.wall_times = {"planning": 0.0, "training": 0.0, "observers": 0.0}
        # Plans closed so far, and the distance and coverage when the last one was closed.
        self._closed = 0
        self._closed_at = (0.0, 0.0)

    @property
    def distance(self) -> float:
        """Distance flown so far, m."""
        return self.pings * self.ds

    def run(self) -> SurveyResult:
        """Fly until the planner has no more paths or the budget is spent."""
        wall_start, cpu_start = time.perf_counter(), time.process_time()
        try:
            end_reason = self._fly()
        finally:
            for observer in self.observers:
                if hasattr(observer, "close"):
                    observer.close()
        coverage = self._coverage
        return SurveyResult(
            trajectory=self._log.arrays(), beams=self.session.beams, plans=self.plans,
            paths=self.paths, distance=self.distance, duration=self.pings * self.dt,
            coverage=coverage.fraction, end_reason=end_reason,
            wall_time=time.perf_counter() - wall_start, wall_times=dict(self.wall_times),
            cpu_time=time.process_time() - cpu_start, coverage_grid=coverage.covered & coverage.area_mask)

    def _fly(self) -> str:
        cfg = self.config.survey
        current = self._request_plan(self.scenario.start, math.inf)  # before: no time limit
        if current is None:
            raise RuntimeError(f"planner {self.session.planner.name!r} returned no path from "
                               f"the start pose")
        pending: DubinsPath | None = None
        planner_done = False
        s_on_path = 0.0
        end_reason = "pattern complete"
        while True:
            remaining_on_path = current.length - s_on_path
            if pending is None and not planner_done and remaining_on_path <= cfg.replan_distance:
                pending = self._request_plan(current.end,
                                             remaining_on_path / self.config.vehicle.speed)
                planner_done = pending is None
            if remaining_on_path <= 1e-9:
                if pending is None:
                    break
                self._close_plan()
                s_on_path -= current.length
                current, pending = pending, None
                continue
            pings_to_end = math.ceil((remaining_on_path - 1e-9) / self.ds)
            pings_to_replan = (math.ceil((remaining_on_path - cfg.replan_distance) / self.ds)
                               if pending is None and not planner_done else math.inf)
            pings_to_stop = math.inf
            if self.stop_every:
                next_stop = (math.floor(self.distance / self.stop_every + 1e-9) + 1) \
                    * self.stop_every
                pings_to_stop = max(1, math.ceil(next_stop / self.ds - 1e-9) - self.pings)
            n = int(min(self._chunk_pings, pings_to_end, max(pings_to_replan, 1),
                        self._budget_pings - self.pings, pings_to_stop))
            if n <= 0:
                end_reason = "budget reached"
                break
            self._chunk(current, s_on_path, n)
            s_on_path += n * self.ds
            if self.pings >= self._budget_pings:
                end_reason = "budget reached"
                break
        self._close_plan()
        while self._closed < len(self.plans):  # planned, never flown (budget ran out)
            self._close_plan()
        return end_reason

    def _chunk(self, path: DubinsPath, s_on_path: float, n: int) -> None:
        """Fly n pings along ``path`` from arc length ``s_on_path``."""
        dt, ds = self.dt, self.ds
        navigation = self._drift.propagate(path.sample(s_on_path + ds * np.arange(n)), dt)
        beams = self._sonar.ping(navigation, self._rng)
        self.session.add_beams(beams.x, beams.y, beams.z, beams.omega)
        self._coverage.add(beams.true_xy, beams.pings)
        stored = len(self.session.beams)
        ping_ids = self.pings + np.arange(n)
        keep = ping_ids % self._trajectory_stride == 0
        if keep.any():
            cov = navigation.covariance[keep]
            beams_before = np.searchsorted(beams.pings, np.nonzero(keep)[0])
            self._log.add(time=ping_ids[keep] * dt, distance=ping_ids[keep] * ds,
                          beams=stored - len(beams) + beams_before,
                          est_x=navigation.estimated[keep, 0],
                          est_y=navigation.estimated[keep, 1],
                          est_yaw=navigation.estimated[keep, 2], true_x=navigation.true[keep, 0],
                          true_y=navigation.true[keep, 1], true_yaw=navigation.true[keep, 2],
                          cov_xx=cov[:, 0, 0], cov_xy=cov[:, 0, 1], cov_yy=cov[:, 1, 1],
                          cov_yawyaw=cov[:, 2, 2])
        self.pings += n
        event = ChunkEvent(beams, self.pings * dt, self.distance, n * dt,
                           self._coverage.fraction, self.pings, stored)
        t0 = time.perf_counter()
        for observer in self.observers:
            if hasattr(observer, "before_training"):
                observer.before_training(event)
        t1 = time.perf_counter()
        self.session.train_for(n * dt)
        t2 = time.perf_counter()
        for observer in self.observers:
            observer(event)
        self.wall_times["observers"] += (t1 - t0) + (time.perf_counter() - t2)
        self.wall_times["training"] += t2 - t1

    def _request_plan(self, start_pose, time_available: float) -> DubinsPath | None:
        cfg = self.config.survey
        t0 = time.perf_counter()
        if cfg.clock == "wall":
            deadline = t0 + time_available / cfg.hardware_factor
        else:
            deadline = fixed_clock_deadline(time_available, cfg.fixed_plan_time)
        sim_time = self.pings * self.dt
        plan = self.session.next_path(start_pose, deadline, distance=self.distance,
                                      time_s=sim_time,
                                      remaining_budget=self.budget - self.distance)
        elapsed = time.perf_counter() - t0
        self.wall_times["planning"] += elapsed
        if plan is None:
            return None
        if plan.path.length < self.ds:
            raise RuntimeError(f"planner {self.session.planner.name!r} returned a path of "
                               f"{plan.path.length:.3g} m, shorter than one ping step")
        record = {"index": len(self.plans), "time": round(sim_time, 3),
                  "distance": round(self.distance, 3),
                  "start": [round(v, 4) for v in (start_pose.x, start_pose.y, start_pose.yaw)],
                  "path_length": round(plan.path.length, 3), **plan.record}
        record["time_available_s"] = round(time_available, 3) if math.isfinite(
            time_available) else None
        if cfg.clock == "wall" and elapsed * cfg.hardware_factor > time_available:
            record["late_s"] = round(elapsed * cfg.hardware_factor - time_available, 3)
        self.plans.append(record)
        self.paths.append(plan.path)
        return plan.path

    def _close_plan(self) -> None:
        """The oldest plan not yet closed has been flown: what it achieved, to the observers."""
        if self._closed >= len(self.plans):
            return
        fraction = self._coverage.fraction
        distance, coverage = self._closed_at
        length = self.distance - distance
        record = self.plans[self._closed]
        record["flown_m"] = round(length, 3)
        record["swept_m2_per_m"] = round(
            (fraction - coverage) * self.scenario.area.size_m2 / length, 4) if length > 0 else 0.0
        t0 = time.perf_counter()
        for observer in self.observers:
            if hasattr(observer, "plan_flown"):
                observer.plan_flown(record)
        self.wall_times["observers"] += time.perf_counter() - t0
        self._closed += 1
        self._closed_at = (self.distance, fraction)


def run_survey(
    scenario: Scenario,
    planner: Planner | LiveSession,
    config: RunConfig,
    progress: bool = False,
    expected_distance: float | None = None,
    observers: list[Any] | None = None,
    stop_every: float | None = None,
    plan_log: Path | None = None,
    chunk_log: Path | None = None,
) -> SurveyResult:
    """Simulate a survey: a :class:`SurveyLoop` with the usual observers.

    Args:
        scenario: seabed, area and start pose.
        planner: proposes the paths: a session (with its map), or a planner that needs none.
        config: vehicle, sonar, drift and loop settings; ``config.survey.seed`` seeds everything.
        progress: show a progress bar on stderr.
        expected_distance: the progress bar's total, m (default: the budget, if any).
        observers: see :class:`SurveyLoop`.
        stop_every: chunks end at every multiple of this distance (m).
        plan_log: a JSON-lines file that each plan's record is appended to once it is flown.
        chunk_log: a CSV file of each chunk's end (:data:`CHUNK_FIELDS`), for replays.

    Returns:
        The survey's trajectories, beams, plans and summary numbers.
    """
    session = planner if isinstance(planner, LiveSession) else LiveSession(scenario.area, planner)
    watchers: list[Any] = list(observers or [])
    if plan_log is not None:
        watchers.append(PlanLog(plan_log))
    if chunk_log is not None:
        watchers.append(ChunkLog(chunk_log))
    watchers.append(ProgressBar(session.planner.name, expected_distance or config.survey.budget,
                                enabled=progress))
    return SurveyLoop(scenario, session, config, watchers, stop_every).run()
