"""Walking gel bot figures: centroid track, strides per cycle, side-view gait (report Figs. 7-8).

Inputs are plain numpy data (see :mod:`gelbots.analysis`): frame times in τ0, centroid x in Δ0,
protocol steps ``(t_start, t_end, label, temperatures, cycle)``, and for the side views
:class:`SideSnapshot` records (node positions (3, X, Y, Z), a :class:`GelLayout`, plates).

The side view looks along y: every (i, k) column of elements is drawn as one quadrilateral,
the y-average of the x-z faces of its active elements, coloured by block (L, M, R) and
optionally shaded by a per-element field (darker = larger, e.g. the unfolded fraction p_U).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import (
    GelLayout,
    as_step_intervals,
    bot_centroid,
    cycles,
    mean_stride,
    mean_stride_cycles,
    require,
    step_frames,
)
from gelbots.io.atomic import atomic_path
from gelbots.units import MICRONS_PER_UNIT

from matplotlib.axes import Axes  # isort: skip
from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.collections import PolyCollection  # isort: skip
from matplotlib.colors import to_rgb  # isort: skip
from matplotlib.figure import Figure  # isort: skip
from matplotlib.lines import Line2D  # isort: skip
from matplotlib.patches import Patch  # isort: skip
from matplotlib.transforms import blended_transform_factory  # isort: skip

BLOCK_COLORS = {"L": "#4C72B0", "M": "#DD8452", "R": "#55A868"}
#: Colour of a gel with and without loops in every figure (walk, strides, sections, 3D shapes).
LOOP_COLORS = {"no loops": "#5B6C8F", "loops": "#C44E52"}
_OTHER_COLORS = ("#8172B3", "#C44E52", "#937860", "#DA8BC3", "#8C8C8C", "#CCB974", "#64B5CD")
PLATE_COLOR = "#7f7f7f"
REPORT_STRIDES = {"report, no loops": 3.2, "report, loops l = 4 in M": 7.0}  # Δ0 per cycle
_COOL_BAND, _HEAT_BAND, _OTHER_BAND = "#cfe3f7", "#f9d9d2", "#e6e6e6"
_PLAIN_SHADE = 0.85  # block colour strength without a shading field
_SHADE_RANGE = (0.25, 1.0)  # colour strength for field values vmin .. vmax


def check_series(positions, layout: GelLayout, n_frames: int, shading=None):
    """A series' node positions and optional shading field as float arrays, checked.

    Parameters
    ----------
    positions : array, shape (F, 3, X, Y, Z)
        Node positions per frame, Δ0.
    layout : GelLayout
    n_frames : int
        F, the number of frames.
    shading : array, shape (F, Nx, Ny, Nz), optional

    Returns
    -------
    positions, shading : ndarray (shading None when not given)
    """
    r = np.asarray(positions, dtype=float)
    require(
        r.ndim == 5 and r.shape[0] == n_frames,
        f"positions must have shape (F, 3, X, Y, Z) with F = {n_frames}; got {r.shape}",
    )
    if shading is not None:
        shading = np.asarray(shading, dtype=float)
        require(
            shading.shape == (n_frames, *layout.shape),
            f"shading must have shape (F, Nx, Ny, Nz) = {(n_frames, *layout.shape)}; "
            f"got {shading.shape}",
        )
    return r, shading


def save_figure(fig: Figure, path: str | os.PathLike) -> Path:
    """Write a figure atomically; the format follows the suffix (.png, .pdf, .svg).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        Figure to write.
    path : path-like
        Output file; its directory must exist.

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    require(fmt in ("png", "pdf", "svg"), f"figure path {path} must end in .png, .pdf or .svg")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt)
    return path


