"""Checkpoints: exact, atomic HDF5 snapshots of a simulation's arrays and metadata.

File layout (``checkpoint_<step>.h5``)::

    /                   attributes: format = "gelbots-checkpoint",
                        schema_version = CHECKPOINT_SCHEMA_VERSION (int),
                        metadata = JSON text of the metadata dict
    /arrays/<name>      one dataset per array, with its exact dtype and shape (0-d included)
    /arrays/<group>/    a nested dict becomes a group (insertion order is kept)

Round trip: :func:`load_checkpoint` returns the same arrays bit for bit (dtype, byte order,
shape, NaN payloads, -0.0), always as ``numpy.ndarray`` (a scalar comes back as a 0-d array).
Supported dtypes: bool, signed and unsigned integers, floats (float16 ... float128 where numpy
has it) and complex. The metadata round-trips as JSON: Python ints and floats exactly (also
NaN and inf), numpy scalars become Python scalars and tuples become lists.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.io._json import to_jsonable
from gelbots.io.atomic import atomic_path

CHECKPOINT_SCHEMA_VERSION = 1
CHECKPOINT_FORMAT = "gelbots-checkpoint"
CHECKPOINT_PATTERN = re.compile(r"^checkpoint_(\d+)\.h5$")
_SUPPORTED_KINDS = "biufc"

ArrayTree = dict[str, "np.ndarray | ArrayTree"]


def checkpoint_name(step: int) -> str:
    """Conventional file name of the checkpoint at ``step``: ``checkpoint_000123.h5``."""
    if step < 0:
        raise ValueError(f"checkpoint step must be >= 0, got {step}")
    return f"checkpoint_{step:06d}.h5"


# --------------------------------------------------------------------------------------------
# Saving
# --------------------------------------------------------------------------------------------


def _check_key(key: Any, where: str) -> str:
    if not isinstance(key, str) or not key or "/" in key or "\0" in key or key == ".":
        raise GelbotsInputError(
            f"checkpoint array name {key!r} in {where!r}: use a non-empty string without '/' or NUL"
        )
    return key


def _as_array(value: Any, where: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in _SUPPORTED_KINDS:
        raise GelbotsInputError(
            f"checkpoint array {where!r} has dtype {array.dtype}; supported: bool, int, uint, "
            "float, complex"
        )
    return array


def _write_tree(group: h5py.Group, tree: Mapping[str, Any], where: str) -> None:
    for key, value in tree.items():
        name = _check_key(key, where)
        path = f"{where}/{name}"
        if isinstance(value, Mapping):
            _write_tree(group.create_group(name, track_order=True), value, path)
        else:
            group.create_dataset(name, data=_as_array(value, path))


def _metadata_text(metadata: Mapping[str, Any]) -> str:
    try:
        return json.dumps(to_jsonable(dict(metadata)), allow_nan=True)
    except (TypeError, ValueError) as error:
        raise GelbotsInputError(f"checkpoint metadata is not JSON-serialisable: {error}") from error


def save_checkpoint(
    path: str | os.PathLike[str],
    arrays: Mapping[str, Any],
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write a checkpoint atomically (a crash leaves the previous file, never a partial one).

    Parameters
    ----------
    path : path-like
        Output file, conventionally ``<dir>/checkpoint_<step:06d>.h5``
        (:func:`checkpoint_name`). Its directory must exist.
    arrays : mapping of str to array-like or nested mapping
        State arrays (numpy, JAX or anything ``numpy.asarray`` accepts, of a supported dtype);
        nested mappings become HDF5 groups. Names must be non-empty and contain no '/'.
    metadata : mapping, optional
        JSON-serialisable information (step, time, parameters, ...).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    GelbotsInputError
        For an unsupported dtype, a bad name or metadata that is not JSON-serialisable.
    """
    path = Path(path)
    text = _metadata_text(metadata or {})
    with atomic_path(path) as temporary, h5py.File(temporary, "w", track_order=True) as h5:
        h5.attrs["format"] = CHECKPOINT_FORMAT
        h5.attrs["schema_version"] = CHECKPOINT_SCHEMA_VERSION
        h5.attrs["metadata"] = text
        _write_tree(h5.create_group("arrays", track_order=True), arrays, "arrays")
    return path


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def _read_tree(group: h5py.Group) -> ArrayTree:
    tree: ArrayTree = {}
    for name, item in group.items():
        if isinstance(item, h5py.Group):
            tree[name] = _read_tree(item)
        else:
            tree[name] = np.asarray(item[...])
    return tree


