"""The figure of a sweep (``sweep.png``): the metric against every axis of the sweep.

One panel per axis. In the panel of axis A the points that share the values of every other
axis are joined by a line (one line per combination, labelled by it), so a 2 x 2 grid shows
two lines per panel rather than four unconnected points. An axis whose values are all
positive and span more than a decade is drawn on a log scale. Units come from
:data:`UNITS` (by the last part of the key path, e.g. ``plates.friction`` -> ``friction``).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import require
from gelbots.plotting.walk import save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip

#: Units of scenario-file keys (last part of the key path) and of summary.json metrics.
UNITS = {
    "friction": "τ0/Δ0 (drag law)",
    "top_friction": "τ0/Δ0 (drag law)",
    "loop_length": "Kuhn segments",
    "l": "Kuhn segments",
    "n": "Kuhn segments",
    "c0": "c0 v0",
    "temperature": "°C",
    "cold": "°C",
    "hot": "°C",
    "duration": "τ0",
    "cap": "τ0",
    "step_time": "τ0",
    "ramp": "τ0",
    "speed_tol": "Δ0/τ0",
    "tol": "Δ0/τ0",
    "gap": "Δ0",
    "top": "Δ0",
    "dt": "τ0",
    "dt_max": "τ0",
    "stride_mean": "Δ0 per cycle",
    "stride_mean_um": "µm per cycle",
    "contact_gap": "Δ0",
    "heat_rise": "K per unit reacted",
    "heating_final": "K",
}


def _label(key: str) -> str:
    unit = UNITS.get(key.rsplit(".", 1)[-1])
    return f"{key} ({unit})" if unit else key


def _is_number(value) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def _leaves(value, key: str = ""):
    """(last key, value) of every scalar inside nested tables and lists."""
    if isinstance(value, Mapping):
        return [leaf for k, v in value.items() for leaf in _leaves(v, str(k))]
    if isinstance(value, list | tuple):
        return [leaf for v in value for leaf in _leaves(v, key)]
    return [(key, value)]


def _text(value) -> str:
    """A value as a label: a number by %g; a table (e.g. six box faces) by its distinct
    leaves, ``heat = 0.02`` for six faces that hold the same."""
    if _is_number(value):
        return f"{value:g}"
    if isinstance(value, Mapping | list | tuple):
        leaves = dict.fromkeys(
            f"{k} = {v:g}" if _is_number(v) else f"{k} = {v}" for k, v in _leaves(value)
        )
        return ", ".join(leaves)
    return str(value)


def sweep_figure(
    rows: Sequence[Mapping],
    axes: Sequence[str],
    metric: str,
    title: str | None = None,
) -> Figure:
    """The metric against every axis of a sweep.

    Parameters
    ----------
    rows : sequence of mapping
        Finished points: every axis key and ``"value"`` (the metric).
    axes : sequence of str
        The key paths that vary.
    metric : str
        The summary.json key of the values.
    title : str, optional
        Figure title (default: "<metric> over <n> points").

    Returns
    -------
    matplotlib.figure.Figure
    """
    require(len(axes) > 0, "a sweep figure needs at least one axis")
    fig = Figure(figsize=(4.6 * len(axes), 3.8), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    for k, axis in enumerate(axes):
        ax = fig.add_subplot(1, len(axes), k + 1)
        others = [a for a in axes if a != axis]
        groups: dict[tuple, list] = {}
        for row in rows:
            groups.setdefault(tuple(_text(row.get(a)) for a in others), []).append(row)
        xs = [row.get(axis) for row in rows]
        numeric = all(_is_number(x) for x in xs)
        for index, (key, members) in enumerate(groups.items()):
            if numeric:
                members = sorted(members, key=lambda r: r.get(axis))
            x = [m.get(axis) if numeric else _text(m.get(axis)) for m in members]
            label = ", ".join(
                v if " = " in v else f"{a.rsplit('.', 1)[-1]} = {v}" for a, v in zip(others, key)
            )
            ax.plot(
                x, [m["value"] for m in members], "o-", color=f"C{index % 10}", label=label or None
            )
        positive = numeric and xs and min(xs) > 0
        if positive and max(xs) / min(xs) > 10.0:
            ax.set_xscale("log")
        ax.set_xlabel(_label(axis))
        ax.set_ylabel(_label(metric))
        ax.grid(alpha=0.3)
        if others:
            ax.legend(fontsize=7.5)
    fig.suptitle(title or f"{metric} over {len(rows)} points", fontsize=10)
    return fig


def plot_sweep_figure(path: str | os.PathLike, rows, axes, metric, **options) -> Path:
    """Write :func:`sweep_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(sweep_figure(rows, axes, metric, **options), path)


__all__ = ["UNITS", "plot_sweep_figure", "sweep_figure"]