def _new_figure(width: float, height: float, dpi: float = 110) -> Figure:
    fig = Figure(figsize=(width, height), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def block_color(name: str, index: int) -> str:
    """Colour of a block: fixed for L, M, R, a qualitative palette for other names."""
    return BLOCK_COLORS.get(name, _OTHER_COLORS[index % len(_OTHER_COLORS)])


def series_color(label: str, index: int) -> str:
    """Colour of a run or curve: :data:`LOOP_COLORS` for "loops" / "no loops" (also as the
    start of a label, e.g. "loops l = 4 in M"), else the matplotlib cycle."""
    for name in sorted(LOOP_COLORS, key=len, reverse=True):  # "no loops" before "loops"
        if label.lower().startswith(name):
            return LOOP_COLORS[name]
    return f"C{index % 10}"


def time_unit(seconds: float) -> tuple[str, float]:
    """A readable unit for a time span: ("min", 60), ("h", 3600) or ("d", 86400)."""
    if seconds > 3 * 86400:
        return "d", 86400.0
    if seconds > 3 * 3600:
        return "h", 3600.0
    return "min", 60.0


def format_temperatures(temperatures: Mapping[str, float], order: Sequence[str] = ()) -> str:
    """``"L 15 °C, M 15 °C, R 30 °C"``: regions in ``order`` first, then the others."""
    names = [n for n in order if n in temperatures]
    names += [n for n in temperatures if n not in names]
    return ", ".join(f"{n} {temperatures[n]:g} °C" for n in names)


# ---------------------------------------------------------------------------------------------
# Centroid track


@dataclass(frozen=True, eq=False)
class WalkRun:
    """One run for :func:`plot_walk`.

    Parameters
    ----------
    label : str
        Legend label, e.g. ``"no loops"``.
    times : array, shape (F,)
        Frame times, τ0.
    centroid_x : array, shape (F,)
        x of the bot centroid, Δ0.
    steps : sequence of (t_start, t_end, label, temperatures, cycle)
        Protocol steps (shaded behind the curves); may be empty.
    """

    label: str
    times: np.ndarray
    centroid_x: np.ndarray
    steps: tuple = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        x = np.asarray(self.centroid_x, dtype=float)
        require(t.ndim == 1 and t.size > 0, f"run {self.label!r}: times must be (F,), F >= 1")
        require(
            x.shape == t.shape,
            f"run {self.label!r}: centroid_x shape {x.shape} must equal times shape {t.shape}",
        )
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "centroid_x", x)
        object.__setattr__(self, "steps", as_step_intervals(self.steps))


def _band_color(label: str) -> str:
    word = label.split(" ")[0].lower()
    # a light-driven gait darkens (swells, like cooling) and lights (collapses, like heating)
    bands = {"cool": _COOL_BAND, "darken": _COOL_BAND, "heat": _HEAT_BAND, "light": _HEAT_BAND}
    return bands.get(word, _OTHER_BAND)


def shade_steps(ax: Axes, steps, t_range: float) -> None:
    """Step bands (blue: cooling, red: heating, grey: other) with labels, cycle boundaries.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        Axes with time (τ0) along x.
    steps : sequence of StepInterval
        The protocol steps (:func:`gelbots.analysis.as_step_intervals`).
    t_range : float
        Time span of the axes, τ0 (steps shorter than 1.4 % of it get no label).
    """
    text_at_top = blended_transform_factory(ax.transData, ax.transAxes)
    for index, step in enumerate(steps):
        ax.axvspan(
            step.t_start,
            step.t_end,
            color=_band_color(step.label),
            alpha=0.9 if index % 2 == 0 else 0.55,
            lw=0,
            zorder=0,
        )
        if (step.t_end - step.t_start) / t_range > 0.014:
            ax.text(
                0.5 * (step.t_start + step.t_end),
                0.98,
                step.label,
                transform=text_at_top,
                rotation=90,
                ha="center",
                va="top",
                fontsize=7,
                color="#444444",
                zorder=1,
            )
    for cycle in cycles(steps):
        for t in (cycle.t_start, cycle.t_end):
            ax.axvline(t, color="#555555", lw=0.9, ls="--", zorder=1)
        ax.text(
            0.5 * (cycle.t_start + cycle.t_end),
            0.02,
            f"cycle {cycle.cycle + 1}",
            transform=text_at_top,
            ha="center",
            va="bottom",
            fontsize=8,
            color="#333333",
            zorder=1,
        )


def _add_micron_axis(ax: Axes, microns_per_unit: float, which: str) -> None:
    forward = (lambda v: v * microns_per_unit, lambda v: v / microns_per_unit)
    if which == "y":
        ax.secondary_yaxis("right", functions=forward).set_ylabel("µm")
    else:
        ax.secondary_xaxis("top", functions=forward).set_xlabel("µm")


