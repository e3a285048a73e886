"""One complete survey run: simulate, map, evaluate and write the run folder."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.planners.lawnmower import LawnmowerPlanner
from bathyplan.registry import (
    make_map,
    make_planner,
    needs_map,
    swath_geometry,
    unread_sections,
)
from bathyplan.survey.checks import check_geometry, check_size
from bathyplan.survey.coverage import sweep_bound
from bathyplan.survey.live import LiveSession
from bathyplan.survey.loop import ChunkEvent, run_survey
from bathyplan.survey.mapping import SurveyMapper, read_metrics, write_metrics
from bathyplan.survey.outputs import crs_name, write_map_products, write_run
from bathyplan.world.scenarios import Scenario


def scenario_sweep_bound(scenario: Scenario, config: RunConfig) -> list[float]:
    """:func:`~bathyplan.survey.coverage.sweep_bound` of the scenario's seabed with the run's
    sonar, in m rounded to 0.1 m, at :data:`~bathyplan.survey.coverage.SWEEP_BOUND_SHARES`
    (``sweep_bound_m`` in ``summary.json``)."""
    return [round(v, 1) for v in sweep_bound(scenario.bathymetry, scenario.area,
                                             swath_geometry(scenario, config))]


def scenario_record(scenario: Scenario) -> dict[str, Any]:
    """The scenario as written to ``config.toml``: what reads its file again (``source``, and
    the ``cell_size`` and ``positive_down`` it was read with, where given), so that
    ``evaluate`` and ``--config`` rebuild it; and the CRS and cell size of the grid the survey
    actually used (after any reprojection; informative, not read back)."""
    record: dict[str, Any] = {"name": scenario.name, "source": scenario.source}
    if scenario.cell_size is not None:
        record["cell_size"] = scenario.cell_size
    if scenario.positive_down:
        record["positive_down"] = True
    return record | {"polygon": [list(v) for v in scenario.area.vertices],
                     "start": [scenario.start.x, scenario.start.y, scenario.start.yaw],
                     "grid_crs": crs_name(scenario.bathymetry.georef.crs_wkt) or "local metres",
                     "grid_cell_size_m": scenario.bathymetry.cell_size}


def settings_fingerprint(scenario_name: str, planner_name: str, config: RunConfig) -> str:
    """sha256 of what decides a run's result: the scenario's name, the planner and every
    resolved setting it reads (seed and budget included; the sections of other planners left
    out, see :func:`~bathyplan.registry.unread_sections`). Stored in ``summary.json``;
    campaigns compare it to know whether a finished run was made with the settings asked for
    now."""
    unread = unread_sections(planner_name)
    sections = {name: values for name, values in config.to_dict().items()
                if name not in unread}
    settings = {"scenario": scenario_name, "planner": planner_name, **sections}
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def default_budget(scenario: Scenario, config: RunConfig) -> float:
    """The lawn-mower's total length on this scenario: the comparison budget (docs/design.md, "Budget")."""
    lawnmower = LawnmowerPlanner(scenario.bathymetry, scenario.area, config.vehicle,
                                 swath_geometry(scenario, config), config.lawnmower)
    return round(lawnmower.pattern_length(scenario.start), 1)


def checked_config(scenario: Scenario, planner_name: str, config: RunConfig, with_map: bool
                   ) -> RunConfig:
    """The run's configuration after its physical checks, with the budget resolved: map-based
    planners without one get the lawn-mower's length.

    Raises:
        ConfigError: the run makes no physical sense or would not fit (see
            :mod:`bathyplan.survey.checks`).
    """
    check_geometry(scenario, config)
    if needs_map(planner_name):
        if not with_map:
            raise ConfigError(f"planner {planner_name!r} plans on the map; drop --no-map")
        if config.survey.budget is None:
            config = config.replace("survey", budget=default_budget(scenario, config))
    distance = config.survey.budget or default_budget(scenario, config)
    check_size(config, distance, with_map)
    return config


def run_to_folder(
    scenario: Scenario,
    planner_name: str,
    config: RunConfig,
    out: Path,
    with_map: bool = True,
    progress: bool = False,
    figures: bool = True,
) -> dict[str, Any]:
    """Run one survey and write everything to ``out`` (a fresh folder: callers stage it, see
    :mod:`bathyplan.survey.folders`); returns the summary.

    Map-based planners without a budget get the lawn-mower's length as their budget.
    With ``with_map`` the map (``[map] model``, SVGP-UI by default) trains online; the folder then
    also holds ``metrics.csv``, ``map.tif`` / ``map.npz``, ``map_final.pt``, ``checkpoints/`` and
    the map figures.
    """
    config = checked_config(scenario, planner_name, config, with_map)
    out.mkdir(parents=True, exist_ok=True)
    plan_log = out / "plans.jsonl"
    planner = make_planner(planner_name, scenario, config)
    mapper = None
    observers: list[Callable[[ChunkEvent], None]] = []
    online_map = None
    if with_map:
        online_map = make_map(scenario, config, seed=config.survey.seed)
        mapper = SurveyMapper(scenario, online_map, config.metrics, out / "checkpoints")
        observers.append(mapper)
    expected = config.survey.budget
    if expected is None:
        expected = planner.nominal_length(scenario.start)
    session = LiveSession(scenario.area, planner, online_map)
    result = run_survey(
        scenario, session, config, progress=progress, expected_distance=expected,
        observers=observers, stop_every=config.metrics.interval if with_map else None,
        plan_log=plan_log, chunk_log=out / "chunks.csv")
    resolved = {"scenario": scenario_record(scenario), "planner": {"name": planner_name},
                **config.to_dict()}
    extra: dict[str, Any] = {
        "settings_sha256": settings_fingerprint(scenario.name, planner_name, config),
        "sweep_bound_m": scenario_sweep_bound(scenario, config)}
    if mapper is not None:
        mapper.finish(result.distance, result.duration, result.coverage)
        write_metrics(mapper.table(), out / "metrics.csv")
        mapper.map.save(out / "map_final.pt")
        mean, std = write_map_products(mapper.map, scenario, out, mapper.beam_distance)
        rows = mapper.rows
        extra |= {
            "rmse0_m": round(rows[0].rmse_m, 6), "rmse_final_m": round(rows[-1].rmse_m, 6),
            "mean_sigma_final_m": round(rows[-1].mean_sigma_m, 6),
            "train_steps": mapper.map.steps, "map_events": dict(mapper.map.events),
            "final_error_by_beam_distance": mapper.error_by_beam_distance(),
        }
        if figures:
            from bathyplan.survey.figures import map_figure, rmse_figure, uncertainty_figure

            map_figure(result, scenario, mean, std, out / "map.png")
            uncertainty_figure(read_metrics(out / "metrics.csv"),
                               f"{scenario.name} — {planner_name}: map uncertainty",
                               out / "uncertainty.png")
            rmse_figure(read_metrics(out / "metrics.csv"),
                        f"{scenario.name} — {planner_name}", out / "rmse.png")
    info = write_run(result, scenario, planner_name, resolved, out, figure=figures, extra=extra)
    return info
