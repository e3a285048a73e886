"""Train a finished run's map again on the same beams, with other map settings, and score it.

    python examples/refit_run.py RUNS/sh2007-10ha/nonmyopic/seed008 --out refit/ \
        --map training_loss=gpytorch

The path stays the run's: its beams (``beams.npz``) reach a new map in the batches the survey
recorded (``chunks.csv``), each batch followed by its training steps, and the map is scored at the
run's checkpoints as the survey scored it (``metrics.csv`` in ``--out``, with the run's coverage).
This separates what a path left to map from what the map made of it: two runs whose final RMSE
differ can be told apart by refitting one's path with the other's map settings.

``--trace STEP`` writes ``trace.csv`` in ``--out``: from training step STEP on, after every step,
the loss, the noise and lengthscale, the largest move of an inducing point in that step, the
least distance between two of them, the least eigenvalue of K_uu (over the output scale) and
the largest of the whitened variational covariance. Checkpoints see the parameters' moving
average, which hides a collapse that lasts tens of steps (docs/design.md, "Training
excursions"); the trace sees the iterate.

``--map-seed`` trains the same map from another seed (its initial inducing points and its
minibatches): how much a map of the same beams varies by chance alone.

``--until METRES`` stops after the last batch that ends within METRES of the start (a part of
a long run, e.g. the opening round, whose path no map changes), and ``--save-map`` writes the
refitted map's state (``map.pt`` in ``--out``, ``OnlineMap.save``) for a later look at it.

Without ``--map`` or ``--map-seed`` the refit repeats the survey's map (the ``fixed`` clock trains it the same
number of steps on the same minibatches): the script then exits with status 1 if its
``metrics.csv`` differs from the run's (from its first rows, with ``--until``), since the
comparison would mean nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tomllib
from pathlib import Path

import numpy as np
import torch

from bathyplan.errors import BathyplanError, ConfigError
from bathyplan.map.posterior import matern52
from bathyplan.map.svgp import OnlineMap
from bathyplan.registry import make_map
from bathyplan.survey.evaluate import load_run_scenario
from bathyplan.survey.live import LiveSession
from bathyplan.survey.loop import ChunkEvent
from bathyplan.survey.mapping import SurveyMapper, read_metrics, write_metrics
from bathyplan.survey.outputs import read_recorded_beams
from bathyplan.world.sonar import Beams


def map_overrides(pairs: list[str], current: object) -> dict[str, object]:
    """``[map]`` settings from ``KEY=VALUE`` strings, each VALUE read as TOML (a bare word as a
    string), checked against the fields of ``current`` (a dataclass)."""
    names = {f.name for f in dataclasses.fields(current)}  # type: ignore[arg-type]
    overrides: dict[str, object] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or key not in names:
            raise ConfigError(f"--map {pair!r}: expected KEY=VALUE with KEY one of "
                              f"{', '.join(sorted(names))}")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        overrides[key] = value
    return overrides


TRACE_COLUMNS = ("step", "loss", "noise_sigma_m", "lengthscale_m", "largest_move_m",
                 "least_gap_m", "kuu_least_eigenvalue", "covariance_largest_eigenvalue")


class StepTrace:
    """A :attr:`OnlineMap.step_observer` that records :data:`TRACE_COLUMNS` from step ``start``
    on (rows of floats in :attr:`rows`)."""

    def __init__(self, start: int) -> None:
        self.start = start
        self.rows: list[list[float]] = []
        self._previous: torch.Tensor | None = None

    def __call__(self, online: OnlineMap) -> None:
        strategy = online.model.variational_strategy
        points = strategy.inducing_points.detach().double()
        previous, self._previous = self._previous, points.clone()
        if online.steps < self.start:
            return
        kernel = online.model.covar_module
        lengthscale, outputscale = float(kernel.base_kernel.lengthscale), float(kernel.outputscale)
        kuu = matern52(points, points, lengthscale, outputscale)
        gaps = torch.cdist(points, points).fill_diagonal_(math.inf)
        factor = torch.tril(strategy._variational_distribution.chol_variational_covar.detach())
        factor = factor.double()
        move = 0.0 if previous is None else float((points - previous).abs().max()) * online.scale
        self.rows.append([
            online.steps, online.last_loss,
            math.sqrt(float(online.likelihood.noise[0])) * online.output_scale,
            lengthscale * online.scale, move,
            float(gaps.min()) * online.scale,
            float(torch.linalg.eigvalsh(kuu).min()) / outputscale,
            float(torch.linalg.eigvalsh(factor @ factor.mT).max())])


def refit(run_dir: Path, overrides: dict[str, object], map_seed: int | None = None,
          trace: StepTrace | None = None, until: float = math.inf, save_map: Path | None = None
          ) -> tuple[np.ndarray, dict[str, int]]:
    """The refitted map's metric table (the rows of ``metrics.csv``) and its map events.

    Args:
        map_seed: seeds the map's initialisation and minibatches (default: the run's seed, as
            the survey seeded it).
        trace: observes every training step (``--trace``).
        until: stop after the last batch that ends within this many metres (``--until``);
            the table then ends at the last checkpoint before it, with no final row.
        save_map: where to write the refitted map's state at the end (``--save-map``).
    """
    scenario, config = load_run_scenario(run_dir)
    config = dataclasses.replace(config, map=dataclasses.replace(config.map, **overrides))
    if config.survey.clock != "fixed":
        raise ConfigError(f"{run_dir} ran on the {config.survey.clock} clock: its training "
                          f"steps depended on the host, so a refit cannot repeat them")
    online_map = make_map(scenario, config,
                          seed=config.survey.seed if map_seed is None else map_seed)
    if trace is not None:
        if not isinstance(online_map, OnlineMap):
            raise ConfigError("--trace needs the svgp-ui map")
        online_map.step_observer = trace
    session = LiveSession(scenario.area, planner=None, online_map=online_map)  # type: ignore[arg-type]
    mapper = SurveyMapper(scenario, online_map, config.metrics)
    original = read_metrics(run_dir / "metrics.csv")

    beams = read_recorded_beams(run_dir)
    dt = 1.0 / config.sonar.ping_rate
    ds = config.vehicle.speed * dt
    first = 0
    for pings, last, duration in beams.chunks:
        x, y, z, omega = (a[first:last] for a in (beams.x, beams.y, beams.z, beams.omega))
        session.add_beams(x, y, z, omega)
        distance = pings * ds
        if distance > until:
            break
        k = int(np.argmin(np.abs(original["distance_m"] - distance)))
        coverage = float(original["coverage"][k]) if abs(original["distance_m"][k] - distance) \
            < 1e-2 else float("nan")
        event = ChunkEvent(Beams(x=x, y=y, z=z, omega=omega, true_xy=np.empty((0, 2)),
                                 pings=np.empty(0, np.int64)),
                           pings * dt, distance, duration, coverage, pings, last)
        first = last
        mapper.before_training(event)
        session.train_for(duration)
        mapper(event)
    else:
        mapper.finish(float(original["distance_m"][-1]), float(original["time_s"][-1]),
                      float(original["coverage"][-1]))
    if save_map is not None:
        if not isinstance(online_map, OnlineMap):
            raise ConfigError("--save-map needs the svgp-ui map")
        online_map.save(save_map)
    return mapper.table(), dict(online_map.events)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="folder for metrics.csv")
    parser.add_argument("--map", action="append", default=[], metavar="KEY=VALUE",
                        help="a [map] setting to change (repeatable), e.g. training_loss=gpytorch")
    parser.add_argument("--map-seed", type=int, default=None,
                        help="seed the map's initialisation and minibatches with this instead of "
                             "the run's seed: how much the same beams' map varies by chance")
    parser.add_argument("--trace", type=int, default=None, metavar="STEP",
                        help="write trace.csv: each training step's diagnostics from STEP on")
    parser.add_argument("--until", type=float, default=math.inf, metavar="METRES",
                        help="stop after the last batch that ends within METRES")
    parser.add_argument("--save-map", action="store_true",
                        help="write the refitted map's state as map.pt in --out")
    args = parser.parse_args(argv)
    if not args.until > 0:
        parser.error("--until must be positive")
    trace = None if args.trace is None else StepTrace(args.trace)
    try:
        _, config = load_run_scenario(args.run_dir)
        overrides = map_overrides(args.map, config.map)
        args.out.mkdir(parents=True, exist_ok=True)
        table, events = refit(args.run_dir, overrides, args.map_seed, trace, args.until,
                              args.out / "map.pt" if args.save_map else None)
    except (BathyplanError, OSError, KeyError, TypeError) as exc:
        print(f"error: cannot refit {args.run_dir}: {exc}", file=sys.stderr)
        return 2
    write_metrics(table, args.out / "metrics.csv")
    if trace is not None:
        np.savetxt(args.out / "trace.csv", np.array(trace.rows).reshape(-1, len(TRACE_COLUMNS)),
                   delimiter=",", header=",".join(TRACE_COLUMNS), comments="", fmt="%.6g")
    refitted = read_metrics(args.out / "metrics.csv")
    original = read_metrics(args.run_dir / "metrics.csv")
    last = len(refitted["distance_m"]) - 1  # the run's own row at that distance
    print(f"RMSE at {refitted['distance_m'][last]:.0f} m {refitted['rmse_m'][last]:.6f} m (the "
          f"run: {original['rmse_m'][last]:.6f} m), within 2 sigma "
          f"{refitted['within_2sigma'][last]:.4f}, map events {events}")
    if not overrides and args.map_seed is None:
        rows = len(refitted["distance_m"])
        same = all(np.array_equal(refitted[k], original[k][:rows], equal_nan=True)
                   for k in original)
        if not same:
            print("the refit differs from the survey's map: a comparison would mean nothing",
                  file=sys.stderr)
            return 1
        print("identical to the survey's metrics.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
