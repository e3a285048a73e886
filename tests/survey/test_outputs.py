import math
import re
import time

import numpy as np
import pytest
import torch

from bathyplan.errors import DataError
from bathyplan.registry import make_planner
from bathyplan.survey.loop import run_survey
from bathyplan.survey.outputs import (
    navigation_error,
    numerics_fingerprint,
    platform_label,
    read_recorded_beams,
    summary,
)
from bathyplan.world.scenarios import load_scenario


def test_the_summary_reports_the_position_error_and_its_nees(fast_config):
    scenario = load_scenario("synthetic")
    errors = {}
    for profile in ("dead-reckoning", "none"):
        config = fast_config.replace("survey", budget=600.0).replace("navigation", profile=profile)
        result = run_survey(scenario, make_planner("lawnmower", scenario, config), config)
        errors[profile] = summary(result, scenario, "lawnmower")["navigation"]
    drifting, exact = errors["dead-reckoning"], errors["none"]
    assert drifting["max_m"] >= drifting["final_m"] > 0.1
    assert 0.0 < drifting["final_nees"] < 50.0 and 0.0 < drifting["nees_within_95"] <= 1.0
    assert exact["max_m"] == 0.0 and exact["final_nees"] is None


def test_nees_is_the_mahalanobis_length_of_the_error():
    one = np.ones(1)
    trajectory = {"est_x": 3 * one, "est_y": 4 * one, "true_x": 0 * one, "true_y": 0 * one,
                  "cov_xx": 9 * one, "cov_xy": 0 * one, "cov_yy": 16 * one}
    error = navigation_error(trajectory)
    assert error["final_m"] == 5.0 and error["final_nees"] == 2.0
    assert error["nees_within_95"] == 1.0


def test_the_summary_counts_the_observers_time_apart_from_the_vehicles(fast_config):
    scenario = load_scenario("synthetic")
    config = fast_config.replace("survey", budget=300.0)
    calls = []

    def slow_observer(event):
        calls.append(event.distance)
        time.sleep(0.02)

    result = run_survey(scenario, make_planner("lawnmower", scenario, config), config,
                        observers=[slow_observer])
    record = summary(result, scenario, "lawnmower")
    spent = record["wall_times_s"]
    assert set(spent) == {"planning", "training", "observers"}
    assert spent["observers"] >= 0.02 * len(calls) > 0
    assert sum(spent.values()) <= record["wall_time_s"] + 1e-3
    assert record["onboard_realtime_factor"] == pytest.approx(
        (record["wall_time_s"] - spent["observers"]) / record["duration_s"], abs=1e-4)


def test_the_summary_names_the_platform_whose_rounding_the_run_has(fast_config):
    scenario = load_scenario("synthetic")
    config = fast_config.replace("survey", budget=100.0)
    result = run_survey(scenario, make_planner("lawnmower", scenario, config), config)
    record = summary(result, scenario, "lawnmower")["platform"]
    assert record["torch"] == torch.__version__
    assert record["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert record["processor"] and record["torch_threads"] >= 1
    assert re.fullmatch(r"[0-9a-f]{12}", record["numerics"])
    assert record["numerics"] == numerics_fingerprint()  # the same process rounds the same
    assert platform_label(record).endswith(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), "
        f"numerics {record['numerics']}")
    if record["cpu_model"]:  # where /proc/cpuinfo tells it: hosts of one name differ
        assert f"; {record['cpu_model']}), torch" in platform_label(record)
    older = {k: v for k, v in record.items() if k in ("processor", "cpu_capability", "torch")}
    assert platform_label(older).endswith(f"torch {torch.__version__}")
    assert platform_label(None) == "unrecorded"


def test_the_numerics_fingerprint_changes_with_one_ulp_of_one_kernel(monkeypatch):
    """The digest tells apart processes whose kernels round differently, however little."""
    before = numerics_fingerprint()
    solve = torch.linalg.solve_triangular

    def one_ulp_up(*args, **kwargs):
        result = solve(*args, **kwargs)
        return torch.nextafter(result, torch.full_like(result, math.inf))

    monkeypatch.setattr(torch.linalg, "solve_triangular", one_ulp_up)
    assert numerics_fingerprint() != before


def test_recorded_beams_come_back_in_their_chunks_and_a_broken_folder_is_a_data_error(tmp_path):
    n = 10
    rng = np.random.default_rng(0)
    values = {k: rng.normal(size=n).astype("f4")
              for k in ("x", "y", "z", "omega_xx", "omega_xy", "omega_yy")}
    np.savez_compressed(tmp_path / "beams.npz", **values)
    (tmp_path / "chunks.csv").write_text("pings_end,beams_end,duration_s\n2,4,10.0\n5,10,10.0\n")
    beams = read_recorded_beams(tmp_path)
    np.testing.assert_array_equal(beams.z, values["z"])
    np.testing.assert_array_equal(beams.omega[:, 1], values["omega_xy"])
    assert beams.chunks == [(2, 4, 10.0), (5, 10, 10.0)]
    (tmp_path / "chunks.csv").unlink()
    with pytest.raises(DataError, match="cannot read the recorded beams"):
        read_recorded_beams(tmp_path)
