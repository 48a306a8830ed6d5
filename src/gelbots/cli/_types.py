"""Value types of the command-line options that plain ``int``/``float`` options with bounds
and ``Enum`` choices cannot express: each parser turns the text of one option into its value
or raises ``typer.BadParameter`` with the rule it broke (click then prints ``invalid value for
'--option': <rule>``, which :func:`gelbots.cli.main` turns into one ``error:`` line).

Parsers are passed as ``typer.Option(parser=..., metavar=...)``; the metavar shows the
expected form in ``--help``.
"""

from __future__ import annotations

import enum
import math
from typing import NewType

import numpy as np
import typer

from gelbots.physics.material import CLOSURE_MODELS, DENSITY_MODELS, STRAND_MODELS

#: Elements along x, y, z of a block (a tuple of 3 ints; a NewType so that typer reads the
#: option as one value, not as three).
Size3 = NewType("Size3", tuple)
#: Comma-separated numbers (a list of float) and a temperature grid (a float array, °C).
Numbers = NewType("Numbers", list)
Temperatures = NewType("Temperatures", np.ndarray)
#: Most temperatures of a ``start:stop:step`` range.
MAX_TEMPERATURES = 20001


def _choices(name: str, values) -> type[enum.Enum]:
    """A str Enum of ``values`` (typer lists them in --help and checks them)."""
    return enum.Enum(name, {value: value for value in values}, type=str)


StrandModel = _choices("StrandModel", STRAND_MODELS)
DensityModel = _choices("DensityModel", DENSITY_MODELS)
ClosureModel = _choices("ClosureModel", CLOSURE_MODELS)
FrictionLaw = _choices("FrictionLaw", ("drag", "coulomb"))
WalkRuns = _choices("WalkRuns", ("both", "noloops", "loops"))
Animation = _choices("Animation", ("gif", "mp4"))
SeriesCompression = _choices("SeriesCompression", ("gzip", "lzf", "none"))


def number(text: str) -> float:
    """A float (``inf`` allowed, ``nan`` not)."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise typer.BadParameter(f"{text!r} is not a number") from None
    if math.isnan(value):
        raise typer.BadParameter(f"{text!r} is not a number")
    return value


def positive(text: str) -> float:
    """A finite number > 0."""
    value = number(text)
    if not (math.isfinite(value) and value > 0):
        raise typer.BadParameter(f"{text!r} must be a finite number > 0")
    return value


def number_list(text: str) -> Numbers:
    """Comma-separated numbers, e.g. ``0,2,4,8,16``."""
    items = [item for item in str(text).split(",") if item.strip()]
    if not items:
        raise typer.BadParameter(f"{text!r} is empty: give comma-separated numbers")
    return Numbers([number(item) for item in items])


def temperatures(text: str) -> Temperatures:
    """``start:stop:step`` (stop included) or a comma-separated list of temperatures, °C."""
    text = str(text).strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise typer.BadParameter(f"{text!r} must be start:stop:step (°C)")
        start, stop, step = (number(p) for p in parts)
        if not all(math.isfinite(v) for v in (start, stop, step)):
            raise typer.BadParameter(f"{text!r} must use finite numbers")
        if step <= 0:
            raise typer.BadParameter(f"{text!r}: step must be > 0")
        if stop < start:
            raise typer.BadParameter(f"{text!r} is an empty range (stop < start)")
        count = math.floor((stop - start) / step + 1e-9) + 1
        if count > MAX_TEMPERATURES:
            raise typer.BadParameter(f"{text!r} has {count} points (at most {MAX_TEMPERATURES})")
        values = start + step * np.arange(count)
    else:
        values = np.array(number_list(text))
    if not np.all(np.isfinite(values)) or np.any(values <= -273.15):
        raise typer.BadParameter(f"{text!r} must be finite temperatures above -273.15 °C")
    return Temperatures(values)


def size3(text: str) -> Size3:
    """``4x4x8`` -> (4, 4, 8): elements along x, y, z, each >= 1."""
    parts = str(text).lower().replace("×", "x").split("x")
    try:
        size = tuple(int(p) for p in parts)
    except ValueError:
        raise typer.BadParameter(f"{text!r} must look like 4x4x8 (elements x, y, z)") from None
    if len(size) != 3 or min(size) < 1:
        raise typer.BadParameter(f"{text!r} must be 3 positive integers like 4x4x8")
    return Size3(size)


def blocks(text: str) -> tuple[str, ...]:
    """``L,M,R`` -> ("L", "M", "R"): distinct blocks of the gel bot."""
    names = tuple(b.strip().upper() for b in str(text).split(",") if b.strip())
    if not names or any(b not in ("L", "M", "R") for b in names):
        raise typer.BadParameter(f"{text!r} must name blocks among L, M, R (e.g. M)")
    if len(set(names)) != len(names):
        raise typer.BadParameter(f"{text!r} names a block twice")
    return names


def gap_or_rule(text: str) -> float | None:
    """``rule`` (None: the gap rule of the gel bot) or a gap > 0 in Δ0."""
    if str(text).strip().lower() == "rule":
        return None
    try:
        return positive(text)
    except typer.BadParameter:
        raise typer.BadParameter(f"{text!r} must be 'rule' or a number > 0 (Δ0)") from None
