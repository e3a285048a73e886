import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import rasterio

from bathyplan.cli.main import main
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.registry import make_planner
from bathyplan.survey.coverage import SWEEP_BOUND_SHARES
from bathyplan.survey.live import LiveSession
from bathyplan.survey.loop import run_survey
from bathyplan.survey.mapping import (
    BEAM_DISTANCE_BANDS_M,
    BeamDistance,
    GroundTruthEvaluator,
    SurveyMapper,
    depth_sigma,
    read_metrics,
    scenario_map,
    slope_floor,
)
from bathyplan.survey.outputs import write_map_products
from bathyplan.survey.settings import MetricsConfig
from bathyplan.world.scenarios import load_scenario

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
GAP_RELIEF = EXAMPLES / "gap_relief.py"
SMALL_MAP = MapConfig(num_inducing=64, minibatch=256, steps_per_second=1.0, learning_rate=0.03)


def _mapped_survey(config, name="synthetic", **metric_changes):
    scenario = load_scenario(name)
    online = scenario_map(scenario, SMALL_MAP, seed=0)
    metrics = MetricsConfig(interval=200.0, stride=4, save_checkpoints=False, **metric_changes)
    mapper = SurveyMapper(scenario, online, metrics)
    session = LiveSession(scenario.area, make_planner("lawnmower", scenario, config), online)
    result = run_survey(scenario, session, config, observers=[mapper],
                        stop_every=metrics.interval)
    mapper.finish(result.distance, result.duration, result.coverage)
    return scenario, result, mapper


def test_lawnmower_survey_drives_rmse_below_30_percent_of_the_prior(fast_config):
    _, result, mapper = _mapped_survey(fast_config)
    table = mapper.table()
    rmse0, final = table[0, 3], table[-1, 3]
    assert table[0, 0] == 0.0 and table[0, 2] == 0  # RMSE(0): the prior map
    assert final < 0.3 * rmse0, (rmse0, final)
    # Checkpoints fall exactly on multiples of the interval.
    np.testing.assert_allclose(table[1:-1, 0] % 200.0, 0.0, atol=1e-6)
    assert table[-1, 4] == pytest.approx(result.coverage)


def test_geotiff_has_the_grid_crs_and_the_area_bounds(tmp_path, fast_config, sh2007_path):
    scenario = load_scenario("sh2007-5ha")
    online = OnlineMap(scenario.area, SMALL_MAP, scenario.bathymetry.elevation_range)
    online.add_beams(np.array([150.0, 250.0]), np.array([350.0, 500.0]),
                     np.array([-12.0, -13.0]), np.zeros((2, 3)))
    online.train(2)
    write_map_products(online, scenario, tmp_path)
    with rasterio.open(tmp_path / "map.tif") as ds:
        assert ds.count == 2 and ds.crs.to_epsg() == 32619
        left, bottom, right, top = ds.bounds
        e0, n0 = 360972.75, 4769371.75
        assert (left, right) == pytest.approx((e0 + 100, e0 + 300))
        assert (bottom, top) == pytest.approx((n0 + 300, n0 + 550))
        assert ds.res == (0.5, 0.5)
        mean = ds.read(1)
    assert np.isfinite(mean).all()


