"""3D pictures of gel shapes (e.g. the initial and final state of a patterned gel, report Fig. 1).

Only the boundary faces of the active elements are drawn: a face is on the boundary when the
element across it is inactive or outside the grid. Faces are coloured by a per-element field
(region id or p_U) on one colour scale shared by all panels, and lightly shaded by their
orientation so that the shape reads in 3D. All panels share the same axis limits at equal
aspect, so changes of size between states are visible.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib
import numpy as np

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.analysis import require
from gelbots.plotting.walk import LOOP_COLORS, block_color, save_figure

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.cm import ScalarMappable  # isort: skip
from matplotlib.colors import BoundaryNorm, ListedColormap, Normalize  # isort: skip
from matplotlib.figure import Figure  # isort: skip
from matplotlib.ticker import MaxNLocator  # isort: skip
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # isort: skip

# corner offsets (a, b, c) of the 4 corners of each face, counter-clockwise seen from outside
_FACE_CORNERS = {
    (0, 0): ((0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)),  # x-
    (0, 1): ((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)),  # x+
    (1, 0): ((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)),  # y-
    (1, 1): ((0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)),  # y+
    (2, 0): ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)),  # z-
    (2, 1): ((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)),  # z+
}
_AXIS_SHADE = (0.82, 0.68, 1.0)  # brightness of faces normal to x, y, z
_BAR_MARGIN = 1.6  # inches right of the panels: colour bar, its tick labels and its label


@dataclass(frozen=True, eq=False)
class Gel3DPanel:
    """One gel state for :func:`plot_gel_3d` (validated on construction).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0.
    mask : bool array, shape (Nx, Ny, Nz)
        Active elements.
    values : array, shape (Nx, Ny, Nz)
        Per-element colour field (region id, p_U, ...).
    title : str
        Panel title.
    """

    positions: np.ndarray
    mask: np.ndarray
    values: np.ndarray
    title: str = ""

    def __post_init__(self) -> None:
        mask = np.asarray(self.mask)
        require(
            mask.ndim == 3 and mask.dtype == bool,
            f"mask must be a bool array (Nx, Ny, Nz); got {mask.dtype} {mask.shape}",
        )
        require(bool(mask.any()), f"panel {self.title!r}: mask has no active element")
        r = np.asarray(self.positions, dtype=float)
        expected = (3, *(n + 1 for n in mask.shape))
        require(r.shape == expected, f"positions must have shape {expected}; got {r.shape}")
        values = np.asarray(self.values, dtype=float)
        require(
            values.shape == mask.shape,
            f"values must have the element shape {mask.shape}; got {values.shape}",
        )
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "positions", r)
        object.__setattr__(self, "values", values)


def boundary_faces(mask) -> list[tuple[int, int, np.ndarray]]:
    """Boundary faces of the active elements.

    Parameters
    ----------
    mask : bool array, shape (Nx, Ny, Nz)
        Active elements.

    Returns
    -------
    list of (axis, side, elements)
        For each of the six face directions (axis 0, 1, 2 = x, y, z; side 0 = minus,
        1 = plus), the (n, 3) int array of elements whose face in that direction is exposed.
    """
    padded = np.pad(np.asarray(mask, dtype=bool), 1, constant_values=False)
    inner = padded[1:-1, 1:-1, 1:-1]
    out = []
    for axis, side in _FACE_CORNERS:
        shift = [slice(1, -1)] * 3
        shift[axis] = slice(2, None) if side else slice(None, -2)
        exposed = inner & ~padded[tuple(shift)]
        out.append((axis, side, np.argwhere(exposed)))
    return out


def face_polygons(positions, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corner coordinates of every boundary face.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0.
    mask : bool array, shape (Nx, Ny, Nz)
        Active elements.

    Returns
    -------
    polygons : ndarray, shape (P, 4, 3)
        (x, y, z) of the 4 corners of each face, Δ0.
    elements : ndarray of int, shape (P, 3)
        Element (i, j, k) that owns each face.
    axes : ndarray of int, shape (P,)
        Normal axis of each face in the reference state (0, 1, 2).
    """
    r = np.asarray(positions, dtype=float)
    polygons, elements, axes = [], [], []
    for axis, side, cells in boundary_faces(mask):
        i, j, k = cells.T
        corners = [r[:, i + a, j + b, k + c].T for a, b, c in _FACE_CORNERS[(axis, side)]]
        polygons.append(np.stack(corners, axis=1))
        elements.append(cells)
        axes.append(np.full(len(cells), axis))
    return np.concatenate(polygons), np.concatenate(elements), np.concatenate(axes)


def category_colors(categories: Sequence[str]) -> list[str]:
    """Colour of every category: "loops" / "no loops" as in every figure
    (:data:`gelbots.plotting.walk.LOOP_COLORS`), blocks as in the side views."""
    return [LOOP_COLORS.get(name) or block_color(name, m) for m, name in enumerate(categories)]


