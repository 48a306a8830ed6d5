"""Conversion of numpy values (and a few other common types) into plain JSON values."""

from __future__ import annotations

import dataclasses
import enum
import os
from collections.abc import Mapping
from typing import Any

import numpy as np


def to_jsonable(obj: Any) -> Any:
    """Return ``obj`` with numpy and other non-JSON types replaced by JSON-native ones.

    Conversions: numpy booleans/integers/floats -> ``bool``/``int``/``float`` (exact);
    numpy arrays and array-likes with ``__array__`` (e.g. JAX arrays) -> nested lists; tuples
    and sets -> lists (sets sorted when possible); ``os.PathLike`` -> ``str``; enums -> their
    value; dataclass instances -> dicts. Mapping keys are kept as they are (``json`` turns
    int keys into strings). Anything else is returned unchanged, so ``json.dumps`` reports it.

    Parameters
    ----------
    obj : object
        Value to convert.

    Returns
    -------
    object
        A structure of dict, list, str, int, float, bool and None (where convertible).
    """
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Mapping):
        return {key: to_jsonable(value) for key, value in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(value) for value in obj]
    if isinstance(obj, (set, frozenset)):
        values = [to_jsonable(value) for value in obj]
        try:
            return sorted(values)
        except TypeError:
            return values
    if isinstance(obj, np.ndarray) or hasattr(obj, "__array__"):
        return np.asarray(obj).tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_jsonable(dataclasses.asdict(obj))
    return obj