def walk_figure(
    runs: Sequence[WalkRun],
    title: str | None = None,
    seconds_per_tau0: float | None = None,
    microns_per_unit: float = MICRONS_PER_UNIT,
) -> Figure:
    """Centroid x against time, one panel per run with its own protocol steps shaded.

    Parameters
    ----------
    runs : sequence of WalkRun
        Runs to draw, top to bottom (one time axis: runs of different cycle times are shaded
        each with its own steps).
    title : str, optional
        Figure title.
    seconds_per_tau0 : float, optional
        Time unit, s; adds a time axis on top in minutes, hours or days (whichever reads
        best for the longest run, :func:`time_unit`).
    microns_per_unit : float
        Δ0 in µm, for the right-hand axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    require(len(runs) > 0, "no runs to plot")
    # fixed margins in inches rather than a layout engine (which measures every label twice)
    height = 1.4 + 3.2 * len(runs)
    top = 0.35 + 0.45 * bool(seconds_per_tau0) + 0.3 * bool(title)
    fig = Figure(figsize=(9.0, height), dpi=110)
    axes = fig.subplots(
        len(runs),
        1,
        sharex=True,
        squeeze=False,
        gridspec_kw={
            "left": 0.8 / 9.0,
            "right": 1.0 - 0.75 / 9.0,
            "top": 1.0 - top / height,
            "bottom": 0.95 / height,
            "hspace": 0.35 / (3.2 - 0.35),
        },
    )[:, 0]
    t_min = min(float(run.times[0]) for run in runs)
    t_max = max(float(run.times[-1]) for run in runs)
    for run in runs:
        if run.steps:
            t_min, t_max = min(t_min, run.steps[0].t_start), max(t_max, run.steps[-1].t_end)
    span = max(t_max - t_min, 1e-12)
    for index, (ax, run) in enumerate(zip(axes, runs)):
        shade_steps(ax, run.steps, span)
        color = series_color(run.label, index)
        ax.plot(run.times, run.centroid_x, color=color, lw=2.0, label=run.label, zorder=3)
        ax.plot(run.times[-1], run.centroid_x[-1], "o", color=color, ms=4, zorder=3)
        low, high = float(np.min(run.centroid_x)), float(np.max(run.centroid_x))
        pad = max(high - low, 1.0)
        ax.set_ylim(low - 0.12 * pad, high + 0.45 * pad)  # headroom for the step labels
        ax.set_xlim(t_min, t_max)
        ax.set_ylabel(r"centroid x ($\Delta_0$)")
        ax.set_title(run.label, loc="left", fontsize=9, color=color)
        _add_micron_axis(ax, microns_per_unit, "y")
        ax.grid(alpha=0.25, zorder=2)
    axes[-1].set_xlabel(r"time t ($\tau_0$)")
    if seconds_per_tau0:
        unit, seconds = time_unit(span * seconds_per_tau0)
        factor = seconds_per_tau0 / seconds
        axes[0].secondary_xaxis(
            "top", functions=(lambda t: t * factor, lambda u: u / factor)
        ).set_xlabel(rf"time ({unit}; $\tau_0$ = {seconds_per_tau0:g} s)")
    if any(run.steps for run in runs):
        handles = [
            Patch(color=_COOL_BAND, label="cooling step"),
            Patch(color=_HEAT_BAND, label="heating step"),
        ]
        fig.legend(
            handles=handles,
            loc="lower center",
            bbox_to_anchor=(0.5, 0.0),
            ncol=2,
            fontsize=8,
            frameon=False,
        )
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_walk(path: str | os.PathLike, runs: Sequence[WalkRun], **options) -> Path:
    """Write :func:`walk_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(walk_figure(runs, **options), path)


# ---------------------------------------------------------------------------------------------
# Strides


def _stride_runs(runs) -> list[tuple[str, np.ndarray]]:
    items = list(runs.items()) if isinstance(runs, Mapping) else list(runs)
    require(len(items) > 0, "no runs to plot")
    out = []
    for entry in items:
        require(len(entry) == 2, f"each run must be (label, strides); got {entry!r}")
        label, strides = entry
        s = np.asarray(strides, dtype=float)
        require(s.ndim == 1, f"run {label!r}: strides must have shape (C,); got {s.shape}")
        out.append((str(label), s))
    require(any(s.size for _, s in out), "no run has a completed cycle")
    return out


def strides_figure(
    runs: Mapping[str, np.ndarray] | Sequence[tuple[str, np.ndarray]],
    references: Mapping[str, float] | None = None,
    title: str | None = None,
    microns_per_unit: float = MICRONS_PER_UNIT,
) -> Figure:
    """Stride per cycle as grouped bars, one colour per run.

    The legend gives every run's mean stride ± standard deviation over the cycles of
    :func:`gelbots.analysis.mean_stride_cycles` (cycles 2.. when there are two or more), the
    same mean as summary.json.

    Parameters
    ----------
    runs : mapping of label to array (C,), or sequence of (label, array)
        Strides per cycle of every run, Δ0 (runs may have different numbers of cycles).
    references : mapping of str to float, optional
        Reference strides drawn as dashed lines (named in the legend), Δ0, e.g.
        :data:`REPORT_STRIDES` (negated for a mirrored gait).
    title : str, optional
        Figure title.
    microns_per_unit : float
        Δ0 in µm, for the right-hand axis and the legend.

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = _stride_runs(runs)
    references = dict(references or {})
    n_cycles = max(s.size for _, s in items)
    fig = _new_figure(max(6.0, 1.0 + 0.55 * n_cycles * len(items)), 4.8)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(items)
    for index, (label, strides) in enumerate(items):
        used = np.asarray(mean_stride_cycles(strides.size)) - 1
        mean = mean_stride(strides)
        std = float(np.std(strides[used], ddof=1)) if used.size > 1 else 0.0
        cycles_text = _cycles_text(used + 1)
        ax.bar(
            np.arange(1, strides.size + 1) + (index - 0.5 * (len(items) - 1)) * width,
            strides,
            width=0.92 * width,
            color=series_color(label, index),
            label=f"{label}: {mean:.2f} ± {std:.2f} Δ0 ({mean * microns_per_unit:.0f} µm), "
            f"mean of {cycles_text}",
            zorder=3,
        )
    for index, (label, value) in enumerate(references.items()):
        ax.axhline(
            value,
            color="#333333",
            ls=("--", ":", "-.")[index % 3],
            lw=1.2,
            zorder=4,
            label=f"{label}: {value:g} Δ0",
        )
    ax.axhline(0.0, color="#333333", lw=0.6, zorder=2)
    ax.set_xticks(np.arange(1, n_cycles + 1))
    ax.set_xlim(0.4, n_cycles + 0.6)
    ax.set_xlabel("cycle")
    ax.set_ylabel(r"stride per cycle ($\Delta_0$)")
    _add_micron_axis(ax, microns_per_unit, "y")
    values = [v for _, s in items for v in s] + list(references.values())
    low, high = min(0.0, *values), max(0.0, *values)
    pad = 0.12 * max(high - low, 1e-9)
    ax.set_ylim(low - (pad if low < 0 else 0.0), high + (pad if high > 0 else 0.0))
    fig.legend(loc="outside lower center", fontsize=8, ncol=1, frameon=False)
    ax.grid(axis="y", alpha=0.3, zorder=0)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _cycles_text(cycles_used: Sequence[int]) -> str:
    """``"cycle 1"``, ``"cycles 2-4"``."""
    c = [int(v) for v in cycles_used]
    if len(c) == 1:
        return f"cycle {c[0]}"
    return f"cycles {c[0]}-{c[-1]}" if c else "no cycle"


def plot_strides(
    path: str | os.PathLike,
    runs: Mapping[str, np.ndarray] | Sequence[tuple[str, np.ndarray]],
    **options,
) -> Path:
    """Write :func:`strides_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(strides_figure(runs, **options), path)


