"""Stimulus fields over a gel: element temperature and stretch against position, at several times.

:func:`plot_field_profiles` draws, for a few frames of a run, the temperature of every active
element (top) and its stretch V^(1/3) (bottom) against the element's current position along
one axis: a gel in a temperature gradient, or a warm band travelling across a bot. With light
(:mod:`gelbots.stimuli.light`) a middle panel marks the lit elements: their local intensity.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.errors import GelbotsInputError
from gelbots.plotting.walk import save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip


@dataclass(frozen=True)
class FieldProfile:
    """One frame's elements: position along the axis (Δ0), temperature (°C), stretch V^(1/3).

    Attributes
    ----------
    t : float
        Frame time, τ0.
    position, temperature, stretch : ndarray, shape (M,)
        One entry per active element.
    light : ndarray, shape (M,), or None
        Local light intensity of every element (None: no light).
    """

    t: float
    position: np.ndarray
    temperature: np.ndarray
    stretch: np.ndarray
    light: np.ndarray | None = None


def field_profiles_figure(
    profiles: Sequence[FieldProfile], axis: str = "x", title: str | None = None
) -> Figure:
    """Temperature and stretch of every element against its position, one colour per frame.

    Parameters
    ----------
    profiles : sequence of FieldProfile
        The frames to draw (at least one).
    axis : str
        Name of the position axis (label).
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not profiles:
        raise GelbotsInputError("field_profiles_figure needs at least one frame")
    lit = any(frame.light is not None for frame in profiles)
    fig = Figure(figsize=(6.8, 7.6 if lit else 5.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3 if lit else 2, 1, sharex=True)
    top, bottom = axes[0], axes[-1]
    colours = [f"C{k % 10}" for k in range(len(profiles))]
    for colour, frame in zip(colours, profiles, strict=True):
        label = f"t = {frame.t:.4g} τ0"
        top.plot(frame.position, frame.temperature, ".", color=colour, ms=3, label=label)
        bottom.plot(frame.position, frame.stretch, ".", color=colour, ms=3, label=label)
        if frame.light is not None:
            axes[1].plot(frame.position, frame.light, ".", color=colour, ms=3, label=label)
    top.set_ylabel("element temperature (°C)")
    if lit:
        axes[1].set_ylabel("light intensity (lit elements)")
    bottom.set_ylabel(r"element stretch $V^{1/3}$")
    bottom.set_xlabel(f"element centre {axis} ($\\Delta_0$)")
    for ax in axes:
        ax.grid(alpha=0.3)
    top.legend(fontsize=8, loc="best")
    if title:
        top.set_title(title, fontsize=10)
    return fig


def plot_field_profiles(path: str | os.PathLike, profiles, **options) -> Path:
    """Write :func:`field_profiles_figure` to ``path`` atomically; returns the path."""
    return save_figure(field_profiles_figure(profiles, **options), path)


__all__ = ["FieldProfile", "field_profiles_figure", "plot_field_profiles"]
