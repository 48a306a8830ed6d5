"""Report Fig. 4: equilibrium gel size lam versus temperature for several loop lengths l.

Stable branches are solid, unstable ones dashed; the jumps of the quasi-static cooling and
heating paths are arrows, annotated with their temperatures.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import gelbots.plotting  # noqa: F401  (Agg backend)
from gelbots.equilibrium import SwellingBranches

from matplotlib.backends.backend_agg import FigureCanvasAgg  # isort: skip
from matplotlib.figure import Figure  # isort: skip
from matplotlib.lines import Line2D  # isort: skip


def swelling_figure(
    curves: Sequence[tuple[float, SwellingBranches]],
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> Figure:
    """Build the Fig. 4 figure.

    Parameters
    ----------
    curves : sequence of (l, SwellingBranches)
        One entry per loop length l (Kuhn segments), as returned by
        :func:`gelbots.equilibrium.swelling_branches`.
    title : str or None
        Figure title.
    labels : sequence of str, optional
        Legend label of every curve (default ``l = <l>``), e.g. with the light intensity.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (no global state).
    """
    fig = Figure(figsize=(7.5, 5.2), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    colors = [f"C{k % 10}" for k in range(len(curves))]
    if labels is None:
        labels = [f"l = {l:g}" for l, _ in curves]
    for (_, result), color, label in zip(curves, colors, labels, strict=True):
        first = True
        for branch_id in range(result.n_branches):
            t, lam, stable = result.branch(branch_id)
            ax.plot(
                t,
                lam,
                linestyle="-" if stable else "--",
                linewidth=1.8 if stable else 1.2,
                color=color,
                label=label if (stable and first) else None,
            )
            first = first and not stable
        for jumps, side in ((result.cooling_jumps, -1), (result.heating_jumps, 1)):
            for jump in jumps:
                x = 0.5 * (jump.temperature_c + jump.previous_temperature_c)
                ax.annotate(
                    "",
                    xy=(x, jump.lam_to),
                    xytext=(x, jump.lam_from),
                    arrowprops={
                        "arrowstyle": "-|>",
                        "color": color,
                        "lw": 1.2,
                        "shrinkA": 0,
                        "shrinkB": 0,
                    },
                )
                # jump temperature at the arrowhead: above it (cooling), below it (heating)
                ax.annotate(
                    f"{x:.1f} °C",
                    xy=(x, jump.lam_to),
                    xytext=(0, -side * 3),
                    textcoords="offset points",
                    ha="center",
                    va="bottom" if side < 0 else "top",
                    fontsize=7,
                    color=color,
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8},
                )
    ax.set_xlabel("temperature T (°C)")
    ax.set_ylabel(r"gel size $\lambda$ (relative to the as-prepared state)")
    if title:
        ax.set_title(title, fontsize=9)
    handles, labels = ax.get_legend_handles_labels()
    handles += [
        Line2D([], [], color="k", linestyle="-", label="stable"),
        Line2D([], [], color="k", linestyle="--", label="unstable"),
        Line2D(
            [],
            [],
            color="k",
            marker=r"$\uparrow$",
            linestyle="none",
            label="jump on cooling (up) / heating (down)",
        ),
    ]
    ax.legend(handles=handles, fontsize=8, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def write_swelling_figure(
    curves: Sequence[tuple[float, SwellingBranches]],
    path: str | os.PathLike,
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> Path:
    """Draw Fig. 4 and write it as PNG atomically (a temporary file renamed into place).

    Parameters
    ----------
    curves : sequence of (l, SwellingBranches)
        One entry per loop length.
    path : path-like
        Output file (.png).
    title : str or None
        Figure title.
    labels : sequence of str, optional
        Legend labels (:func:`swelling_figure`).

    Returns
    -------
    Path
        The written file.
    """
    path = Path(path)
    fig = swelling_figure(curves, title, labels)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as handle:
            fig.savefig(handle, format="png")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
