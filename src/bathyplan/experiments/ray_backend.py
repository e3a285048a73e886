"""Campaign runs on Ray: a local instance, or a running cluster joined by its address.

Joining a cluster, as Ray starts one since token authentication became its default:

- The address is probed first (a TCP connection, 3 s), so a cluster that is not there is one
  line at once instead of Ray's 20 s of retries.
- The driver uses token authentication whenever a token is at hand, where Ray documents it
  (``RAY_AUTH_TOKEN``, the file named by ``RAY_AUTH_TOKEN_PATH``, else ``~/.ray/auth_token``):
  ``RAY_AUTH_MODE=token`` is set for it unless the user set a mode. A token-mode driver also joins
  a cluster without authentication, so this never hurts. A refused token is one line naming it.
- Every node that will run campaign tasks is asked, before any run, whether it can import the
  same bathyplan and see the campaign folder (which must be shared).

Runs on the cluster are as atomic and resumable as on the local pool (``run_one`` stages and
renames). A task whose node dies is retried by Ray (``max_retries``); a run whose task still
fails is recorded as failed, and the next resume redoes it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from bathyplan.errors import ConfigError

CONNECT_PROBE_S = 3.0
TASK_RETRIES = 3


def token_at_hand(environ: dict[str, str] | None = None) -> bool:
    """Whether a Ray authentication token is where Ray looks for one.

    Raises:
        ConfigError: ``RAY_AUTH_TOKEN_PATH`` names a file that cannot be read (Ray would abort).
    """
    env = os.environ if environ is None else environ
    if env.get("RAY_AUTH_TOKEN"):
        return True
    path = env.get("RAY_AUTH_TOKEN_PATH")
    if path:
        try:
            if Path(path).expanduser().read_text().strip():
                return True
        except OSError as exc:
            raise ConfigError(f"RAY_AUTH_TOKEN_PATH={path}: cannot read the Ray token "
                              f"({exc.strerror or exc})") from None
        raise ConfigError(f"RAY_AUTH_TOKEN_PATH={path}: the token file is empty")
    return (Path.home() / ".ray" / "auth_token").is_file()


def _probe_address(address: str) -> None:
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(f"--address {address!r}: give HOST:PORT of the Ray head node")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_PROBE_S).close()
    except OSError as exc:
        raise ConfigError(f"no Ray cluster answers at {address} ({exc.strerror or exc}); start "
                          f"one with 'ray start --head --port {port}' or check the address"
                          ) from None


def prepare_driver(address: str) -> None:
    """Probe the address and set the driver's environment; before ``import ray``, which reads
    the authentication mode and the log level when it is imported."""
    _probe_address(address)
    if "RAY_AUTH_MODE" not in os.environ and token_at_hand():
        os.environ["RAY_AUTH_MODE"] = "token"


@contextlib.contextmanager
def _stderr_held() -> Iterator[None]:
    """Hold what is written to file descriptor 2 (Ray's C++ core writes a retry warning a
    second while it cannot join, which would bury the one line that says what went wrong)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def join_cluster(ray: Any, address: str) -> None:
    """``ray.init`` on a running cluster (after :func:`prepare_driver`)."""
    try:
        with _stderr_held():
            ray.init(address=address, log_to_driver=False, logging_level=logging.ERROR)
    except ConnectionError:
        raise ConfigError(
            f"the Ray cluster at {address} did not accept this driver: its authentication token "
            f"is most likely missing or different here (Ray reads RAY_AUTH_TOKEN, "
            f"RAY_AUTH_TOKEN_PATH, then ~/.ray/auth_token; 'ray get-auth-token' on the head "
            f"prints it)") from None


def check_nodes(ray: Any, root: Path, version: str) -> None:
    """Every alive node with CPUs imports this bathyplan and sees the campaign folder.

    Raises:
        ConfigError: naming the first node that does not.
    """
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    def probe(folder: str) -> tuple[str, bool]:
        import bathyplan

        return bathyplan.__version__, Path(folder).is_dir()

    remote = ray.remote(num_cpus=0, max_retries=0)(probe)
    nodes = [n for n in ray.nodes() if n.get("Alive") and n.get("Resources", {}).get("CPU")]
    refs = {n["NodeManagerAddress"]: remote.options(
        scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)
    ).remote(str(root.resolve())) for n in nodes}
    for host, ref in refs.items():
        try:
            found, sees_folder = ray.get(ref, timeout=120)
        except ray.exceptions.RayError as exc:  # the node's own error, as one line
            cause = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
            raise ConfigError(f"Ray node {host} cannot run bathyplan ({cause[:200]}); install "
                              f"bathyplan {version} there") from None
        if found != version:
            raise ConfigError(f"Ray node {host} has bathyplan {found}, this driver {version}; "
                              f"install the same version on every node")
        if not sees_folder:
            raise ConfigError(f"Ray node {host} does not see the campaign folder {root}; it must "
                              f"be on a file system shared by every node")


def run_on_ray(
    run_one: Callable[..., dict[str, Any]],
    jobs: Sequence[tuple[Any, Any]],
    root: Path,
    workers: int,
    address: str | None,
    record: Callable[[dict[str, Any], int], None],
    force: bool,
) -> None:
    """Run ``run_one(spec, root, config, force)`` for every job on Ray, recording each result."""
    if address:
        prepare_driver(address)
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'bathyplan[ray]'") from None
    import bathyplan

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            join_cluster(ray, address)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     logging_level=logging.ERROR)
    try:
        if address:
            check_nodes(ray, root, bathyplan.__version__)
        remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(run_one)
        refs = {remote.remote(spec, root, config, force): spec for spec, config in jobs}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            spec = refs.pop(done[0])
            try:
                result = ray.get(done[0])
            except ray.exceptions.RayError as exc:  # a lost node or worker: redone on resume
                result = {"run": spec.label, "status": "failed",
                          "error": f"{type(exc).__name__}: {str(exc)[:500]}"}
            record(result, len(refs))
    finally:
        if started_here:
            ray.shutdown()
