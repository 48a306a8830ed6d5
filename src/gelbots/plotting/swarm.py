"""Figures of a swarm run: every bot's trajectory, the contact forces between gels as a
heat map of pairs against time, and an animation of the swarm from above and from the side.
Units: time in τ0, lengths in Δ0, forces in (kT/v0) Δ0².
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import GelLayout, as_step_intervals, require
from gelbots.plotting.animation import (
    MAX_FRAMES,
    encode_animation,
    step_label,
    subsample,
    title_font,
    title_position,
    titled_frame,
)
from gelbots.plotting.walk import PLATE_COLOR, save_figure, side_view_columns, side_view_faces

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.collections import PolyCollection  # isort: skip
from matplotlib.colors import to_rgb  # isort: skip
from matplotlib.figure import Figure  # isort: skip
from matplotlib.patches import Patch  # isort: skip

#: How strongly each block is coloured (1: the gel's colour; less: mixed with white): a
#: bot's feet L, R full, its M lighter; a one-region cargo full.
_BLOCK_SHADE = (0.9, 0.5, 0.9)
_MARGIN = 1.0  # Δ0 around the gels in the animation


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


def write_swarm_animation(
    path: str | os.PathLike,
    times,
    positions: Sequence,
    layouts: Sequence[GelLayout],
    names: Sequence[str],
    steps: Sequence = (),
    bottom_z: float | None = None,
    top_z: float | None = None,
    fps: float = 10.0,
    max_frames: int = MAX_FRAMES,
    width_px: int = 960,
    dpi: int = 100,
) -> Path:
    """An animation of every gel seen from above (x-y, z-averaged) over the side view (x-z,
    y-averaged), one colour per gel, the plates drawn in the side view.

    The machinery of :mod:`gelbots.plotting.animation`: one figure drawn once, only the
    quadrilaterals updated per frame, the title drawn by pillow, at most ``max_frames``
    frames (evenly subsampled, the last kept), written atomically.

    Parameters
    ----------
    path : path-like
        ``.gif`` or ``.mp4``.
    times : array (F,)
        Frame times, τ0.
    positions : sequence of arrays (F, 3, X+1, Y+1, Z+1)
        Node positions of every gel at every frame (finite), Δ0.
    layouts : sequence of GelLayout
        Mask and regions of every gel.
    names : sequence of str
        Gel names (the legend).
    steps : sequence of (t_start, t_end, name, temperatures, cycle)
        The protocol steps as run: each frame is titled with its step.
    bottom_z, top_z : float or None
        Plate heights, Δ0.
    fps : float
        Frames per second, > 0.
    max_frames : int
        Cap on the frames written, >= 2.
    width_px, dpi : int
        Frame width in pixels (rounded up to a multiple of 16) and resolution.

    Returns
    -------
    Path
    """
    t = np.asarray(times, dtype=float)
    frames = [np.asarray(x, dtype=float) for x in positions]
    require(
        len(frames) == len(layouts) == len(names) and len(frames) > 0,
        "positions, layouts and names must give the same gels (at least one)",
    )
    for x, layout in zip(frames, layouts, strict=True):
        require(
            x.shape == (t.size, 3, *layout.node_shape) and bool(np.all(np.isfinite(x))),
            f"positions must be finite, shape (F, 3, X+1, Y+1, Z+1) = "
            f"{(t.size, 3, *layout.node_shape)}; got {x.shape}",
        )
    chosen = subsample(t.size, max_frames)
    lo = np.min([x[chosen].min(axis=(0, 2, 3, 4)) for x in frames], axis=0) - _MARGIN
    hi = np.max([x[chosen].max(axis=(0, 2, 3, 4)) for x in frames], axis=0) + _MARGIN
    plates = [z for z in (bottom_z, top_z) if z is not None]
    lo[2], hi[2] = min([lo[2], *plates]), max([hi[2], *plates])
    spans = hi - lo
    width = int(np.ceil(width_px / 16)) * 16
    plot_height = width * 0.9 * (spans[1] + spans[2]) / spans[0]
    height = int(np.ceil((plot_height + 1.6 * dpi) / 16)) * 16
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    side_h = 0.9 * width * spans[2] / spans[0] / height
    top_h = 0.9 * width * spans[1] / spans[0] / height
    bottom = 0.9 * dpi / height
    side_ax = fig.add_axes((0.07, bottom, 0.9, side_h))
    top_ax = fig.add_axes((0.07, bottom + side_h + 0.25 * dpi / height, 0.9, top_h))
    colours = [to_rgb(f"C{g % 10}") for g in range(len(frames))]
    views = []
    for ax, across, axis in ((top_ax, 2, 1), (side_ax, 1, 2)):
        faces = [side_view_columns(layout, across).regions for layout in layouts]
        shade = np.concatenate([np.asarray(_BLOCK_SHADE)[np.minimum(r, 2)] for r in faces])  # (Q,)
        base = np.concatenate(
            [np.tile(c, (r.size, 1)) for c, r in zip(colours, faces, strict=True)]
        )
        quads = PolyCollection(
            np.zeros((shade.size, 4, 2)),
            facecolors=1.0 - shade[:, None] * (1.0 - base),
            edgecolors="#33333355",
            linewidths=0.3,
            zorder=2,
            animated=True,
        )
        ax.add_collection(quads)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[axis], hi[axis])
        ax.set_aspect("equal")
        ax.set_ylabel(r"y ($\Delta_0$)" if axis == 1 else r"z ($\Delta_0$)")
        views.append((quads, across))
    for z in plates:
        side_ax.axhline(z, color=PLATE_COLOR, lw=3.0, zorder=1)
    side_ax.set_xlabel(r"x ($\Delta_0$)")
    fig.legend(
        handles=[
            Patch(facecolor=c, edgecolor="#333333", label=n)
            for c, n in zip(colours, names, strict=True)
        ],
        loc="lower center",
        ncol=min(len(names), 8),
        fontsize=7,
        frameon=False,
    )
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    anchor, font = title_position(top_ax, height, dpi), title_font(dpi)
    intervals = as_step_intervals(steps)
    starts = np.array([s.t_start for s in intervals])

    def images():
        for f in chosen:
            canvas.restore_region(background)
            for quads, across in views:
                quads.set_verts(
                    np.concatenate(
                        [
                            side_view_faces(x[f], layout, across=across)[0]
                            for x, layout in zip(frames, layouts, strict=True)
                        ]
                    )
                )
                fig.draw_artist(quads)
            current = int(np.searchsorted(starts, t[f], side="right")) - 1
            label = step_label(intervals[current] if current >= 0 else None)
            title = f"t = {t[f]:.0f} τ0" + (f"   |   {label}" if label else "")
            yield titled_frame(canvas, anchor, title, font)

    return encode_animation(path, images(), fps)


__all__ = ["plot_contact_map", "plot_trajectories", "steps_first_name", "write_swarm_animation"]
