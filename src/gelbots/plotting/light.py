"""Figures of light-driven gels: the 3D shape with the photomask drawn in, and rastering motion.

:func:`lit_shape_figure` draws the boundary faces of the gels (:mod:`gelbots.plotting.shapes3d`)
coloured by the hydrophobic chromophore fraction Z (lit parts bright), with the lit pixels of
every photomask drawn as a yellow layer on the plane just below the gels, where the light
pattern falls. :func:`raster_figure` draws the gel's centroid against time with the start of
every sweep of the band marked. Units: lengths in Δ0, time in τ0.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.plotting.shapes3d import Gel3DPanel, gel_3d_figure
from gelbots.plotting.walk import save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # isort: skip

MASK_COLOR = (1.0, 0.85, 0.1, 0.45)
MASK_PIXELS = 48  # the mask is drawn on at most this many cells per side


def _lit_cells(image, lower, upper, z: float) -> np.ndarray:
    """Quadrilaterals (n, 4, 3) of the lit cells of a mask, coarsened to MASK_PIXELS a side."""
    image = np.asarray(image, dtype=float)
    rows = np.linspace(0, image.shape[0], min(image.shape[0], MASK_PIXELS) + 1).astype(int)
    cols = np.linspace(0, image.shape[1], min(image.shape[1], MASK_PIXELS) + 1).astype(int)
    du = (upper[0] - lower[0]) / (len(cols) - 1)
    dv = (upper[1] - lower[1]) / (len(rows) - 1)
    cells = []
    for i in range(len(rows) - 1):
        for j in range(len(cols) - 1):
            if image[rows[i] : rows[i + 1], cols[j] : cols[j + 1]].mean() >= 0.5:
                u0, v1 = lower[0] + j * du, upper[1] - i * dv  # row 0 is the top edge
                cells.append(
                    [(u0, v1 - dv, z), (u0 + du, v1 - dv, z), (u0 + du, v1, z), (u0, v1, z)]
                )
    return np.asarray(cells, dtype=float).reshape(-1, 4, 3)


def lit_shape_figure(gels: Sequence, masks: Sequence = (), title: str | None = None) -> Figure:
    """3D shape of the gels coloured by Z, with the masks' lit cells drawn below them.

    Parameters
    ----------
    gels : sequence of (positions (3, Nx+1, Ny+1, Nz+1), mask (Nx, Ny, Nz), Z (Nx, Ny, Nz))
        One entry per gel: node positions (Δ0), active elements, chromophore fraction.
    masks : sequence of (image (H, W), lower (2,), upper (2,))
        Photomasks in the x-y plane (light from above), row 0 at the top edge.
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = [
        Gel3DPanel(np.nan_to_num(x), np.asarray(m, dtype=bool), np.nan_to_num(z), title="")
        for x, m, z in gels
    ]
    fig = gel_3d_figure(
        panels, field_label="Z (hydrophobic fraction)", cmap="cividis", vmin=0.0, title=title
    )
    ax = fig.axes[0]
    z_low, z_high = ax.get_zlim()
    floor = z_low - 0.3 * max(z_high - z_low, 1.0)
    for image, lower, upper in masks:
        cells = _lit_cells(image, lower, upper, floor)
        if len(cells):
            ax.add_collection3d(Poly3DCollection(cells, facecolors=MASK_COLOR, edgecolors="none"))
        x_low, x_high = ax.get_xlim()
        y_low, y_high = ax.get_ylim()
        ax.set(
            xlim=(min(x_low, lower[0]), max(x_high, upper[0])),
            ylim=(min(y_low, lower[1]), max(y_high, upper[1])),
        )
    if masks:
        ax.set_zlim(floor, z_high)
        spans = [high - low for low, high in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
        ax.set_box_aspect(spans, zoom=0.95)
        ax.text2D(0.02, 0.02, "yellow: lit part of the mask", transform=ax.transAxes, fontsize=8)
    return fig


def plot_lit_shape(path: str | os.PathLike, gels, masks=(), **options) -> Path:
    """Write :func:`lit_shape_figure` to ``path`` atomically; returns the path."""
    return save_figure(lit_shape_figure(gels, masks, **options), path)


def raster_figure(
    times,
    centroid,
    period: float,
    first_sweep: float,
    axis: str = "x",
    per_sweep: float | None = None,
    title: str | None = None,
) -> Figure:
    """Centroid of a rastered gel against time, the sweep starts marked.

    Parameters
    ----------
    times, centroid : arrays (F,)
        Frame times (τ0) and the gel's centroid along the sweep axis (Δ0).
    period : float
        Duration of one sweep, τ0.
    first_sweep : float
        Time of a sweep's start, τ0 (the others are a period apart).
    axis : str
        Name of the sweep axis.
    per_sweep : float, optional
        Displacement per sweep along the sweep (for the legend), Δ0.
    title : str, optional
    """
    fig = Figure(figsize=(7.0, 3.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    times = np.asarray(times, dtype=float)
    label = "centroid"
    if per_sweep is not None and np.isfinite(per_sweep):
        label += f" ({per_sweep:+.3g} Δ0 per sweep along the sweep)"
    ax.plot(times, np.asarray(centroid) - centroid[0], color="#1f77b4", label=label)
    if np.isfinite(period) and period > 0:
        starts = np.arange(first_sweep % period, times[-1], period)
        for k, start in enumerate(starts[starts >= times[0]]):
            ax.axvline(
                start, color="#ff7f0e", lw=0.6, alpha=0.6, label="sweep start" if k == 0 else None
            )
    ax.set(xlabel="t (τ0)", ylabel=f"centroid {axis} − start (Δ0)", title=title)
    ax.legend(fontsize=8)
    return fig


def plot_raster(path: str | os.PathLike, *args, **options) -> Path:
    """Write :func:`raster_figure` to ``path`` atomically; returns the path."""
    return save_figure(raster_figure(*args, **options), path)


__all__ = ["lit_shape_figure", "plot_lit_shape", "plot_raster", "raster_figure"]