def _color_scale(panels, categories, cmap, vmin, vmax):
    """Colormap and norm shared by all panels (discrete block colours for categories)."""
    values = np.concatenate([p.values[p.mask] for p in panels])
    if categories:
        require(
            bool(np.all((values == np.round(values)) & (values >= 0) & (values < len(categories)))),
            f"with categories {list(categories)} the values must be integers in "
            f"[0, {len(categories) - 1}]",
        )
        colors = category_colors(categories)
        bounds = np.arange(len(categories) + 1) - 0.5
        return ListedColormap(colors), BoundaryNorm(bounds, len(categories))
    low = float(np.min(values)) if vmin is None else vmin
    high = float(np.max(values)) if vmax is None else vmax
    if high <= low:
        high = low + 1.0
    require(cmap in matplotlib.colormaps, f"cmap = {cmap!r} is not a matplotlib colormap")
    return matplotlib.colormaps[cmap], Normalize(low, high)


def gel_3d_figure(
    panels: Sequence[Gel3DPanel],
    field_label: str = "region",
    categories: Sequence[str] | None = None,
    cmap: str = "viridis",
    vmin: float | None = None,
    vmax: float | None = None,
    title: str | None = None,
    view: tuple[float, float] = (22.0, -60.0),
) -> Figure:
    """3D view of one or more gel states, boundary faces coloured by a per-element field.

    Parameters
    ----------
    panels : sequence of Gel3DPanel
        States to draw, one subplot each (left to right).
    field_label : str
        Colour bar label, e.g. ``"region"`` or ``"p_U"``.
    categories : sequence of str, optional
        Names of integer field values 0, 1, ... (e.g. region names): discrete colours (L, M, R
        keep their side-view colours, "loops" and "no loops" those of
        :data:`gelbots.plotting.walk.LOOP_COLORS`) and a colour bar with one tick per name.
    cmap : str
        Matplotlib colormap of a continuous field.
    vmin, vmax : float, optional
        Colour limits of a continuous field (default: the range over all panels).
    title : str, optional
        Figure title.
    view : (elevation, azimuth)
        Camera angles, degrees.

    Returns
    -------
    matplotlib.figure.Figure
    """
    require(len(panels) > 0, "no panels to draw")
    colormap, norm = _color_scale(panels, categories, cmap, vmin, vmax)
    faces = [face_polygons(p.positions, p.mask) for p in panels]
    points = np.concatenate([polygons.reshape(-1, 3) for polygons, _, _ in faces])
    low, high = points.min(axis=0), points.max(axis=0)
    span = np.maximum(high - low, 1e-9)
    width = 4.8 * len(panels) + _BAR_MARGIN
    fig = Figure(figsize=(width, 4.4), dpi=110)
    top = 0.86 if title else 0.92
    fig.subplots_adjust(
        left=0.01, right=1.0 - _BAR_MARGIN / width, bottom=0.02, top=top, wspace=0.02
    )
    FigureCanvasAgg(fig)
    for index, (panel, (polygons, elements, normal_axes)) in enumerate(zip(panels, faces)):
        ax = fig.add_subplot(1, len(panels), index + 1, projection="3d")
        values = panel.values[tuple(elements.T)]
        rgba = colormap(norm(values))
        rgba[:, :3] *= np.asarray(_AXIS_SHADE)[normal_axes][:, None]
        ax.add_collection3d(
            Poly3DCollection(polygons, facecolors=rgba, edgecolors=(0, 0, 0, 0.25), linewidths=0.3)
        )
        ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), zlim=(low[2], high[2]))
        ax.set_box_aspect(tuple(span), zoom=0.95)
        ax.view_init(elev=view[0], azim=view[1])
        for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz"):
            axis.set_major_locator(MaxNLocator(nbins=4, integer=True))
            axis.set_label_text(rf"{name} ($\Delta_0$)", fontsize=8)
            axis.labelpad = 2
        ax.tick_params(labelsize=7, pad=0)
        ax.set_title(panel.title, fontsize=10)
    bar_axes = fig.add_axes((1.0 - (_BAR_MARGIN - 0.15) / width, 0.2, 0.18 / width, 0.6))
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=colormap), cax=bar_axes)
    bar.set_label(field_label)
    if categories:
        bar.set_ticks(np.arange(len(categories)), labels=list(categories))
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def plot_gel_3d(path: str | os.PathLike, panels: Sequence[Gel3DPanel], **options) -> Path:
    """Write :func:`gel_3d_figure` to ``path`` (.png/.pdf/.svg) atomically; returns the path."""
    return save_figure(gel_3d_figure(panels, **options), path)
