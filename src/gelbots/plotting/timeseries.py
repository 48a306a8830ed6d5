"""Time series of run outputs: gel size lam(t) against its equilibrium, and figure stacking.

:func:`plot_stretch_history` draws one or more stretch curves against time in tau0 (seconds on
a secondary axis when a conversion is given), with reference values such as the homogeneous
equilibrium lam(T1) as dashed horizontal lines. :func:`save_stacked` writes several figures
one above the other into a single PNG.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from PIL import Image

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.errors import GelbotsInputError
from gelbots.io import atomic_path
from gelbots.plotting.walk import save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip

_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")


def stretch_figure(
    times,
    curves: Mapping[str, np.ndarray],
    references: Mapping[str, float] | None = None,
    seconds_per_tau0: float | None = None,
    ylabel: str = r"stretch $\lambda$",
    title: str | None = None,
    colors: Mapping[str, str] | None = None,
) -> Figure:
    """Stretch (or any size measure) against time.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times in tau0.
    curves : mapping label -> array (F,)
        Curves to draw (solid, one colour each).
    references : mapping label -> float, optional
        Horizontal dashed lines (e.g. ``{"equilibrium λ(15 °C)": 1.837}``).
    seconds_per_tau0 : float, optional
        Adds a secondary time axis in hours.
    ylabel : str
        Label of the y axis.
    title : str, optional
        Axes title.
    colors : mapping label -> colour, optional
        Colours of some curves (e.g. :data:`gelbots.plotting.walk.LOOP_COLORS`); the others
        take the default cycle.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    GelbotsInputError
        On empty times or a curve of another length.
    """
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise GelbotsInputError(f"times must be a non-empty 1-D array, got shape {t.shape}")
    fig = Figure(figsize=(6.8, 4.2), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, (label, values) in enumerate(curves.items()):
        y = np.asarray(values, dtype=float)
        if y.shape != t.shape:
            raise GelbotsInputError(f"curve {label!r} has shape {y.shape}, times {t.shape}")
        color = (colors or {}).get(label, _COLORS[k % len(_COLORS)])
        ax.plot(t, y, color=color, lw=1.6, marker=".", ms=3, label=label)
    for k, (label, value) in enumerate((references or {}).items()):
        ax.axhline(value, color="0.25", ls=("--", ":", "-.")[k % 3], lw=1.1, label=label)
    ax.set_xlabel(r"time $t$ ($\tau_0$)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    if seconds_per_tau0:
        hours = seconds_per_tau0 / 3600.0
        top = ax.secondary_xaxis("top", functions=(lambda x: x * hours, lambda h: h / hours))
        top.set_xlabel(rf"time (h, $\tau_0$ = {seconds_per_tau0:g} s)", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def plot_stretch_history(path: str | os.PathLike, times, curves, **options) -> Path:
    """Write :func:`stretch_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(stretch_figure(times, curves, **options), path)


def _rgb(fig: Figure) -> np.ndarray:
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def save_stacked(path: str | os.PathLike, figures: Sequence[Figure]) -> Path:
    """Render figures one above the other (centred, white padding) into one PNG, atomically.

    Parameters
    ----------
    path : path-like
        Output ``.png`` file; its directory must exist.
    figures : sequence of matplotlib.figure.Figure
        At least one.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    if path.suffix.lower() != ".png" or not figures:
        raise GelbotsInputError(f"save_stacked needs a .png path and figures, got {path}")
    images = [_rgb(fig) for fig in figures]
    width = max(image.shape[1] for image in images)
    rows = []
    for image in images:
        pad = width - image.shape[1]
        rows.append(
            np.pad(image, ((0, 0), (pad // 2, pad - pad // 2), (0, 0)), constant_values=255)
        )
    with atomic_path(path) as temporary:
        Image.fromarray(np.concatenate(rows)).save(temporary, format="PNG")
    return path
