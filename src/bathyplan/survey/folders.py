"""Run folders that are complete or absent: written under a temporary name, renamed into place.

A survey writes into a hidden sibling of its ``--out`` folder (``.NAME.partial-XXXXXXXX``) and
renames it to ``--out`` only when every file is written, ``summary.json`` last. A run killed at
any moment therefore leaves no folder at ``--out`` that looks complete; its leftover is hidden
and named as partial. An existing ``--out`` is replaced as a whole, and only when asked.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

from bathyplan.errors import ConfigError

PARTIAL = ".partial-"


def check_output_folder(out: Path, overwrite: bool) -> None:
    """Refuse an ``--out`` that cannot become a run folder, before any work starts."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise ConfigError(f"--out {out} exists and is not empty; give --overwrite to replace it")
    parent = out.resolve().parent
    if parent.exists() and not parent.is_dir():
        raise ConfigError(f"--out {out}: {parent} is not a folder")


@contextlib.contextmanager
def staged_folder(out: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a fresh temporary folder beside ``out``; on success it becomes ``out``.

    On an exception (or an interrupt) the temporary folder is deleted and ``out`` is left as it
    was. With ``overwrite`` an existing ``out`` is replaced as a whole.

    Raises:
        ConfigError: ``out`` exists and is not empty (without ``overwrite``), or is a file, or
            its parent cannot be created.
    """
    check_output_folder(out, overwrite)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = out.parent / f".{out.name}{PARTIAL}{uuid.uuid4().hex[:8]}"
        staging.mkdir()
    except OSError as exc:
        raise ConfigError(f"cannot create the run folder {out}: {exc.strerror or exc}") from None
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    replace_folder(staging, out)


def replace_folder(source: Path, target: Path) -> None:
    """Move the folder ``source`` to ``target``, replacing ``target`` as a whole if it exists.

    The old folder is first renamed aside, so at every moment ``target`` is either the old
    complete folder or the new one.
    """
    if target.is_dir() and any(target.iterdir()):
        aside = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(target, aside)
        os.replace(source, target)
        shutil.rmtree(aside, ignore_errors=True)
    else:
        os.replace(source, target)  # an empty folder is replaced by rename(2) itself
