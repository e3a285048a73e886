"""The data cache that holds the real bathymetry of the named scenarios.

The cache folder is ``$BATHYPLAN_DATA`` when set, else a per-user cache folder. A file missing from
it is downloaded from its pinned public address and checked against its sha256; when that fails the
error says how to obtain the file by hand.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import platformdirs

from bathyplan.errors import DataError

ENV_VAR = "BATHYPLAN_DATA"


@dataclass(frozen=True)
class DataFile:
    """A file the project can fetch: its name in the cache, pinned address and checksum."""

    name: str
    url: str
    sha256: str


SH2007 = DataFile(
    name="sh2007.bag",
    url=(
        "https://raw.githubusercontent.com/hydroffice/ocean_data_science/"
        "a56a59cf97231884035f48fa224ab1ba12a1ff43/data/sh2007.bag"
    ),
    sha256="6b178640afac5d1cfef49af3a3d4247a783527e7c8dfbf53d82de4fe20e32615",
)


def cache_dir(environ: dict[str, str] | None = None) -> Path:
    """The data cache folder: ``$BATHYPLAN_DATA`` or the per-user cache folder."""
    env = os.environ if environ is None else environ
    if env.get(ENV_VAR):
        return Path(env[ENV_VAR]).expanduser()
    return Path(platformdirs.user_cache_dir("bathyplan"))


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file."""
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fetch(data: DataFile, directory: Path | None = None, timeout: float = 60.0) -> Path:
    """Path of ``data`` in the cache, downloading and verifying it first when it is missing.

    A file already in the cache is trusted (the cache may be read-only, as in CI); a downloaded
    one is checked against the pinned sha256 before it is moved into place.

    Raises:
        DataError: the file is missing and could not be downloaded or failed its checksum.
    """
    directory = cache_dir() if directory is None else Path(directory)
    target = directory / data.name
    if target.is_file():
        return target
    how_to = (f"download {data.url} (sha256 {data.sha256}) into {directory}, "
              f"or set {ENV_VAR} to a folder that holds {data.name}")
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, suffix=".part", delete=False) as tmp:
            tmp_path = Path(tmp.name)
            with urllib.request.urlopen(data.url, timeout=timeout) as response:
                shutil.copyfileobj(response, tmp)
    except (OSError, ValueError) as exc:
        if "tmp_path" in locals():
            tmp_path.unlink(missing_ok=True)
        raise DataError(f"{data.name} is not in the data cache and could not be downloaded "
                        f"({exc}); {how_to}") from None
    digest = sha256_of(tmp_path)
    if digest != data.sha256:
        tmp_path.unlink(missing_ok=True)
        raise DataError(f"downloaded {data.name} has sha256 {digest}, expected {data.sha256}; "
                        f"{how_to}")
    tmp_path.replace(target)
    return target
