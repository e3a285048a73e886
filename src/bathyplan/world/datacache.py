"""The data cache that holds the real bathymetry of the named scenarios.

The cache folder is ``$BATHYPLAN_DATA`` when set, else a per-user cache folder. A file missing from
it is downloaded from its pinned public address (at most :data:`MAX_DOWNLOAD_BYTES`) and checked
against its sha256; when that fails the error says how to obtain the file by hand. A file already in
the cache is checked too, so a damaged or different file is never used: its hash is remembered in
a ``NAME.sha256`` file beside it (with the file's size and modification time), where the cache is
writable, so it is computed once.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import platformdirs

from bathyplan.errors import DataError

ENV_VAR = "BATHYPLAN_DATA"
MAX_DOWNLOAD_BYTES = 1 << 30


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


def cached_sha256(path: Path) -> str:
    """sha256 of a cached file, remembered beside it while its size and modification time stay
    the same (not remembered where the cache is read-only)."""
    stat = path.stat()
    stamp = f"{stat.st_size} {stat.st_mtime_ns}"
    record = path.with_name(path.name + ".sha256")
    try:
        digest, _, kept = record.read_text().strip().partition(" ")
        if kept == stamp and len(digest) == 64:
            return digest
    except OSError:
        pass
    digest = sha256_of(path)
    try:
        record.write_text(f"{digest} {stamp}\n")
    except OSError:
        pass  # a read-only cache: the hash is computed again next time
    return digest


def fetch(data: DataFile, directory: Path | None = None, timeout: float = 60.0) -> Path:
    """Path of ``data`` in the cache, downloading it first when it is missing.

    Either way the file is checked against the pinned sha256 before it is used.

    Raises:
        DataError: the file in the cache differs from the pinned one, or it is missing and could
            not be downloaded or failed its checksum.
    """
    directory = cache_dir() if directory is None else Path(directory)
    target = directory / data.name
    how_to = (f"download {data.url} (sha256 {data.sha256}) into {directory}, "
              f"or set {ENV_VAR} to a folder that holds {data.name}")
    if target.is_file():
        try:
            digest = cached_sha256(target)
        except OSError as exc:
            raise DataError(f"cannot read {target}: {exc.strerror or exc}") from None
        if digest != data.sha256:
            raise DataError(f"{target} has sha256 {digest}, not the pinned {data.sha256}: it is "
                            f"damaged or another file; delete it to download it again, or "
                            f"{how_to}")
        return target
    try:
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=directory, suffix=".part", delete=False) as tmp:
            tmp_path = Path(tmp.name)
            with urllib.request.urlopen(data.url, timeout=timeout) as response:
                _copy_limited(response, tmp, MAX_DOWNLOAD_BYTES)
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


def _copy_limited(source, target, limit: int) -> None:
    copied = 0
    for block in iter(lambda: source.read(1 << 20), b""):
        copied += len(block)
        if copied > limit:
            raise ValueError(f"the download is larger than {limit >> 20} MiB")
        target.write(block)
