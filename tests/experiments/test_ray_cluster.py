"""The campaign on a real Ray cluster, started the way a user starts one (``ray start --head``,
token authentication as Ray's default), and the failures of joining one."""

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("ray")

BIN = Path(sys.executable).parent
TINY = ("[sonar]\nn_beams = 16\nping_rate = 2.0\n[map]\nnum_inducing = 16\nminibatch = 128\n"
        "steps_per_second = 0.5\n[metrics]\ninterval = 100.0\nstride = 8\n"
        "save_checkpoints = false\n[bo]\nnum_restarts = 1\nraw_samples = 16\nmaxiter = 10\n"
        "mc_samples = 16\nheading_initial = 4\nheading_iterations = 1\n")


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _group_alive(pgid: int) -> bool:
    """Whether a process of the group still runs (zombies, which a container's init may never
    reap, do not count)."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            return True
    return False


@pytest.fixture
def ray_head(tmp_path):
    """A head node in its own process group and temporary folder, with a token of its own;
    stops exactly the processes it started."""
    token = tmp_path / "ray_token"
    token.write_text(secrets.token_hex(32))
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["RAY_AUTH_TOKEN_PATH"] = str(token)
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="rh", dir="/tmp")  # short: Ray's socket paths have a limit
    log = (tmp_path / "head.log").open("w")
    head = subprocess.Popen(
        [str(BIN / "ray"), "start", "--head", "--port", str(port), "--num-cpus", "2",
         "--include-dashboard", "false", "--disable-usage-stats", "--temp-dir", temp, "--block"],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.time() + 90
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            assert head.poll() is None, (tmp_path / "head.log").read_text()
            time.sleep(0.5)
    else:
        os.killpg(head.pid, signal.SIGKILL)
        pytest.fail("the Ray head did not start")
    yield f"127.0.0.1:{port}", env
    os.killpg(head.pid, signal.SIGTERM)
    deadline = time.time() + 30
    while time.time() < deadline and _group_alive(head.pid):
        time.sleep(0.5)
    if _group_alive(head.pid):
        os.killpg(head.pid, signal.SIGKILL)
    head.wait(timeout=10)
    log.close()
    shutil.rmtree(temp, ignore_errors=True)
    assert not _group_alive(head.pid)


def _campaign(out: Path, cfg: Path, *extra: str) -> list[str]:
    return [str(BIN / "bathyplan"), "campaign", "--scenarios", "synthetic", "--planners",
            "lawnmower,myopic", "--seeds", "1", "--budget", "120", "--out", str(out),
            "--config", str(cfg), "--workers", "2", "--no-progress", *extra]


def test_a_campaign_on_a_head_node_with_default_authentication_matches_the_local_pool(
        tmp_path, ray_head):
    address, env = ray_head
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    local = subprocess.run(_campaign(tmp_path / "local", cfg), capture_output=True, text=True,
                           timeout=600, env=env)
    assert local.returncode == 0, local.stderr
    cluster = subprocess.run(_campaign(tmp_path / "cluster", cfg, "--backend", "ray",
                                       "--address", address),
                             capture_output=True, text=True, timeout=600, env=env)
    assert cluster.returncode == 0, cluster.stderr
    runs = sorted(str(p.parent.relative_to(tmp_path / "local"))
                  for p in (tmp_path / "local").glob("*/*/seed*/summary.json"))
    assert len(runs) == 2
    for run in runs:
        metrics = (tmp_path / "local" / run / "metrics.csv").read_bytes()
        assert metrics == (tmp_path / "cluster" / run / "metrics.csv").read_bytes(), run

    # The same cluster with a wrong token: one line naming the token, exit 2, bounded time.
    started = time.time()
    refused = subprocess.run(_campaign(tmp_path / "refused", cfg, "--backend", "ray",
                                       "--address", address),
                             capture_output=True, text=True, timeout=120,
                             env={**env, "RAY_AUTH_TOKEN": "not-the-token"})
    assert refused.returncode == 2 and time.time() - started < 90
    lines = refused.stderr.strip().splitlines()
    assert len(lines) == 1 and "token" in lines[0] and "Traceback" not in refused.stderr


def test_an_address_with_nothing_listening_is_one_line_within_seconds(tmp_path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    started = time.time()
    proc = subprocess.run(_campaign(tmp_path / "c", cfg, "--backend", "ray", "--address",
                                    f"127.0.0.1:{_free_port()}"),
                          capture_output=True, text=True, timeout=60)
    # Loose on purpose: the time includes the interpreter's start and Ray's import, which took
    # 15 s once on a loaded 2-core machine; the probe itself gives up after 3 s.
    assert proc.returncode == 2 and time.time() - started < 40
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no Ray cluster answers" in lines[0]


def test_a_node_without_the_same_bathyplan_is_named(monkeypatch, tmp_path):
    import ray

    import bathyplan
    from bathyplan.errors import ConfigError
    from bathyplan.experiments.ray_backend import check_nodes

    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        check_nodes(ray, tmp_path, bathyplan.__version__)  # the same: accepted
        with pytest.raises(ConfigError, match="install the same version"):
            check_nodes(ray, tmp_path, "9.9.9")
        with pytest.raises(ConfigError, match="shared"):
            check_nodes(ray, tmp_path / "not-there", bathyplan.__version__)
    finally:
        ray.shutdown()
