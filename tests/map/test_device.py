"""The map on a CUDA device: a short survey and its plans, against the same run on the CPU.

Skipped where PyTorch has no CUDA device (as on CI); ``--device`` in the benchmarks measures the
speed.
"""

import json

import numpy as np
import pytest
import torch

from bathyplan.config import RunConfig
from bathyplan.map.svgp import MapConfig, OnlineMap
from bathyplan.planners.settings import BOConfig
from bathyplan.survey.runner import run_to_folder
from bathyplan.survey.settings import SurveyConfig
from bathyplan.world.area import SurveyArea
from bathyplan.world.scenarios import load_scenario
from bathyplan.world.sonar import SonarConfig

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")

# endgame off: on a 300 m survey it would fly every plan, and the tree would not plan on the map.
FAST_BO = BOConfig(num_restarts=1, raw_samples=16, maxiter=10, mc_samples=32,
                   heading_initial=4, heading_iterations=2, rollout_samples=16, value_across=6,
                   endgame=False)


def _config(device):
    return RunConfig(
        sonar=SonarConfig(n_beams=16, ping_rate=2.0),
        map=MapConfig(num_inducing=32, minibatch=256, steps_per_second=1.0, device=device),
        bo=FAST_BO, survey=SurveyConfig(budget=300.0, chunk_duration=20.0),
    ).replace("metrics", interval=100.0, stride=8, save_checkpoints=False)


def test_the_map_trains_and_predicts_on_cuda_like_on_the_cpu():
    area = SurveyArea.rectangle(0, 100, 0, 100)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, (2, 2000))
    z = -15.0 + 0.02 * x - 0.01 * y
    omega = np.tile([0.01, 0.0, 0.01], (len(x), 1))
    maps = {}
    for device in ("cpu", "cuda"):
        online = OnlineMap(area, MapConfig(num_inducing=36, minibatch=256, device=device),
                           depth_range=(-20.0, -10.0), seed=0)
        online.add_beams(x, y, z, omega)
        online.train(100)
        maps[device] = online
    gx, gy = np.meshgrid(np.linspace(0, 100, 30), np.linspace(0, 100, 30))
    cpu_mean, cpu_std = maps["cpu"].predict(gx, gy)
    gpu_mean, gpu_std = maps["cuda"].predict(gx, gy)
    np.testing.assert_allclose(gpu_mean, cpu_mean, atol=0.05)
    np.testing.assert_allclose(gpu_std, cpu_std, atol=0.05)
    snapshot = maps["cuda"].snapshot()
    assert snapshot.chol_kuu.device.type == "cpu"  # planners work on the CPU
    assert sum(maps["cuda"].events.values()) == 0


@pytest.mark.parametrize("planner", ["myopic", "nonmyopic"])
def test_a_survey_plans_on_a_map_trained_on_cuda(planner, tmp_path):
    scenario = load_scenario("synthetic")
    summaries = {}
    for device in ("cpu", "cuda"):
        out = tmp_path / device
        summaries[device] = run_to_folder(scenario, planner, _config(device), out, figures=False)
        plans = [json.loads(line) for line in (out / "plans.jsonl").read_text().splitlines()]
        assert not any("fallback" in p["outcome"] for p in plans)
        assert not any("failed" in p.get("layers", {}).values() for p in plans)
    gpu, cpu = summaries["cuda"], summaries["cpu"]
    assert sum(gpu["map_events"].values()) == 0
    assert gpu["rmse_final_m"] == pytest.approx(cpu["rmse_final_m"], rel=0.25)