def _check_header(h5: h5py.File, path: Path) -> dict[str, Any]:
    """Validate format and schema version; return the metadata."""
    if h5.attrs.get("format") != CHECKPOINT_FORMAT or "schema_version" not in h5.attrs:
        raise GelbotsInputError(f"{path} is not a gelbots checkpoint (no schema_version)")
    version = int(h5.attrs["schema_version"])
    if version != CHECKPOINT_SCHEMA_VERSION:
        raise GelbotsInputError(
            f"checkpoint {path} has schema_version {version}; this gelbots reads schema_version "
            f"{CHECKPOINT_SCHEMA_VERSION}"
        )
    try:
        metadata = json.loads(h5.attrs["metadata"])
    except (KeyError, TypeError, ValueError) as error:
        raise GelbotsInputError(f"checkpoint {path} has missing or corrupt metadata") from error
    if "arrays" not in h5 or not isinstance(h5["arrays"], h5py.Group):
        raise GelbotsInputError(f"checkpoint {path} has no /arrays group")
    return metadata


def _open(path: Path) -> h5py.File:
    if not path.is_file():
        raise GelbotsInputError(f"checkpoint {path} does not exist")
    try:
        return h5py.File(path, "r")
    except OSError as error:
        raise GelbotsInputError(
            f"checkpoint {path} is not a readable HDF5 file (corrupt or truncated): {error}"
        ) from error


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[ArrayTree, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Parameters
    ----------
    path : path-like
        The checkpoint file.

    Returns
    -------
    arrays : dict
        Same names and nesting as saved; leaves are ``numpy.ndarray`` with the saved dtype and
        shape.
    metadata : dict
        The saved metadata (after its JSON round trip).

    Raises
    ------
    GelbotsInputError
        If the file is missing, unreadable, corrupt, not a checkpoint, or has another
        schema_version; the message names the path.
    """
    path = Path(path)
    with _open(path) as h5:
        metadata = _check_header(h5, path)
        try:
            arrays = _read_tree(h5["arrays"])
        except (OSError, KeyError, ValueError) as error:
            raise GelbotsInputError(f"checkpoint {path} is corrupt: {error}") from error
    return arrays, metadata


def is_valid_checkpoint(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` opens as a checkpoint of this schema (header and structure, no data)."""
    path = Path(path)
    try:
        with _open(path) as h5:
            _check_header(h5, path)
            h5["arrays"].visit(lambda _: None)
    except (GelbotsInputError, OSError, KeyError, ValueError, RuntimeError):
        return False
    return True


def latest_checkpoint(directory: str | os.PathLike[str]) -> Path | None:
    """The newest valid checkpoint in a directory.

    "Newest" is the largest step number in the name ``checkpoint_<step>.h5`` (not the
    modification time); files that fail :func:`is_valid_checkpoint` are skipped.

    Parameters
    ----------
    directory : path-like
        Directory to search (not recursive).

    Returns
    -------
    pathlib.Path or None
        None when the directory does not exist or holds no valid checkpoint.
    """
    directory = Path(directory)
    if not directory.is_dir():
        return None
    candidates = []
    for entry in directory.iterdir():
        match = CHECKPOINT_PATTERN.match(entry.name)
        if match and entry.is_file():
            candidates.append((int(match.group(1)), entry))
    for _, entry in sorted(candidates, reverse=True):
        if is_valid_checkpoint(entry):
            return entry
    return None