def test_cli_survey_writes_metrics_map_and_evaluate_recomputes(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["survey", "--scenario", "synthetic", "--budget", "300", "--out", str(out),
                 "--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "32",
                 "--steps-per-second", "1", "--metrics-interval", "100", "--stride", "2"])
    assert code == 0
    said = capsys.readouterr().out
    assert "of the area within 1 m of a beam" in said and "(gaps, unseen)" in said, said
    for name in ("metrics.csv", "map.tif", "map.npz", "map.png", "rmse.png", "map_final.pt"):
        assert (out / name).is_file(), name
    metrics = read_metrics(out / "metrics.csv")
    np.testing.assert_allclose(metrics["distance_m"], [0, 100, 200, 300])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rmse0_m"] == pytest.approx(metrics["rmse_m"][0], abs=1e-5)
    assert summary["map_events"]["rejected_beams"] == 0
    # The sweep bound: nothing at no coverage, rising, and below what the run took to sweep
    # as much.
    bound = np.asarray(summary["sweep_bound_m"])
    assert bound[0] == 0 and (np.diff(bound) > 0).all()
    least = np.interp(summary["coverage"], SWEEP_BOUND_SHARES, bound)
    assert 0 < least < summary["distance_m"]
    assert main(["evaluate", str(out), "--stride", "2"]) == 0
    again = read_metrics(out / "metrics_stride2.csv")
    np.testing.assert_allclose(again["rmse_m"], metrics["rmse_m"], rtol=1e-5)
    assert main(["evaluate", str(out), "--stride", "8"]) == 0
    coarse = read_metrics(out / "metrics_stride8.csv")
    assert len(coarse["rmse_m"]) == 4
    np.testing.assert_allclose(coarse["rmse_m"], metrics["rmse_m"], rtol=0.2)
    # The gap-relief example reads the same folder: gaps beside the first lines, three terciles.
    spec = importlib.util.spec_from_file_location("gap_relief", GAP_RELIEF)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    share, terciles = example.gap_relief(out, radius=15.0, near=2.0, far=30.0)
    assert 0.0 < share < 1.0 and len(terciles) == 3 and all(np.isfinite(terciles))
    # The refit example repeats the survey's map from its beams, and scores another map on them.
    spec = importlib.util.spec_from_file_location("refit_run", EXAMPLES / "refit_run.py")
    refit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(refit)
    capsys.readouterr()
    # Tracing every step does not change the map (the observer draws nothing, sets nothing).
    assert refit.main([str(out), "--out", str(tmp_path / "same"), "--trace", "0"]) == 0
    assert "identical to the survey's" in capsys.readouterr().out
    trace = np.genfromtxt(tmp_path / "same" / "trace.csv", delimiter=",", names=True)
    assert len(trace) == summary["train_steps"] and np.all(np.isfinite(trace["least_gap_m"]))
    assert np.all(trace["largest_move_m"] >= 0) and np.all(trace["kuu_least_eigenvalue"] > -1e-6)
    # Cut half way, it repeats the run's first rows and leaves the map's state behind.
    half = float(metrics["distance_m"][len(metrics["distance_m"]) // 2])
    assert refit.main([str(out), "--out", str(tmp_path / "cut"), "--until", str(half),
                       "--save-map"]) == 0
    assert "identical to the survey's" in capsys.readouterr().out
    cut = read_metrics(tmp_path / "cut" / "metrics.csv")
    assert 1 < len(cut["distance_m"]) < len(metrics["distance_m"])
    assert cut["distance_m"][-1] <= half and (tmp_path / "cut" / "map.pt").stat().st_size > 0
    assert refit.main([str(out), "--out", str(tmp_path / "other"), "--map", "num_inducing=8",
                       "--map", "training_loss=direct"]) == 0
    other = read_metrics(tmp_path / "other" / "metrics.csv")
    np.testing.assert_array_equal(other["distance_m"], metrics["distance_m"])
    np.testing.assert_array_equal(other["coverage"], metrics["coverage"])
    assert not np.array_equal(other["rmse_m"][1:], metrics["rmse_m"][1:])
    assert refit.main([str(out), "--out", str(tmp_path / "reseeded"), "--map-seed", "5"]) == 0
    reseeded = read_metrics(tmp_path / "reseeded" / "metrics.csv")
    assert not np.array_equal(reseeded["rmse_m"][1:], metrics["rmse_m"][1:])
    assert refit.main([str(out), "--out", str(tmp_path / "bad"), "--map", "no_such=1"]) == 2
    assert "expected KEY=VALUE" in capsys.readouterr().err
    # The resolution example: the final map is closer to the truth smoothed at some scale
    # than to the truth itself, and its RMSE is the run's (scored there on every other cell).
    spec = importlib.util.spec_from_file_location("map_resolution", EXAMPLES / "map_resolution.py")
    resolution = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(resolution)
    assert resolution.main([str(out), "--scales", "2,5,10"]) == 0
    said = capsys.readouterr().out
    final = float(said.split("final RMSE ")[1].split(" m")[0])
    closest = float(said.split("closest at ")[1].split("(")[1].split(" m")[0])
    assert final == pytest.approx(summary["rmse_final_m"], rel=0.05) and closest < final
    assert resolution.main([str(tmp_path / "same"), "--scales", "2"]) == 2
    assert "map_resolution: error:" in capsys.readouterr().err


def test_evaluate_reads_a_user_grid_as_the_survey_did(tmp_path, monkeypatch):
    """A depth-positive-down array with its cell size: ``evaluate``, run from elsewhere,
    rebuilds the same seabed from the run's config.toml (file, cell size and sign)."""
    rows, cols = np.mgrid[0:200, 0:200]
    np.save(tmp_path / "depths.npy", (12.0 + 0.04 * cols + np.sin(rows / 9.0)).astype("f4"))
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    assert main(["survey", "--bathymetry", "depths.npy", "--cell-size", "0.5",
                 "--depth-positive-down", "--area", "10,90,10,90", "--budget", "150",
                 "--out", str(out), "--beams", "16", "--ping-rate", "2", "--no-progress",
                 "--inducing", "16", "--steps-per-second", "0.5", "--metrics-interval", "50",
                 "--stride", "4", "--no-figure"]) == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["evaluate", str(out), "--stride", "4"]) == 0
    metrics = read_metrics(out / "metrics.csv")
    again = read_metrics(out / "metrics_stride4.csv")
    assert metrics["rmse_m"][0] > 0.5  # the prior is far off: the seabed's sign was kept
    np.testing.assert_allclose(again["rmse_m"], metrics["rmse_m"], rtol=1e-5)


def test_sigma_tells_surveyed_from_unsurveyed_seabed_after_a_third_of_the_lines(fast_config):
    scenario = load_scenario("synthetic")
    length = make_planner("lawnmower", scenario, fast_config).pattern_length(scenario.start)
    config = fast_config.replace("survey", budget=length / 3)
    online = scenario_map(scenario, MapConfig(num_inducing=100, minibatch=512,
                                              steps_per_second=2.0), seed=0)
    metrics = MetricsConfig(interval=100.0, stride=4, save_checkpoints=False)
    mapper = SurveyMapper(scenario, online, metrics)
    session = LiveSession(scenario.area, make_planner("lawnmower", scenario, config), online)
    result = run_survey(scenario, session, config, observers=[mapper],
                        stop_every=metrics.interval)
    mapper.finish(result.distance, result.duration, result.coverage)
    last = mapper.rows[-1]
    assert last.inducing_inside >= 0.95
    assert last.sigma_far_m >= 5.0 * last.sigma_near_m, (last.sigma_far_m, last.sigma_near_m)
    assert last.sigma_far_m >= 0.5 * online.prior_std_m
    assert 5.0 <= last.lengthscale_m <= 200.0


def test_seabed_never_seen_keeps_the_prior_sigma():
    scenario = load_scenario("synthetic")
    x0, y0, x1, y1 = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(x0, x0 + 50, 5000), rng.uniform(y0, y0 + 50, 5000)  # the SW corner only
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.zeros((5000, 3)))
    online.train(300)
    _, sigma = online.predict(np.array([x0 + 25, x1 - 20]), np.array([y0 + 25, y1 - 20]))
    assert sigma[1] >= 0.9 * online.prior_std_m
    assert sigma[0] <= 0.2 * sigma[1]
    assert online.prior_std_m >= online.prior.spread  # never narrower than the chart
    inside = online.inducing_points()
    assert ((inside >= [x0, y0]) & (inside <= [x1, y1])).all()