# ---------------------------------------------------------------------------------------------
# Side view


@dataclass(frozen=True, eq=False)
class SideSnapshot:
    """One gel state for a side view (validated on construction).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    bottom_z, top_z : float or None
        Plate heights, Δ0 (None: no plate).
    label : str
        Step name, e.g. ``"cool M"``.
    temperatures : mapping of str to float
        Region temperatures, °C (may be empty).
    time : float or None
        Time, τ0.
    shading : array, shape (Nx, Ny, Nz), optional
        Per-element value that shades the blocks (e.g. p_U in [0, 1]).
    """

    positions: np.ndarray
    layout: GelLayout
    bottom_z: float | None = None
    top_z: float | None = None
    label: str = ""
    temperatures: Mapping[str, float] = field(default_factory=dict)
    time: float | None = None
    shading: np.ndarray | None = None

    def __post_init__(self) -> None:
        r = np.asarray(self.positions, dtype=float)
        expected = (3, *self.layout.node_shape)
        require(r.shape == expected, f"positions must have shape {expected}; got {r.shape}")
        require(bool(np.all(np.isfinite(r))), "positions must be finite")
        object.__setattr__(self, "positions", r)
        # a plain dict (a step's read-only mapping does not pickle: snapshots go to painters)
        object.__setattr__(self, "temperatures", dict(self.temperatures))
        if self.shading is not None:
            f = np.asarray(self.shading, dtype=float)
            require(
                f.shape == self.layout.shape,
                f"shading must have the element shape {self.layout.shape}; got {f.shape}",
            )
            object.__setattr__(self, "shading", f)

    @property
    def caption(self) -> str:
        """``"cool M: L 15 °C, M 15 °C, R 30 °C"`` (the label alone without temperatures)."""
        temps = format_temperatures(self.temperatures, self.layout.region_names)
        return f"{self.label}: {temps}" if temps and self.label else self.label or temps


