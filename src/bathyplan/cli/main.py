"""``bathyplan``: simulate and evaluate AUV bathymetric surveys.

Bad input (a missing or corrupt file, an unknown format, an area outside the data, a non-positive
speed, an unknown name) ends with a one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from bathyplan.config import RunConfig, check_value_type, is_run_record, read_toml
from bathyplan.errors import BathyplanError, ConfigError
from bathyplan.world import datacache
from bathyplan.world.area import SurveyArea, parse_area
from bathyplan.world.scenarios import NAMED_SCENARIOS, Scenario, load_scenario, user_scenario


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (and exit 2), like every other error."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bathyplan", description=__doc__.splitlines()[0].replace("``", ""))
    sub = parser.add_subparsers(dest="command", required=True)

    survey = sub.add_parser("survey", help="simulate one survey and write its run folder")
    where = survey.add_argument_group("scenario (a named one, or a bathymetry file and an area)")
    where.add_argument("--scenario", help=f"named scenario: {', '.join(NAMED_SCENARIOS)}")
    where.add_argument("--bathymetry", type=Path,
                       help="BAG, GeoTIFF, netCDF/GMT, XYZ/CSV or .npy/.npz file")
    where.add_argument("--area", help="x_min,x_max,y_min,y_max or 'x1 y1, x2 y2, ...' or "
                                      "POLYGON((...)), in the grid's local frame (m)")
    where.add_argument("--cell-size", type=float, help="grid cell size for point clouds and arrays")
    where.add_argument("--depth-positive-down", action="store_true",
                       help="the file holds depths (positive down), not elevations")
    survey.add_argument("--planner", help="lawnmower (default), myopic, nonmyopic, or a plug-in's")
    survey.add_argument("--seed", type=int, help="seed of every random draw (default 0)")
    survey.add_argument("--budget", type=float, help="distance budget, m (default: lawnmower pattern length)")
    survey.add_argument("--out", type=Path, required=True,
                        help="run folder to write (must be new or empty)")
    survey.add_argument("--overwrite", action="store_true",
                        help="replace an existing --out folder as a whole")
    survey.add_argument("--config", type=Path, help="TOML configuration file")
    survey.add_argument("--speed", type=float, help="vehicle speed, m/s (default 0.8)")
    survey.add_argument("--turning-radius", type=float, help="minimum turning radius, m (10)")
    survey.add_argument("--vehicle-depth", type=float, help="vehicle depth below surface, m (1)")
    survey.add_argument("--beams", type=int, help="MBES beams per ping (64)")
    survey.add_argument("--ping-rate", type=float, help="MBES pings per second (20)")
    survey.add_argument("--clock", choices=["fixed", "wall"], help="planner clock (fixed)")
    survey.add_argument("--hardware-factor", type=float,
                        help="wall clock: how much slower the target computer is (1)")
    survey.add_argument("--device", help="torch device of the map (default cpu)")
    survey.add_argument("--steps-per-second", type=float,
                        help="map optimiser steps per simulated second (default 2)")
    survey.add_argument("--inducing", type=int, help="map inducing points (default 250)")
    survey.add_argument("--deterministic-inputs", action="store_true",
                        help="train the map without uncertain inputs")
    survey.add_argument("--metrics-interval", type=float, help="metrics every N metres (50)")
    survey.add_argument("--stride", type=int, help="evaluate every N-th ground-truth cell (1)")
    survey.add_argument("--no-map", action="store_true", help="simulate only; no map, no metrics")
    survey.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    survey.add_argument("--no-figure", action="store_true", help="skip the figures")

    evaluate = sub.add_parser("evaluate", help="recompute a run's metrics from its map checkpoints")
    evaluate.add_argument("run_dir", type=Path)
    evaluate.add_argument("--stride", type=int, default=1, help="every N-th ground-truth cell")
    evaluate.add_argument("--every", type=int, default=1, help="use every N-th checkpoint")
    evaluate.add_argument("--out", type=Path, help="CSV to write (default RUN_DIR/metrics_strideN.csv)")

    campaign = sub.add_parser("campaign", help="many seeds x planners x scenarios, resumable")
    campaign.add_argument("--scenarios", required=True, help="comma-separated scenario names")
    campaign.add_argument("--planners", required=True, help="comma-separated planner names")
    campaign.add_argument("--seeds", default="10",
                          help="a count N (seeds 0..N-1; default 10), or seeds and ranges: "
                               "0,3,7-9")
    campaign.add_argument("--out", type=Path, required=True, help="campaign folder")
    campaign.add_argument("--budget", type=float,
                          help="distance budget, m (default: each scenario's lawn-mower length)")
    campaign.add_argument("--config", type=Path, help="TOML configuration for every run")
    campaign.add_argument("--workers", type=int, help="parallel runs (default: one per core)")
    campaign.add_argument("--backend", choices=["local", "ray"], default="local",
                          help="local process pool (default) or Ray")
    campaign.add_argument("--address", help="Ray cluster to join (default: start a local one)")
    campaign.add_argument("--force", action="store_true",
                          help="redo finished runs that were made with other settings")
    campaign.add_argument("--no-progress", action="store_true")

    report = sub.add_parser("report", help="report.md, figures and summary.csv of a campaign")
    report.add_argument("campaign_dir", type=Path)

    compare = sub.add_parser("compare", help="two campaigns seed by seed: reach, final RMSE and "
                                             "t_r, with intervals over the seeds")
    compare.add_argument("base_dir", type=Path, help="the campaign to compare against")
    compare.add_argument("other_dir", type=Path)
    compare.add_argument("--out", type=Path, help="also write the Markdown to this file, and "
                         "its figure beside it (the same name, .png)")

    archive = sub.add_parser("archive", help="a campaign's light copy (summaries, metrics, plans): "
                                             "for sharing, committing or resuming")
    archive.add_argument("campaign_dir", type=Path)
    archive.add_argument("dest", type=Path, help="the archive folder (created or updated)")

    export = sub.add_parser("export", help="a run's paths as GeoJSON, a QGroundControl mission "
                                           "or CSV, in WGS84")
    export.add_argument("run_dir", type=Path)
    export.add_argument("--format", default="geojson", help="geojson (default), qgc-plan or csv")
    export.add_argument("--spacing", type=float, default=10.0,
                        help="sample the paths every M metres (10)")
    export.add_argument("--out", type=Path, help="file to write (default RUN_DIR/mission.EXT)")

    animate = sub.add_parser("animate", help="a run's time-lapse GIF from its map checkpoints")
    animate.add_argument("run_dir", type=Path)
    animate.add_argument("--out", type=Path, help="GIF to write (default RUN_DIR/timelapse.gif)")

    sub.add_parser("scenarios", help="list the named scenarios")
    return parser


def _resolve_config(args: argparse.Namespace, file_data: dict[str, Any]) -> RunConfig:
    config = RunConfig.from_dict(file_data)
    config = config.replace("vehicle", speed=args.speed, turning_radius=args.turning_radius,
                            depth=args.vehicle_depth)
    config = config.replace("sonar", n_beams=args.beams, ping_rate=args.ping_rate)
    survey_changes: dict[str, Any] = {"seed": args.seed, "clock": args.clock,
                                      "hardware_factor": args.hardware_factor}
    if args.budget is not None:
        survey_changes["budget"] = args.budget
    config = config.replace("survey", **{k: v for k, v in survey_changes.items() if v is not None})
    config = config.replace("map", device=args.device, steps_per_second=args.steps_per_second,
                            num_inducing=args.inducing,
                            uncertain_inputs=False if args.deterministic_inputs else None)
    return config.replace("metrics", interval=args.metrics_interval, stride=args.stride)


def _numbers(where: str, value: Any, count: int | None = None) -> list[float]:
    """A TOML list of numbers (booleans and strings refused)."""
    ok = isinstance(value, list) and (count is None or len(value) == count) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    if not ok:
        size = f"{count} numbers" if count else "numbers"
        raise ConfigError(f"[scenario] {where} must be a list of {size}, got {value!r}")
    return [float(v) for v in value]


def _table_area(table: dict[str, Any]) -> SurveyArea | None:
    """The [scenario] table's ``area`` (a rectangle) or ``polygon``; ``None`` without either."""
    if "area" in table:
        return SurveyArea.rectangle(*_numbers("area", table["area"], 4))
    if "polygon" not in table:
        return None
    vertices = table["polygon"]
    if not isinstance(vertices, list):
        raise ConfigError(f"[scenario] polygon must be a list of [x, y] pairs, got {vertices!r}")
    pairs = (_numbers("polygon vertex", v, 2) for v in vertices)
    return SurveyArea(tuple((x, y) for x, y in pairs))


