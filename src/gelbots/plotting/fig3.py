"""Report Fig. 3: steady-state probability of chain unfolding p_U against chain extension."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from gelbots.io.atomic import atomic_path


def plot_unfolding(
    path: str | os.PathLike[str],
    lam_bar,
    p_u,
    gammas: Sequence[float],
    n: float,
    l: float,
    kappa: float,
    density_model: str = "saddle",
    closure_model: str = "gaussian",
) -> Path:
    """Plot p_U(lambda_bar), one curve per gamma0/b, and write it as a PNG (atomically).

    Parameters
    ----------
    path : path-like
        Output PNG file; its directory must exist.
    lam_bar : array_like, shape (m,)
        Mean chain stretch lambda_bar (dimensionless), the x axis.
    p_u : array_like, shape (len(gammas), m)
        Steady unfolded fraction for each gamma0/b (report eq. 6).
    gammas : sequence of float
        Bell sensitivities gamma0/b, one per row of ``p_u``.
    n, l : float
        Load-bearing and loop Kuhn segments (for the title and the sqrt(n) marker).
    kappa : float
        k_f0 / (k_r0 b^3) (for the title).
    density_model, closure_model : str
        Chain models used (for the title).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    lam_bar = np.asarray(lam_bar, dtype=float)
    p_u = np.asarray(p_u, dtype=float)
    fig, ax = plt.subplots(figsize=(6.4, 4.6), dpi=120)
    try:
        for gamma, curve in zip(gammas, p_u, strict=True):
            ax.plot(lam_bar, curve, lw=1.8, label=rf"$\gamma_0/b$ = {gamma:g}")
        ax.axvline(math.sqrt(n), color="0.5", ls=":", lw=1.0, label=r"full extension $\sqrt{n}$")
        ax.set_xlabel(r"chain extension $\bar\lambda$")
        ax.set_ylabel(r"probability of unfolding $p_U$")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlim(lam_bar[0], max(lam_bar[-1], math.sqrt(n)) + 0.02 * (lam_bar[-1] - lam_bar[0]))
        ax.set_title(
            f"Steady-state unfolding: n = {n:g}, l = {l:g}, $\\kappa$ = {kappa:g}\n"
            f"({density_model} end-to-end density, {closure_model} loop closure)",
            fontsize=10,
        )
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=9)
        fig.tight_layout()
        target = Path(path)
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return target