@dataclass(frozen=True, eq=False)
class SideColumns:
    """The (i, k) columns of a gel seen along y, or along z for a top view
    (for :func:`side_view_faces`).

    Attributes
    ----------
    columns : int array, shape (Q, 2)
        (i, k) of every column with at least one active element.
    regions : int array, shape (Q,)
        Region id of each column (its first active element along the view).
    """

    columns: np.ndarray
    regions: np.ndarray


def side_view_columns(layout: GelLayout, across: int = 1) -> SideColumns:
    """The element columns (i, k) that appear in the side view, and their regions.

    ``across`` is the axis looked along: 1 (y, the side view: columns (i, k) over x and z) or
    2 (z, the top view: columns (i, j) over x and y)."""
    mask, region_ids = (_looking_along(a, across) for a in (layout.mask, layout.region_ids))
    active = mask.any(axis=1)
    columns = np.argwhere(active)
    first = np.argmax(mask, axis=1)  # first active element along the view of each column
    j = first[columns[:, 0], columns[:, 1]]
    regions = region_ids[columns[:, 0], j, columns[:, 1]]
    return SideColumns(columns=columns, regions=regions)


def _looking_along(array, across: int):
    """``array`` of shape (..., X, Y, Z) (its last three axes the grid's) with the axis looked
    along (``across``: 1 = y, 2 = z) moved to the middle of the three, where the side view
    has y."""
    require(across in (1, 2), f"across = {across!r} must be 1 (side view) or 2 (top view)")
    a = np.asarray(array)
    lead = a.ndim - 3
    return np.moveaxis(a, lead + across, lead + 1)