def test_error_bands_split_the_cells_and_the_error_and_unseen_seabed_is_worse():
    scenario = load_scenario("synthetic")
    x0, y0, _, _ = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(x0, x0 + 60, 5000), rng.uniform(y0, y0 + 60, 5000)  # the SW corner only
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.zeros((5000, 3)))
    online.train(300)
    evaluator = GroundTruthEvaluator(scenario, stride=4)
    distance = BeamDistance(scenario)
    distance.add(x, y)
    bands = evaluator.by_beam_distance(online, distance)
    assert [b["from_m"] for b in bands] == list(BEAM_DISTANCE_BANDS_M[:-1])
    assert bands[-1]["to_m"] is None
    assert sum(b["cells_share"] for b in bands) == pytest.approx(1.0)
    assert sum(b["squared_error_share"] for b in bands) == pytest.approx(1.0)
    assert bands[0]["rmse_m"] < 0.5 * bands[-1]["rmse_m"]
    assert bands[-1]["cells_share"] > 0.5  # most of the area is far from the corner
    whole = evaluator(online)["rmse_m"]
    pooled = np.sqrt(sum(b["cells_share"] * b["rmse_m"] ** 2 for b in bands))
    assert pooled == pytest.approx(whole, rel=1e-6)
    # The checkpoints' split is the first band against the rest.
    scores = evaluator(online, distance)
    assert scores["rmse_swept_m"] == pytest.approx(bands[0]["rmse_m"], rel=1e-9)
    assert scores["gap_error_share"] == pytest.approx(1.0 - bands[0]["squared_error_share"])
    assert np.isnan(evaluator(online)["rmse_swept_m"])  # no beams, no split


