import json

import pytest
from PIL import Image

from bathyplan.cli.main import main
from bathyplan.errors import DataError
from bathyplan.survey.animation import animate_run

FAST = ["--beams", "16", "--ping-rate", "2", "--no-progress", "--inducing", "16",
        "--steps-per-second", "0.5", "--metrics-interval", "100", "--stride", "8", "--no-figure"]


def test_the_time_lapse_has_one_frame_per_checkpoint(tmp_path):
    out = tmp_path / "run"
    config = tmp_path / "no-endgame.toml"  # on 300 m the endgame would fly every plan: no candidates
    config.write_text("[bo]\nendgame = false\n")
    assert main(["survey", "--scenario", "synthetic", "--planner", "myopic", "--budget", "300",
                 "--config", str(config), *FAST, "--out", str(out)]) == 0
    checkpoints = len(list((out / "checkpoints").glob("map_*.pt")))
    plans = [json.loads(line) for line in (out / "plans.jsonl").read_text().splitlines()]
    # What the frames draw: each plan's viewpoint among the candidates it was chosen from.
    assert all(p["viewpoint"] in p["candidates"] for p in plans[1:])
    gif, frames = animate_run(out)
    assert frames == checkpoints >= 3
    assert Image.open(gif).n_frames == checkpoints


def test_a_run_without_a_map_has_nothing_to_animate(tmp_path):
    out = tmp_path / "run"
    assert main(["survey", "--scenario", "synthetic", "--budget", "100", "--no-map", *FAST,
                 "--out", str(out)]) == 0
    with pytest.raises(DataError, match="no map checkpoints"):
        animate_run(out)
