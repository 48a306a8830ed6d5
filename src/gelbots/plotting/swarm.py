"""Figures of a swarm run: every bot's trajectory, and the contact forces between gels as a
heat map of pairs against time. Units: time in τ0, lengths in Δ0, forces in (kT/v0) Δ0².
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.plotting.walk import save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_trajectories(
    path: str | os.PathLike,
    times,
    x,
    names: Sequence[str],
    steps: Sequence = (),
    title: str | None = None,
) -> Path:
    """Centroid x of every bot against time, the cycle starts marked.

    Parameters
    ----------
    path : path-like
        Output .png/.pdf/.svg.
    times : array (F,)
        Frame times, τ0.
    x : array (B, F)
        Centroid x of every bot, Δ0.
    names : sequence of str
        Bot names (B).
    steps : sequence of (t_start, t_end, name, temperatures, cycle)
        The protocol steps as run; a dotted line at the start of every cycle.
    title : str, optional
    """
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    for name, curve in zip(names, np.asarray(x), strict=True):
        ax.plot(times, curve, label=name)
    starts = sorted({s[0] for s in steps if s[4] >= 0 and s[2] == steps_first_name(steps)})
    for t in starts:
        ax.axvline(t, color="0.8", lw=0.8, ls=":")
    ax.set_xlabel(r"time ($\tau_0$)")
    ax.set_ylabel(r"centroid $x$ ($\Delta_0$)")
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def steps_first_name(steps: Sequence) -> str | None:
    """Name of the first step of a cycle (cycle index >= 0), or None without cycles."""
    for step in steps:
        if step[4] >= 0:
            return step[2]
    return None


def plot_contact_map(
    path: str | os.PathLike, times, forces, labels: Sequence[str], title: str | None = None
) -> Path:
    """|F_x| between every pair of gels against time, as a heat map (pairs × time).

    Parameters
    ----------
    path : path-like
    times : array (F,)
        Frame times, τ0.
    forces : array (pairs, F)
        Contact force magnitude along x, (kT/v0) Δ0².
    labels : sequence of str
        Pair names ("a|b").
    title : str, optional
    """
    forces = np.asarray(forces, dtype=float).reshape(len(labels), len(times))
    fig = _figure(7.0, 1.6 + 0.3 * max(len(labels), 1))
    ax = fig.add_subplot()
    if len(labels) and len(times) > 1:
        image = ax.pcolormesh(
            np.asarray(times), np.arange(len(labels)), forces, shading="nearest", cmap="magma"
        )
        fig.colorbar(image, ax=ax, label=r"$|F_x|$ ($kT/v_0\,\Delta_0^2$)")
    ax.set_yticks(range(len(labels)), labels)
    ax.set_xlabel(r"time ($\tau_0$)")
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


__all__ = ["plot_contact_map", "plot_trajectories", "steps_first_name"]