def test_the_sigma_diagnostics_on_fewer_cells_leave_the_rmse_to_the_bit():
    scenario = load_scenario("synthetic")
    x0, y0, _, _ = scenario.area.bounds
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(3)
    x, y = rng.uniform(x0, x0 + 80, 4000), rng.uniform(y0, y0 + 80, 4000)
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.zeros((4000, 3)))
    online.train(200)
    beams = BeamDistance(scenario)
    beams.add(x, y)
    every = GroundTruthEvaluator(scenario, stride=2)(online, beams)
    fewer_cells = GroundTruthEvaluator(scenario, stride=2, sigma_stride=2)
    fewer = fewer_cells(online, beams)
    assert len(fewer_cells.sigma_cells) == pytest.approx(len(fewer_cells.x) / 4, rel=0.05)
    assert fewer["rmse_m"] == every["rmse_m"]
    for name in ("mean_sigma_m", "within_2sigma", "sigma_near_m", "sigma_far_m"):
        assert fewer[name] == pytest.approx(every[name], rel=0.05), name
        assert fewer[name] != every[name], name  # they are another sample of the cells


def _ridge(slope=0.05):
    """A 160 x 100 m seabed rising eastwards at ``slope`` (3 degrees for 0.05) to a crest at
    x = 90 m, flat to x = 120 m, then falling into a basin: its mean depth lies below the upper
    slope and the crest, so a map that has seen only the western slope returns beside it to
    depths the seabed does not go back to."""
    from bathyplan.world.area import SurveyArea
    from bathyplan.world.bathymetry import Bathymetry
    from bathyplan.world.scenarios import Scenario, default_start

    xs = np.arange(180) + 0.5
    crest = -30.0 + slope * 80.0
    profile = np.where(xs < 90, -30.0 + slope * (xs - 10.0), crest)
    profile = np.where(xs > 120, np.maximum(crest - 0.25 * (xs - 120.0), -31.0), profile)
    elevation = np.tile(profile, (120, 1))
    area = SurveyArea.rectangle(10.0, 170.0, 10.0, 110.0)
    return Scenario("ridge", Bathymetry(elevation, 1.0), area, default_start(area), "test")


def test_the_slope_floor_widens_sigma_beside_a_strip_of_sloping_seabed():
    scenario = _ridge()
    online = scenario_map(scenario, MapConfig(num_inducing=64, minibatch=512), seed=0)
    rng = np.random.default_rng(2)
    x, y = rng.uniform(10, 50, 6000), rng.uniform(10, 110, 6000)  # a western strip only
    online.add_beams(x, y, scenario.bathymetry.sample(x, y), np.zeros((6000, 3)))
    online.train(400)
    beams = BeamDistance(scenario)
    beams.add(x, y)
    evaluator = GroundTruthEvaluator(scenario, stride=2)
    distance = beams(evaluator.x, evaluator.y)
    _, depth, latent = depth_sigma(online, evaluator.x, evaluator.y, beams)
    _, plain, _ = depth_sigma(online, evaluator.x, evaluator.y)
    noise, prior = online.noise_std_m, online.prior_std_m
    assert np.all(depth >= plain - 1e-9)
    assert np.all(depth <= np.maximum(plain, np.hypot(prior, noise)) + 1e-9)
    on_strip = distance == 0
    np.testing.assert_allclose(depth[on_strip], plain[on_strip])
    floor = slope_floor(online, *beams.nearest(evaluator.x, evaluator.y))
    beside = (distance > 5) & (distance < 40)
    # The floor is the slope the map sees at the strip's edge (the seabed's 0.05) times the
    # distance; where the map's own sigma is smaller, it sets the depth sigma.
    np.testing.assert_allclose(np.median(floor[beside] / distance[beside]), 0.05, rtol=0.3)
    raised = beside & (np.minimum(floor, prior) > latent)
    assert raised.any()
    np.testing.assert_allclose(depth[raised], np.hypot(np.minimum(floor, prior)[raised], noise),
                               rtol=1e-6)