def side_view_faces(
    positions, layout: GelLayout, shading=None, across: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Quadrilaterals of the side view: y-averaged x-z faces of every element column.

    Parameters
    ----------
    positions : array, shape (3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions of the gel.
    shading : array, shape (Nx, Ny, Nz), optional
        Per-element value, averaged over the active elements of each column.
    across : {1, 2}
        The axis looked along and averaged over: 1 (y: the side view, x-z quads) or 2 (z:
        the top view, x-y quads).

    Returns
    -------
    quads : ndarray, shape (Q, 4, 2)
        (x, z) corners (x, y for the top view) of each column in the order (0,0), (1,0),
        (1,1), (0,1), Δ0, in the order of :func:`side_view_columns`.
    values : ndarray, shape (Q,)
        Column mean of ``shading`` (NaN when none is given).
    """
    seen = [0, 2] if across == 1 else [0, 1]
    r = _looking_along(np.asarray(positions, dtype=float)[seen], across)  # (2, X, V, Z')
    mask = _looking_along(layout.mask, across)
    weights = mask.astype(float)  # (Nx, Nv, Nz')
    count = weights.sum(axis=1)
    nx, ny, nz = mask.shape
    sides = side_view_columns(layout, across)
    i, k = sides.columns[:, 0], sides.columns[:, 1]
    corners = []
    for a, c in ((0, 0), (1, 0), (1, 1), (0, 1)):
        face = 0.5 * (r[:, a : a + nx, :ny, c : c + nz] + r[:, a : a + nx, 1 : ny + 1, c : c + nz])
        mean = np.einsum("dijk,ijk->dik", face, weights)[:, i, k] / count[i, k]
        corners.append(mean.T)
    quads = np.stack(corners, axis=1)
    values = np.full(i.size, np.nan)
    if shading is not None:
        f = _looking_along(np.asarray(shading, dtype=float), across)
        values = np.einsum("ijk,ijk->ik", np.where(mask, f, 0.0), weights)[i, k] / count[i, k]
    return quads, values


def face_colors(regions, values, layout: GelLayout, vmin: float = 0.0, vmax: float = 1.0):
    """RGB colour of every side-view quad: block colour, mixed with white by the field value.

    Parameters
    ----------
    regions : int array, shape (Q,)
        Region id of each quad.
    values : array, shape (Q,)
        Field value of each quad (NaN: plain block colour).
    layout : GelLayout
        Provides the region names.
    vmin, vmax : float
        Field values drawn lightest and darkest.

    Returns
    -------
    ndarray, shape (Q, 3)
    """
    base = np.array([to_rgb(block_color(n, m)) for m, n in enumerate(layout.region_names)])
    span = vmax - vmin if vmax > vmin else 1.0
    level = np.clip((np.asarray(values, dtype=float) - vmin) / span, 0.0, 1.0)
    low, high = _SHADE_RANGE
    strength = np.where(np.isnan(level), _PLAIN_SHADE, low + (high - low) * np.nan_to_num(level))
    return 1.0 - strength[:, None] * (1.0 - base[regions])


@dataclass(frozen=True)
class SideViewFrame:
    """Fixed axis ranges of a set of side views, Δ0: x and z limits."""

    x_range: tuple[float, float]
    z_range: tuple[float, float]


def side_view_frame(snapshots: Sequence[SideSnapshot], margin: float = 1.0) -> SideViewFrame:
    """Axis ranges that hold every snapshot (gel and plates) with a margin, Δ0."""
    require(len(snapshots) > 0, "no snapshots")
    xs = [s.positions[0][_node_mask(s.layout)] for s in snapshots]
    zs = [s.positions[2][_node_mask(s.layout)] for s in snapshots]
    plates = [z for s in snapshots for z in (s.bottom_z, s.top_z) if z is not None]
    x_all = np.concatenate(xs)
    z_all = np.concatenate(zs + [np.asarray(plates, dtype=float)])
    return SideViewFrame(
        x_range=(float(x_all.min()) - margin, float(x_all.max()) + margin),
        z_range=(float(z_all.min()) - 0.5 * margin, float(z_all.max()) + 0.5 * margin),
    )


def _node_mask(layout: GelLayout) -> np.ndarray:
    return layout.region_node_masks().any(axis=0)


def draw_plates(ax: Axes, snapshot: SideSnapshot, x_range: tuple[float, float]) -> list[Line2D]:
    """Thick grey lines at the plate heights across ``x_range``; returns the lines."""
    return [
        ax.plot(x_range, (z, z), color=PLATE_COLOR, lw=4.0, solid_capstyle="butt", zorder=1)[0]
        for z in (snapshot.bottom_z, snapshot.top_z)
        if z is not None
    ]


def draw_side_view(
    ax: Axes, snapshot: SideSnapshot, frame: SideViewFrame, vmin: float = 0.0, vmax: float = 1.0
) -> PolyCollection:
    """Draw one side view (blocks and plates) into ``ax`` with fixed ranges; returns the quads."""
    sides = side_view_columns(snapshot.layout)
    quads, values = side_view_faces(snapshot.positions, snapshot.layout, snapshot.shading)
    collection = PolyCollection(
        quads,
        facecolors=face_colors(sides.regions, values, snapshot.layout, vmin, vmax),
        edgecolors="#33333355",
        linewidths=0.4,
        zorder=2,
    )
    ax.add_collection(collection)
    draw_plates(ax, snapshot, frame.x_range)
    ax.set_xlim(*frame.x_range)
    ax.set_ylim(*frame.z_range)
    ax.set_aspect("equal")
    return collection


def side_view_legend(layout: GelLayout) -> list:
    """Legend handles of a side view: blocks, plates, centroid markers."""
    handles = [
        Patch(facecolor=block_color(n, m), edgecolor="#333333", label=f"block {n}")
        for m, n in enumerate(layout.region_names)
    ]
    handles += [
        Line2D([], [], color=PLATE_COLOR, lw=4, label="plates"),
        Line2D([], [], color="k", ls=":", lw=1.2, label="initial centroid x"),
        Line2D([], [], color="k", marker="v", ls="none", label="centroid x"),
    ]
    return handles


def gait_figure(
    snapshots: Sequence[SideSnapshot] | Mapping[str, Sequence[SideSnapshot]],
    title: str | None = None,
    shading_label: str | None = None,
    vmin: float = 0.0,
    vmax: float = 1.0,
    microns_per_unit: float = MICRONS_PER_UNIT,
) -> Figure:
    """Side-view snapshots stacked vertically (report Figs. 7-8); several runs as columns.

    Parameters
    ----------
    snapshots : sequence of SideSnapshot, or mapping of run title to sequence
        States to draw top to bottom (e.g. after each protocol step). A mapping gives one
        column per run, titled by its key.
    title : str, optional
        Figure title.
    shading_label : str, optional
        Name of the shading field, e.g. ``"p_U"``: a colour bar below every column with
        shading.
    vmin, vmax : float
        Field values drawn lightest and darkest.
    microns_per_unit : float
        Δ0 in µm (x-axis label).

    Returns
    -------
    matplotlib.figure.Figure
        x and z ranges are the same in every panel; the dotted line marks the centroid x of
        each column's first snapshot, the triangle the current centroid x.
    """
    runs = dict(snapshots) if isinstance(snapshots, Mapping) else {"": list(snapshots)}
    require(len(runs) > 0 and all(len(s) > 0 for s in runs.values()), "no snapshots to draw")
    frame = side_view_frame([s for column in runs.values() for s in column])
    rows = max(len(column) for column in runs.values())
    shaded = {
        name: bool(shading_label) and any(s.shading is not None for s in column)
        for name, column in runs.items()
    }
    # Fixed margins in inches (a layout engine would measure every tick label of the 16
    # panels several times, which costs more than drawing them).
    box = _GaitLayout(frame, rows, len(runs), bool(title), any(runs), any(shaded.values()))
    fig = Figure(figsize=(box.width, box.height), dpi=110)
    layout = next(iter(runs.values()))[0].layout
    for c, (name, column) in enumerate(runs.items()):
        if name:
            fig.text(
                *box.column_title(c), name, ha="center", va="top", fontsize=11, fontweight="bold"
            )
        x0 = float(bot_centroid(column[0].positions, column[0].layout)[0])
        axes = [fig.add_axes(box.panel(c, row)) for row in range(len(column))]
        for ax, snapshot in zip(axes, column, strict=True):
            _draw_gait_panel(ax, snapshot, frame, x0, vmin, vmax)
            ax.tick_params(labelbottom=ax is axes[-1])
        axes[-1].set_xlabel(rf"x ($\Delta_0$ = {microns_per_unit:g} µm)")
        if shaded[name]:
            bar_axes = fig.add_axes(box.colorbar(c, len(column)))
            _shading_colorbar(fig, bar_axes, column[0].layout, shading_label, vmin, vmax)
    fig.legend(
        handles=side_view_legend(layout),
        loc="lower center",
        ncol=5,
        fontsize=8,
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    if title:
        fig.suptitle(title, fontsize=12, y=1.0 - 0.08 / box.height)
    return fig


@dataclass(frozen=True)
class _GaitLayout:
    """Where the panels of :func:`gait_figure` go: fixed margins in inches, one column of
    ``rows`` equal-aspect side views per run, a colour bar under each shaded column and the
    legend at the bottom. Rectangles are (left, bottom, width, height) in figure fractions."""

    frame: SideViewFrame
    rows: int
    columns: int
    titled: bool
    column_titles: bool
    colorbars: bool

    PANEL_WIDTH: ClassVar[float] = 6.0  # in, one panel's plotting area
    LEFT: ClassVar[float] = 0.5  # in, z tick labels and label
    RIGHT: ClassVar[float] = 0.15
    GAP_X: ClassVar[float] = 0.55  # in between the columns
    PANEL_GAP: ClassVar[float] = 0.42  # in above each panel (its titles)
    XAXIS: ClassVar[float] = 0.5  # in under the last panel (tick labels and x label)
    BAR: ClassVar[float] = 0.42  # in, colour bar with its tick labels and label
    LEGEND: ClassVar[float] = 0.45  # in

    @property
    def panel_height(self) -> float:
        x_span = self.frame.x_range[1] - self.frame.x_range[0]
        z_span = self.frame.z_range[1] - self.frame.z_range[0]
        return self.PANEL_WIDTH * z_span / x_span

    @property
    def top(self) -> float:
        return 0.3 * self.titled + 0.3 * self.column_titles + 0.05

    @property
    def width(self) -> float:
        return (
            self.LEFT
            + self.columns * self.PANEL_WIDTH
            + (self.columns - 1) * self.GAP_X
            + self.RIGHT
        )

    @property
    def height(self) -> float:
        below = self.XAXIS + self.BAR * self.colorbars + self.LEGEND
        return self.top + self.rows * (self.PANEL_GAP + self.panel_height) + below

    def _left(self, column: int) -> float:
        return self.LEFT + column * (self.PANEL_WIDTH + self.GAP_X)

    def _rect(self, left, top, width, height) -> tuple[float, float, float, float]:
        """Inches from the top-left corner -> figure fractions."""
        return (
            left / self.width,
            1.0 - (top + height) / self.height,
            width / self.width,
            height / self.height,
        )

    def column_title(self, column: int) -> tuple[float, float]:
        return (
            (self._left(column) + self.PANEL_WIDTH / 2) / self.width,
            1.0 - (0.3 * self.titled + 0.02) / self.height,
        )

    def panel(self, column: int, row: int) -> tuple[float, float, float, float]:
        top = self.top + row * (self.PANEL_GAP + self.panel_height) + self.PANEL_GAP
        return self._rect(self._left(column), top, self.PANEL_WIDTH, self.panel_height)

    def colorbar(self, column: int, rows: int) -> tuple[float, float, float, float]:
        top = self.top + rows * (self.PANEL_GAP + self.panel_height) + self.XAXIS
        return self._rect(self._left(column) + self.PANEL_WIDTH / 4, top, self.PANEL_WIDTH / 2, 0.1)


def _shading_colorbar(fig, bar_axes, layout: GelLayout, label: str, vmin: float, vmax: float):
    """Horizontal colour bar in ``bar_axes`` of the shading field, in the colour of block M (or
    of the first block): the block colour at every strength of :func:`face_colors` from
    ``vmin`` to ``vmax``."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    names = layout.region_names
    index = names.index("M") if "M" in names else 0
    base = np.asarray(to_rgb(block_color(names[index], index)))
    low, high = _SHADE_RANGE
    strength = np.linspace(low, high, 64)[:, None]
    colormap = ListedColormap(1.0 - strength * (1.0 - base))
    bar = fig.colorbar(
        ScalarMappable(norm=Normalize(vmin, vmax), cmap=colormap),
        cax=bar_axes,
        orientation="horizontal",
    )
    bar.set_label(f"{label} (shading of block {names[index]})", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def _draw_gait_panel(
    ax: Axes, snapshot: SideSnapshot, frame: SideViewFrame, x0: float, vmin: float, vmax: float
) -> None:
    draw_side_view(ax, snapshot, frame, vmin, vmax)
    x = float(bot_centroid(snapshot.positions, snapshot.layout)[0])
    ax.axvline(x0, color="k", ls=":", lw=1.2, zorder=3)
    ax.plot([x], [0.96], marker="v", color="k", ms=6, transform=ax.get_xaxis_transform(), zorder=4)
    ax.set_title(snapshot.caption, loc="left", fontsize=8.5)
    clock = "" if snapshot.time is None else f"t = {snapshot.time:g} τ0   "
    ax.set_title(f"{clock}Δx = {x - x0:+.2f}", loc="right", fontsize=8.5)
    ax.set_ylabel(r"z ($\Delta_0$)", fontsize=8)
    ax.tick_params(labelsize=7.5)


def plot_gait(
    path: str | os.PathLike,
    snapshots: Sequence[SideSnapshot] | Mapping[str, Sequence[SideSnapshot]],
    **options,
) -> Path:
    """Write :func:`gait_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(gait_figure(snapshots, **options), path)


def gait_snapshots(
    times,
    positions,
    layout: GelLayout,
    steps,
    bottom_z: float | None = None,
    top_z: float | None = None,
    shading=None,
    cycle: int = 0,
) -> list[SideSnapshot]:
    """Side views at the end of the initial steps and of every step of one cycle.

    Parameters
    ----------
    times : array, shape (F,)
        Frame times, τ0.
    positions : array, shape (F, 3, X, Y, Z)
        Node positions, Δ0.
    layout : GelLayout
        Mask and regions (blocks) of the gel.
    steps : iterable of (t_start, t_end, label, temperatures, cycle)
        Protocol steps.
    bottom_z, top_z : float or None
        Plate heights, Δ0.
    shading : array, shape (F, Nx, Ny, Nz), optional
        Per-element shading field per frame (e.g. p_U).
    cycle : int
        Which cycle to show after the initial steps (cycle index, 0 = first).

    Returns
    -------
    list of SideSnapshot
        One per selected step, in time order.
    """
    intervals = as_step_intervals(steps)
    r, shading = check_series(positions, layout, np.size(times), shading)
    ends = step_frames(times, intervals)[:, 1]
    available = sorted({step.cycle for step in intervals if step.cycle >= 0})
    require(
        not available or cycle in available,
        f"cycle = {cycle} is not in the protocol (cycles {available})",
    )
    chosen = [s for s, step in enumerate(intervals) if step.cycle < 0 or step.cycle == cycle]
    return [
        SideSnapshot(
            positions=r[ends[s]],
            layout=layout,
            bottom_z=bottom_z,
            top_z=top_z,
            label=intervals[s].label,
            temperatures=intervals[s].temperatures,
            time=float(np.asarray(times, dtype=float)[ends[s]]),
            shading=None if shading is None else shading[ends[s]],
        )
        for s in chosen
    ]