def _resolve_scenario(args: argparse.Namespace, table: dict[str, Any], seed: int) -> Scenario:
    for key, kind in (("name", str), ("bathymetry", str), ("source", str), ("positive_down", bool)):
        if key in table and not isinstance(table[key], kind):
            raise ConfigError(f"[scenario] {key} must be a {kind.__name__}, got {table[key]!r}")
    # A run's config.toml records a named scenario's data file as ``source`` beside its
    # name: the name wins there, and ``source`` is the file only of a user's scenario.
    named = table.get("name") in NAMED_SCENARIOS and "bathymetry" not in table
    from_file = table.get("bathymetry") or (None if named else table.get("source"))
    bathymetry = args.bathymetry or (None if args.scenario else from_file)
    name = args.scenario or (None if bathymetry else table.get("name"))
    if args.scenario and args.bathymetry:
        raise ConfigError("give either --scenario or --bathymetry, not both")
    if name:
        _check_named_area(args, table, name)
        return load_scenario(name, seed=seed)
    if not bathymetry:
        raise ConfigError("give --scenario NAME, or --bathymetry FILE with --area")
    area = parse_area(args.area) if args.area else _table_area(table)
    if area is None:
        raise ConfigError("a bathymetry file needs a survey area (--area)")
    cell_size = args.cell_size if args.cell_size is not None else table.get("cell_size")
    if cell_size is not None:
        check_value_type("[scenario] cell_size", cell_size, float)
    positive_down = args.depth_positive_down or bool(table.get("positive_down", False))
    label = table.get("name") if not args.bathymetry else None
    return user_scenario(bathymetry, area, cell_size=cell_size, positive_down=positive_down,
                         name=label)


