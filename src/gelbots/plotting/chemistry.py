"""The figure of a run with a solution box (``chemistry.png``, docs/chemistry.md): the
reaction's heating theta and the stretch of every region against time, and for a bot its
centroid, over the protocol steps (a fuel supply switched by the steps: their bands and labels).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import as_step_intervals, require
from gelbots.plotting.walk import save_figure, shade_steps

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip


def chemistry_figure(
    times,
    heating: Mapping[str, np.ndarray],
    stretch: Mapping[str, np.ndarray],
    centroid_x=None,
    steps=(),
    title: str | None = None,
    note: str | None = None,
) -> Figure:
    """Heating and stretch of every region (and a bot's centroid) against time.

    Parameters
    ----------
    times : array (F,)
        Frame times, τ0.
    heating, stretch : mapping of str to array (F,)
        Per region: mean heating theta (K above the bath) and mean V^(1/3) of its elements.
    centroid_x : array (F,), optional
        x of a bot's centroid, Δ0 (a panel on top).
    steps : sequence of (t_start, t_end, label, temperatures, cycle)
        Protocol steps, shaded with their labels (may be empty).
    title : str, optional
    note : str, optional
        A line under the title (e.g. what theta(t) did).

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(times, dtype=float)
    require(t.ndim == 1 and t.size > 0, "times must be (F,), F >= 1")
    for name, curve in (*heating.items(), *stretch.items()):
        require(np.shape(curve) == t.shape, f"region {name!r}: curve shape must be {t.shape}")
    panels = [("bot centroid x (Δ0)", {"bot": centroid_x})] if centroid_x is not None else []
    panels += [("heating θ (K)", heating), (r"stretch $V^{1/3}$", stretch)]
    fig = Figure(figsize=(7.0, 2.3 * len(panels) + 0.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    intervals = as_step_intervals(steps)
    span = max(float(t[-1] - t[0]), 1e-12)
    first = None
    for k, (label, curves) in enumerate(panels):
        ax = fig.add_subplot(len(panels), 1, k + 1, sharex=first)
        first = first or ax
        shade_steps(ax, intervals, span)
        for index, (name, curve) in enumerate(curves.items()):
            color = "black" if name == "bot" else f"C{index % 10}"
            ax.plot(t, np.asarray(curve, dtype=float), color=color, lw=1.6, label=name)
        if len(curves) > 1:
            ax.legend(fontsize=8, loc="best")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    first.figure.axes[-1].set_xlabel("t (τ0)")
    heading = title or "chemistry"
    fig.suptitle(heading if note is None else f"{heading}\n{note}", fontsize=10)
    return fig


def plot_chemistry(path: str | os.PathLike, times, heating, stretch, **options) -> Path:
    """Write :func:`chemistry_figure` to ``path`` (.png/.pdf/.svg) atomically; returns it."""
    return save_figure(chemistry_figure(times, heating, stretch, **options), path)


__all__ = ["chemistry_figure", "plot_chemistry"]
