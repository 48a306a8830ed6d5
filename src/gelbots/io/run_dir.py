"""Run directories: creation with overwrite protection, atomic JSON files, ``meta.json``.

A run directory holds everything one run writes: ``meta.json`` (provenance, written first,
:func:`write_meta`), the series (``series.h5`` + ``series.xdmf``), checkpoints, tables and
figures. A directory containing ``meta.json`` is recognised as a run directory.
"""

from __future__ import annotations

import os
import platform
import shutil
import socket
import subprocess
import sys
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import gelbots
from gelbots.errors import GelbotsInputError, RunDirectoryNotEmpty
from gelbots.io.atomic import atomic_write_json

META_FILE = "meta.json"
_GIT_TIMEOUT_S = 5.0


def create_run_dir(path: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """Create (or, with ``overwrite``, empty) a run directory.

    Parameters
    ----------
    path : path-like
        The run directory; missing parents are created.
    overwrite : bool
        Allow reusing an existing non-empty directory. Its content is then deleted, so stale
        checkpoints or frames cannot mix with the new run. For safety this is done only when
        the directory is a previous run directory (contains ``meta.json``).

    Returns
    -------
    pathlib.Path
        The (empty or pre-existing empty) directory.

    Raises
    ------
    GelbotsInputError
        If ``path`` is a file; if the directory is not empty and ``overwrite`` is False; if
        ``overwrite`` is True but the non-empty directory is not a run directory; if it
        cannot be created (a parent is a file, no permission) or is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise GelbotsInputError(f"run directory {path} exists and is not a directory")
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise RunDirectoryNotEmpty(path)
        if not (path / META_FILE).is_file():
            raise GelbotsInputError(
                f"run directory {path} is not empty and has no {META_FILE}, so it is not a "
                "gelbots run directory; refusing to delete its content even with overwrite"
            )
        _empty_directory(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = (error.strerror or str(error)).lower()
        raise GelbotsInputError(f"run directory {path} cannot be created: {reason}") from None
    require_writable(path)
    return path


def require_writable(directory: str | os.PathLike[str]) -> None:
    """Check that files can be created in an existing ``directory`` (before any compute).

    Raises
    ------
    GelbotsInputError
        If it is not writable (permissions, a read-only file system).
    """
    if not os.access(directory, os.W_OK | os.X_OK):
        raise GelbotsInputError(f"run directory {directory} is not writable")


def _empty_directory(path: Path) -> None:
    for entry in path.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as JSON atomically; numpy scalars and arrays are converted.

    Parameters
    ----------
    path : path-like
        Output file.
    obj : object
        JSON-serialisable after conversion (numpy values, tuples, paths, dataclasses).
    indent : int or None
        Indentation; None writes one line.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    atomic_write_json(path, obj, indent=indent)
    return Path(path)


def _run_git(directory: Path, *args: str) -> str | None:
    try:
        result = subprocess.run(
            ["git", "-C", str(directory), *args],
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            check=True,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip()


def git_commit() -> str | None:
    """Commit of the git checkout the ``gelbots`` package is imported from, or None.

    None when git is missing, the package is not inside a checkout, or the package's files
    are not tracked by that checkout (e.g. a virtualenv inside some other repository).
    """
    package_dir = Path(gelbots.__file__).resolve().parent
    if _run_git(package_dir, "ls-files", "--error-unmatch", "__init__.py") is None:
        return None
    return _run_git(package_dir, "rev-parse", "HEAD") or None


def _git_dirty() -> bool | None:
    package_dir = Path(gelbots.__file__).resolve().parent
    status = _run_git(package_dir, "status", "--porcelain", "--untracked-files=no")
    return None if status is None else bool(status)


def _jax_info() -> tuple[str | None, list[str]]:
    try:
        import jax

        return jax.__version__, [str(device) for device in jax.devices()]
    except Exception:  # noqa: BLE001 - provenance must never stop a run
        return None, []


def run_metadata() -> dict[str, Any]:
    """Provenance of the current process.

    Returns
    -------
    dict
        ``gelbots_version``, ``git_commit`` (str or None), ``git_dirty`` (bool or None:
        uncommitted changes to tracked files), ``started_at`` (ISO 8601, UTC), ``host``,
        ``platform``, ``python_version``, ``numpy_version``, ``jax_version``, ``jax_devices``
        (list of str), ``argv`` (list of str).
    """
    import numpy

    commit = git_commit()
    jax_version, devices = _jax_info()
    return {
        "gelbots_version": gelbots.__version__,
        "git_commit": commit,
        "git_dirty": _git_dirty() if commit else None,
        "started_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "python_version": platform.python_version(),
        "numpy_version": numpy.__version__,
        "jax_version": jax_version,
        "jax_devices": devices,
        "argv": list(sys.argv),
    }


def write_meta(run_dir: str | os.PathLike[str], extra: Mapping[str, Any] | None = None) -> Path:
    """Write ``<run_dir>/meta.json``: :func:`run_metadata` updated with ``extra``.

    Parameters
    ----------
    run_dir : path-like
        Existing run directory.
    extra : mapping, optional
        More keys (scenario name, seed, parameters ...); they override the standard keys of
        the same name.

    Returns
    -------
    pathlib.Path
        The written ``meta.json``.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise GelbotsInputError(f"run directory {run_dir} does not exist")
    meta = run_metadata() | dict(extra or {})
    return write_json(run_dir / META_FILE, meta)