def _check_named_area(args: argparse.Namespace, table: dict[str, Any], name: str) -> None:
    """Refuse, before any data is read, what the named scenario ``name`` would silently
    ignore: the file options on the command line, and a TOML area other than its own (a run's
    ``config.toml`` records the named area, and may be given back as ``--config``)."""
    spec = NAMED_SCENARIOS.get(name)
    if spec is None:
        return  # load_scenario names the choices
    given = [flag for flag, value in (("--area", args.area), ("--cell-size", args.cell_size))
             if value is not None]
    if args.depth_positive_down:
        given.append("--depth-positive-down")
    hint = "" if spec.data is None else (
        f"; for another area on its seabed, give its file, "
        f"{datacache.cache_dir() / spec.data.name}, as --bathymetry")
    if given:
        verb = "applies" if len(given) == 1 else "apply"
        raise ConfigError(f"{', '.join(given)} {verb} only to --bathymetry: the named scenario "
                          f"{name} has its own area and grid{hint}")
    other = _table_area(table)
    if other is None:
        return
    own = SurveyArea.rectangle(*spec.area)
    mine, theirs = np.asarray(own.vertices), np.asarray(other.vertices)
    if theirs.shape != mine.shape or not np.allclose(theirs, mine):
        raise ConfigError(f"[scenario] area differs from the named scenario {name}'s "
                          f"({own.describe()}){hint}")


def cmd_survey(args: argparse.Namespace) -> int:
    from bathyplan.registry import make_planner
    from bathyplan.survey.folders import check_output_folder, staged_folder
    from bathyplan.survey.runner import checked_config, run_to_folder

    file_data = read_toml(args.config) if args.config else {}
    config = _resolve_config(args, file_data)
    if is_run_record(file_data) and (newer := RunConfig.settings_left_out(file_data)):
        print(f"bathyplan: note: {args.config} records a run made before these settings "
              f"existed: {', '.join(newer)}; they take today's defaults, so this run need not "
              "repeat that one", file=sys.stderr)
    scenario = _resolve_scenario(args, file_data.get("scenario", {}), config.survey.seed)
    planner_name = args.planner or file_data.get("planner", {}).get("name", "lawnmower")
    # Refuses an unknown planner (naming the choices) and a run that makes no physical sense.
    checked_config(scenario, planner_name, config, with_map=not args.no_map)
    make_planner(planner_name, scenario, config)  # refuse bad planner settings before any work
    check_output_folder(args.out, args.overwrite)
    print(f"bathyplan: {scenario.describe()}; planner {planner_name}", file=sys.stderr)
    with staged_folder(args.out, overwrite=args.overwrite) as staging:
        info = run_to_folder(scenario, planner_name, config, staging, with_map=not args.no_map,
                             progress=not args.no_progress, figures=not args.no_figure)
    line = (f"bathyplan: {info['distance_m']:.0f} m, {info['beams']:,} beams, coverage "
            f"{100 * info['coverage']:.2f} %")
    if "rmse_final_m" in info:
        line += f", RMSE {info['rmse0_m']:.3f} -> {info['rmse_final_m']:.3f} m"
    print(f"{line}, {info['end_reason']}; wrote {args.out}")
    if info.get("final_error_by_beam_distance"):
        print(f"bathyplan: {_error_split(info['final_error_by_beam_distance'])}")
    return 0


