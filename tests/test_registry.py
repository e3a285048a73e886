"""Plug-ins from outside the package: a planner, a sonar and a map model, each one module in
``tests/plugins`` registered through its entry-point group, used from the command line and in
campaigns like the built-in ones."""

import json
from importlib import metadata

import numpy as np
import pytest

from bathyplan import registry
from bathyplan.cli.main import main
from bathyplan.config import RunConfig
from bathyplan.errors import ConfigError
from bathyplan.map.base import MapModel
from bathyplan.survey.mapping import read_metrics
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import Sonar
from tests.plugins.singlebeam import BEAM_WIDTH_DEG

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "100", "--stride", "8"]

PLUGINS = {
    registry.PLANNER_GROUP: [("northward", "tests.plugins.northward:NorthwardPlanner")],
    registry.SONAR_GROUP: [("singlebeam", "tests.plugins.singlebeam:SingleBeam")],
    registry.MAP_GROUP: [("cellmean", "tests.plugins.cellmean:CellMeanMap")],
}


def _install(monkeypatch, plugins):
    """Make ``plugins`` ({group: [(name, "module:attr")]}) visible as installed entry points."""
    real = metadata.entry_points

    def entry_points(**selection):
        group = selection.get("group")
        if group in plugins:
            return metadata.EntryPoints(
                [metadata.EntryPoint(name, value, group) for name, value in plugins[group]])
        return real(**selection)

    monkeypatch.setattr(registry.metadata, "entry_points", entry_points)


@pytest.fixture
def plugins(monkeypatch):
    _install(monkeypatch, PLUGINS)


def _config(tmp_path, text):
    path = tmp_path / "plugin.toml"
    path.write_text(text)
    return ["--config", str(path)]


def test_a_plugin_planner_runs_a_survey_from_the_command_line(plugins, tmp_path):
    assert "northward" in registry.available_planners()
    assert not registry.needs_map("northward")
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--planner", "northward", *FAST,
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["planner"] == "northward"
    assert summary["distance_m"] == pytest.approx(120.0, abs=1.0)


def test_a_plugin_planner_runs_in_a_campaign(plugins, tmp_path):
    out = tmp_path / "camp"
    tiny = ("[sonar]\nn_beams = 16\nping_rate = 2.0\n[map]\nnum_inducing = 16\n"
            "steps_per_second = 0.5\n[metrics]\ninterval = 100.0\nstride = 8\n")
    assert main(["campaign", "--scenarios", "synthetic", "--planners", "lawnmower,northward",
                 "--seeds", "1", "--budget", "150", "--workers", "1", "--no-progress",
                 *_config(tmp_path, tiny), "--out", str(out)]) == 0
    summary = json.loads((out / "synthetic/northward/seed000/summary.json").read_text())
    assert summary["distance_m"] == pytest.approx(120.0, abs=1.0)


def test_a_plugin_sonar_sets_the_pings_and_the_lawnmower_spacing(plugins, tmp_path):
    scenario = load_scenario("synthetic")
    config = RunConfig().replace("sonar", model="singlebeam")
    sonar = registry.make_sonar(scenario, config)
    assert isinstance(sonar, Sonar)
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "200", "--no-map",
                 "--no-progress", "--no-figure", *_config(tmp_path, '[sonar]\nmodel = "singlebeam"\n'),
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    pings = round(summary["duration_s"] * config.sonar.ping_rate)
    assert 0 < summary["beams"] <= pings  # one beam per ping at most
    first = json.loads((out / "plans.jsonl").read_text().splitlines()[0])
    inside = scenario.area.cell_mask(scenario.bathymetry)
    altitude = -config.vehicle.depth - float(np.nanmax(scenario.bathymetry.elevation[inside]))
    cone = 2 * altitude * np.tan(np.radians(BEAM_WIDTH_DEG) / 2)
    assert first["max_spacing_m"] == pytest.approx(0.9 * cone, abs=1e-3)


def test_a_plugin_map_model_is_trained_evaluated_and_saved_like_the_built_in_one(plugins,
                                                                                 tmp_path):
    scenario = load_scenario("synthetic")
    config = RunConfig().replace("map", model="cellmean")
    assert isinstance(registry.make_map(scenario, config), MapModel)
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "400", "--no-progress",
                 "--no-figure", "--beams", "16", "--ping-rate", "2", "--metrics-interval",
                 "100", "--stride", "4", *_config(tmp_path, '[map]\nmodel = "cellmean"\n'),
                 "--out", str(out)]) == 0
    metrics = read_metrics(out / "metrics.csv")
    assert len(metrics["rmse_m"]) == 5
    assert np.all(np.isnan(metrics["lengthscale_m"]))  # a diagnostic it does not give
    assert np.all(metrics["noise_sigma_m"] == pytest.approx(0.1))
    assert np.all((metrics["within_2sigma"] > 0) & (metrics["within_2sigma"] <= 1))
    summary = json.loads((out / "summary.json").read_text())
    # The edge lines' swaths reach past the area: the plug-in's own fallback count is reported.
    assert set(summary["map_events"]) == {"beams_outside"}
    assert 0 < summary["map_events"]["beams_outside"] < summary["beams"]
    assert (out / "map.tif").is_file()
    # Its checkpoints load back through the same registry.
    assert main(["evaluate", str(out), "--stride", "8"]) == 0
    again = read_metrics(out / "metrics_stride8.csv")
    assert np.isfinite(again["rmse_m"]).all()


def test_an_unknown_sonar_or_map_model_is_one_clear_error(tmp_path, capsys):
    for table in ("sonar", "map"):
        code = main(["survey", "--scenario", "synthetic", "--no-progress",
                     *_config(tmp_path, f'[{table}]\nmodel = "nope"\n'),
                     "--out", str(tmp_path / table)])
        assert code == 2
        message = capsys.readouterr().err
        assert f"unknown {'sonar' if table == 'sonar' else 'map model'} 'nope'" in message
        assert ("multibeam" if table == "sonar" else "svgp-ui") in message


def test_a_plugin_that_cannot_be_loaded_is_one_clear_error(monkeypatch):
    _install(monkeypatch, {registry.PLANNER_GROUP: [("broken", "no_such_package:Planner")]})
    with pytest.raises(ConfigError, match="cannot be loaded"):
        registry.available_planners()


def test_a_plugin_may_not_replace_a_built_in(monkeypatch):
    _install(monkeypatch, {registry.SONAR_GROUP: [("multibeam", "tests.plugins.singlebeam:SingleBeam")]})
    with pytest.raises(ConfigError, match="reuses the built-in name"):
        registry.make_sonar(load_scenario("synthetic"), RunConfig())
