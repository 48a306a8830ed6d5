"""Figures of a design study: the objective against the evaluation, the variables of every
design (parallel coordinates), and the Pareto front of stride against speed."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.plotting.walk import save_figure

from matplotlib import cm, colormaps, colors  # isort: skip
from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def history_figure(numbers, values, feasible, label: str):
    """The objective of every evaluation (infeasible ones marked at the bottom) and the best
    so far.

    Parameters
    ----------
    numbers : array, shape (N,)
        Trial numbers, in the order they were run.
    values : array, shape (N,)
        Objective values (NaN where infeasible).
    feasible : bool array, shape (N,)
    label : str
        Axis label of the objective, with its unit.
    """
    numbers, values = np.asarray(numbers), np.asarray(values, dtype=float)
    feasible = np.asarray(feasible, dtype=bool)
    fig = _new_figure(6.4, 3.8)
    ax = fig.add_subplot()
    ax.plot(numbers[feasible], values[feasible], "o", color="tab:blue", ms=4, label="feasible")
    shown = values[feasible]
    if shown.size:
        best = np.fmax.accumulate(np.where(feasible, values, -np.inf))
        ax.step(
            numbers,
            np.where(np.isfinite(best), best, np.nan),
            where="post",
            color="tab:red",
            label="best so far",
        )
        floor = shown.min()
        ax.plot(
            numbers[~feasible],
            np.full((~feasible).sum(), floor),
            "x",
            color="0.5",
            label="infeasible",
        )
    ax.set_xlabel("evaluation (trial number)")
    ax.set_ylabel(label)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def parallel_figure(columns: Mapping[str, Sequence[float]], values, label: str):
    """Parallel coordinates: every feasible design as a line through its variables (each axis
    scaled to its range), coloured by the objective.

    Parameters
    ----------
    columns : mapping of str to array, shape (N,)
        Variable name -> values (bools as 0/1).
    values : array, shape (N,)
        Objective of each design.
    label : str
        Colour-bar label.
    """
    names = list(columns)
    data = np.array([np.asarray(columns[n], dtype=float) for n in names])  # (V, N)
    low, high = data.min(axis=1, keepdims=True), data.max(axis=1, keepdims=True)
    scaled = (data - low) / np.where(high > low, high - low, 1.0)
    values = np.asarray(values, dtype=float)
    fig = _new_figure(max(4.0, 1.2 * len(names) + 2), 3.8)
    ax = fig.add_subplot()
    span = (values.min(), values.max()) if values.size else (0.0, 1.0)
    norm = colors.Normalize(*span)
    cmap = colormaps["viridis"]
    for k in np.argsort(values):
        ax.plot(range(len(names)), scaled[:, k], color=cmap(norm(values[k])), lw=1, alpha=0.8)
    ax.set_xticks(
        range(len(names)),
        [
            f"{n}\n{lo:.3g}..{hi:.3g}"
            for n, lo, hi in zip(names, low[:, 0], high[:, 0], strict=True)
        ],
        fontsize=7,
    )
    ax.set_yticks([0, 1], ["low", "high"])
    mappable = cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(mappable, ax=ax, label=label)
    return fig


def pareto_figure(stride, speed, front):
    """Stride per cycle against speed of every feasible design; the Pareto front joined.

    Parameters
    ----------
    stride, speed : array, shape (N,)
        Δ0 per cycle and µm/h.
    front : bool array, shape (N,)
        Designs on the Pareto front.
    """
    stride, speed = np.asarray(stride, dtype=float), np.asarray(speed, dtype=float)
    front = np.asarray(front, dtype=bool)
    fig = _new_figure(5.0, 4.0)
    ax = fig.add_subplot()
    ax.plot(speed, stride, "o", color="0.6", ms=4, label="designs")
    order = np.argsort(speed[front])
    ax.plot(speed[front][order], stride[front][order], "o-", color="tab:red", label="Pareto front")
    ax.set_xlabel("speed (µm/h)")
    ax.set_ylabel("stride (Δ0 per cycle)")
    ax.legend(fontsize=8)
    return fig


def plot_figure(path: str | os.PathLike, fig) -> Path:
    """Write one of these figures atomically; returns the path."""
    return save_figure(fig, path)


__all__ = ["history_figure", "parallel_figure", "pareto_figure", "plot_figure"]