def _error_split(bands: list[dict]) -> str:
    """One line: the final map's error on the swept seabed against the rest (gaps, unseen)."""
    swept = next((b for b in bands if b["from_m"] == 0.0), None)
    rest = [b for b in bands if b["from_m"] > 0.0]
    parts = []
    if swept:
        parts.append(f"{100 * swept['cells_share']:.1f} % of the area within "
                     f"{swept['to_m']:g} m of a beam, RMSE {swept['rmse_m']:.3f} m")
    share = sum(b["cells_share"] for b in rest)
    if share > 0:
        rmse = (sum(b["cells_share"] * b["rmse_m"] ** 2 for b in rest) / share) ** 0.5
        error = sum(b["squared_error_share"] for b in rest)
        parts.append(f"the other {100 * share:.1f} % (gaps, unseen) {rmse:.3f} m, "
                     f"{100 * error:.0f} % of the squared error")
    return "final map: " + "; ".join(parts)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from bathyplan.survey.evaluate import evaluate_run

    out = evaluate_run(args.run_dir, stride=args.stride, every=args.every, out=args.out)
    print(f"bathyplan: wrote {out}")
    return 0


def cmd_campaign(args: argparse.Namespace) -> int:
    from bathyplan.experiments.campaign import campaign_runs, parse_seeds, run_campaign

    config = RunConfig.from_dict(read_toml(args.config) if args.config else {})
    if args.budget is not None:
        config = config.replace("survey", budget=args.budget)
    if args.workers is not None and args.workers < 1:
        raise ConfigError("--workers must be at least 1")
    scenarios = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    for name in scenarios:
        if name not in NAMED_SCENARIOS:
            raise ConfigError(f"unknown scenario {name!r}; choose from {', '.join(NAMED_SCENARIOS)}")
    planners = [p.strip() for p in args.planners.split(",") if p.strip()]
    specs = campaign_runs(scenarios, planners, parse_seeds(args.seeds))
    results = run_campaign(specs, args.out, config, args.workers, progress=not args.no_progress,
                           backend=args.backend, address=args.address, force=args.force)
    failed = [r for r in results if r["status"] == "failed"]
    done = sum(r["status"] == "done" for r in results)
    skipped = sum(r["status"] == "skipped" for r in results)
    print(f"bathyplan: campaign {args.out}: {done} run, {skipped} already complete, "
          f"{len(failed)} failed" + (f" (see {args.out / 'failed'})" if failed else ""))
    return 1 if failed else 0


def cmd_report(args: argparse.Namespace) -> int:
    from bathyplan.experiments.report import write_report

    print(f"bathyplan: wrote {write_report(args.campaign_dir)}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from bathyplan.experiments.compare import write_comparison

    print(write_comparison(args.base_dir, args.other_dir, args.out))
    return 0


def cmd_archive(args: argparse.Namespace) -> int:
    from bathyplan.experiments.archive import archive_campaign

    copied, kept = archive_campaign(args.campaign_dir, args.dest)
    print(f"bathyplan: archived {copied} run(s) into {args.dest}"
          + (f" ({kept} already there)" if kept else ""))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from bathyplan.survey.export import export_run

    out = export_run(args.run_dir, args.format, spacing=args.spacing, out=args.out)
    print(f"bathyplan: wrote {out}")
    return 0


def cmd_animate(args: argparse.Namespace) -> int:
    from bathyplan.survey.animation import animate_run

    out, frames = animate_run(args.run_dir, out=args.out)
    print(f"bathyplan: wrote {out} ({frames} frames, {out.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_scenarios(_: argparse.Namespace) -> int:
    for name, spec in NAMED_SCENARIOS.items():
        x0, x1, y0, y1 = spec.area
        size = (x1 - x0) * (y1 - y0) / 10_000
        print(f"{name:<12} x [{x0:g}, {x1:g}] y [{y0:g}, {y1:g}] m, {size:.1f} ha — "
              f"{spec.description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bathyplan`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    commands = {"survey": cmd_survey, "scenarios": cmd_scenarios, "evaluate": cmd_evaluate,
                "campaign": cmd_campaign, "report": cmd_report, "compare": cmd_compare,
                "archive": cmd_archive,
                "export": cmd_export,
                "animate": cmd_animate}
    try:
        return commands[args.command](args)
    except BathyplanError as exc:
        print(f"bathyplan: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("bathyplan: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
