"""Atomic file writes: a reader sees either the old file or the complete new one, never a half.

Every writer here follows the same recipe:

1. create a temporary file ``.<name>.<random>.tmp`` in the *same directory* as the target
   (``os.replace`` is atomic only within one file system);
2. let the caller write it completely (text, JSON, bytes, or an HDF5 file via h5py);
3. ``fsync`` the temporary file, ``os.replace`` it onto the target, ``fsync`` the directory
   (so the rename itself survives a power cut on POSIX systems);
4. if the writer raises, the temporary file is removed and the target is left untouched.

A process killed (SIGKILL, power cut) between steps 1 and 3 can leave its temporary file
behind, but never a damaged target; :func:`remove_stale_temporaries` deletes such leftovers.

The temporary file is created with mode ``0o666`` filtered by the process umask, so the final
file gets the same permissions as one made by ``open(path, "w")``.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from gelbots.io._json import to_jsonable

_TMP_SUFFIX = ".tmp"
_TOKEN_BYTES = 6
#: The name of a temporary file of :func:`_temporary_name`.
_STALE_NAME = re.compile(rf"\..+\.[0-9a-f]{{{2 * _TOKEN_BYTES}}}{re.escape(_TMP_SUFFIX)}")


def _temporary_name(target: Path) -> Path:
    """Return a fresh temporary path beside ``target`` (hidden, random, ``.tmp`` suffix)."""
    return target.with_name(f".{target.name}.{secrets.token_hex(_TOKEN_BYTES)}{_TMP_SUFFIX}")


def _create_empty(path: Path) -> None:
    """Create ``path`` exclusively (fails if it exists), honouring the umask."""
    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
    os.close(fd)


def _fsync_file(path: Path) -> None:
    """Flush the file's data to stable storage."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_directory(directory: Path) -> None:
    """Flush a directory entry (the rename) to stable storage; a no-op where unsupported."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open directories
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove_quietly(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path that replaces ``target`` atomically when the block succeeds.

    The temporary file already exists (empty) when the block starts; the caller may
    overwrite, truncate or reopen it with any library (``h5py.File(tmp, "w")``,
    ``meshio.write(tmp, ..., file_format=...)``, ``shutil.copyfile(old, tmp)`` ...), but must
    close it before the block ends.

    Parameters
    ----------
    target : path-like
        Final file path. Its directory must exist.

    Yields
    ------
    pathlib.Path
        The temporary path, ``.<name>.<random>.tmp`` in the target's directory.

    Raises
    ------
    FileNotFoundError
        If the target's directory does not exist.
    Exception
        Whatever the block raises; the temporary file is then removed and the target is
        unchanged.

    Examples
    --------
    >>> with atomic_path("run.h5") as tmp:  # doctest: +SKIP
    ...     with h5py.File(tmp, "w") as f:
    ...         f["x"] = 1.0
    """
    target = Path(target)
    temporary = _temporary_name(target)
    _create_empty(temporary)
    try:
        yield temporary
        _fsync_file(temporary)
        os.replace(temporary, target)
    except BaseException:
        _remove_quietly(temporary)
        raise
    _fsync_directory(target.parent)


@contextlib.contextmanager
def atomic_open(
    target: str | os.PathLike[str], mode: str = "w", encoding: str | None = "utf-8"
) -> Iterator[IO[Any]]:
    """Open a file object whose content replaces ``target`` atomically on success.

    Parameters
    ----------
    target : path-like
        Final file path. Its directory must exist.
    mode : {"w", "wb"}
        Text or binary writing.
    encoding : str or None
        Text encoding (ignored for ``"wb"``).

    Yields
    ------
    file object
        Writable file; it is flushed, closed and moved onto ``target`` when the block ends
        without an exception, and discarded otherwise.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open mode must be 'w' or 'wb', got {mode!r}")
    with atomic_path(target) as temporary:
        if mode == "wb":
            handle = open(temporary, "wb")
        else:
            handle = open(temporary, "w", encoding=encoding, newline="")
        with handle:
            yield handle


def atomic_write_text(target: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``target`` atomically (see :func:`atomic_path`)."""
    with atomic_open(target, "w", encoding=encoding) as handle:
        handle.write(text)


def atomic_write_bytes(target: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``target`` atomically (see :func:`atomic_path`)."""
    with atomic_open(target, "wb") as handle:
        handle.write(data)


def atomic_write_json(target: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> None:
    """Serialise ``obj`` as JSON and write it to ``target`` atomically.

    numpy scalars and arrays, tuples, sets and paths are converted first
    (see :func:`gelbots.io._json.to_jsonable`); the text is produced before the temporary
    file is created, so an unserialisable object leaves nothing behind.

    Parameters
    ----------
    target : path-like
        Final file path.
    obj : object
        JSON-serialisable after conversion.
    indent : int or None
        Indentation of the JSON text; None writes one line.
    """
    text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=True)
    atomic_write_text(target, text + "\n")


def remove_stale_temporaries_in(directory: str | os.PathLike[str]) -> list[Path]:
    """Delete every temporary file a killed atomic write left in ``directory`` (not in its
    subdirectories): names ``.<name>.<12 hex digits>.tmp``. Do not call this while another
    process may be writing there (e.g. when resuming a run).

    Returns
    -------
    list of pathlib.Path
        The removed files.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return []
    removed = []
    for entry in directory.iterdir():
        if _STALE_NAME.fullmatch(entry.name) and entry.is_file():
            _remove_quietly(entry)
            removed.append(entry)
    return removed


def remove_stale_temporaries(target: str | os.PathLike[str]) -> list[Path]:
    """Delete temporary files left beside ``target`` by a killed atomic write.

    Only names of the form ``.<target name>.<random>.tmp`` are touched. Do not call this
    while another process may be writing the same target.

    Parameters
    ----------
    target : path-like
        The file whose leftovers to remove.

    Returns
    -------
    list of pathlib.Path
        The removed files.
    """
    target = Path(target)
    prefix = f".{target.name}."
    removed = []
    if not target.parent.is_dir():
        return removed
    for entry in target.parent.iterdir():
        if entry.name.startswith(prefix) and entry.name.endswith(_TMP_SUFFIX):
            _remove_quietly(entry)
            removed.append(entry)
    return removed
