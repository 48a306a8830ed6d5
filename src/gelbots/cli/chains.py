"""``gelbots chains``: steady-state unfolding of loop-bearing chains (report Fig. 3)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from gelbots.cli import app
from gelbots.cli._types import ClosureModel, DensityModel
from gelbots.errors import GelbotsInputError

DEFAULT_OUT = Path("gelbots-out") / "chains"
# The curve stops just below full extension, x_n = lambda_bar / sqrt(n) = 1 - X_END_GAP.
X_END_GAP = 1e-6


def parse_gammas(text: str) -> list[float]:
    """Parse a comma-separated list of gamma0/b values (each a finite number > 0, no repeats)."""
    rule = "must be a comma-separated list of distinct numbers > 0, e.g. 0.25,0.5,1,2"
    items = [item.strip() for item in text.split(",")]
    if not text.strip() or any(not item for item in items):
        raise GelbotsInputError(f"--gamma = {text!r} {rule}")
    values = []
    for item in items:
        try:
            value = float(item)
        except ValueError:
            raise GelbotsInputError(
                f"--gamma = {text!r}: {item!r} is not a number; {rule}"
            ) from None
        if not math.isfinite(value) or value <= 0.0:
            raise GelbotsInputError(f"--gamma = {text!r}: {item!r} {rule}")
        values.append(value)
    if len(set(values)) != len(values):
        raise GelbotsInputError(f"--gamma = {text!r} has repeated values; {rule}")
    return values


def _validate(n: float, l: float, kappa: float) -> None:
    if not (math.isfinite(n) and n > 1.0):
        raise GelbotsInputError(
            f"--n = {n!r} must be a finite number > 1 (the curve spans 1 <= lambda_bar < sqrt(n))"
        )
    if not (math.isfinite(l) and l >= 0.0):
        raise GelbotsInputError(f"--l = {l!r} must be a finite number >= 0")
    if not (math.isfinite(kappa) and kappa > 0.0):
        raise GelbotsInputError(f"--kappa = {kappa!r} must be a finite number > 0")


def half_unfolding_stretch(lam_bar, p_u, p_of_lambda) -> float | None:
    """First lambda_bar on the grid's range where p_U = 1/2 (bisection between grid points).

    Returns ``lam_bar[0]`` when p_U >= 1/2 already at the start and None when p_U stays
    below 1/2 on the whole grid.
    """
    from scipy.optimize import brentq

    above = np.nonzero(np.asarray(p_u) >= 0.5)[0]
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(lam_bar[0])
    return float(
        brentq(lambda x: float(p_of_lambda(x)) - 0.5, lam_bar[i - 1], lam_bar[i], xtol=1e-12)
    )


@app.command(short_help="Report Fig. 3: unfolded fraction p_U of loop chains.")
def chains(
    n: Annotated[
        float, typer.Option("--n", help="Kuhn segments of the load-bearing (folded) chain, > 1.")
    ] = 4.0,
    l: Annotated[float, typer.Option("--l", help="Kuhn segments hidden in the loop, >= 0.")] = 4.0,
    gamma: Annotated[
        str,
        typer.Option(
            "--gamma", metavar="G1,G2,...", help="Distinct Bell sensitivities gamma0/b, each > 0."
        ),
    ] = "0.25,0.5,1,2",
    kappa: Annotated[
        float, typer.Option("--kappa", help="k_f0 / (k_r0 b^3), > 0 (report eq. 6).")
    ] = 1e4,
    density: Annotated[
        DensityModel,
        typer.Option(
            "--density", help="End-to-end density: saddle (report eq. 5) or exact (FJC sum)."
        ),
    ] = "saddle",
    closure: Annotated[
        ClosureModel, typer.Option("--closure", help="Loop-closure density P_l(0).")
    ] = "gaussian",
    points: Annotated[
        int, typer.Option("--points", min=2, help="Number of lambda_bar values.")
    ] = 400,
    out: Annotated[
        Path, typer.Option("--out", help="Output directory (created if missing).")
    ] = DEFAULT_OUT,
) -> None:
    """Steady-state chain unfolding p_U(lambda_bar) for several gamma0/b (report Fig. 3).

    p_U follows report eq. (6) with R = lambda_bar sqrt(n) b, for lambda_bar from 1 to just below sqrt(n) (x_n = 1 - 1e-6). Writes two files into OUT:

    fig3_unfolding.png: p_U against lambda_bar, one curve per gamma0/b.

    fig3_unfolding.csv: comma-separated, one header line, then one row per lambda_bar. Columns: lambda_bar (mean chain stretch); x_n (= lambda_bar / sqrt(n), relative extension of the n-segment chain); then pU_gamma=<value> for each gamma0/b in the order given (steady unfolded fraction, 0..1), e.g. lambda_bar,x_n,pU_gamma=0.25,pU_gamma=0.5,pU_gamma=1,pU_gamma=2.

    Prints a table of the lambda_bar at which p_U = 1/2 for each gamma0/b. The exact models need integer n >= 3 (and l >= 3 for the exact closure).
    """
    gammas = parse_gammas(gamma)
    _validate(n, l, kappa)
    density, closure = DensityModel(density).value, ClosureModel(closure).value
    if out.exists() and not out.is_dir():
        raise GelbotsInputError(f"--out = '{out}' exists and is not a directory")

    from gelbots.io.atomic import atomic_write_text
    from gelbots.physics.chains import unfolded_fraction_steady
    from gelbots.plotting.fig3 import plot_unfolding

    # exact models need Python integers (they set the number of terms of a sum)
    n_arg = int(n) if float(n).is_integer() else n
    l_arg = int(l) if float(l).is_integer() else l
    sqrt_n = math.sqrt(n)
    lam_bar = np.linspace(1.0, sqrt_n * (1.0 - X_END_GAP), points)
    x_n = lam_bar / sqrt_n

    def steady(lam, g):
        return unfolded_fraction_steady(lam, n_arg, l_arg, g, kappa, density, closure)

    p_u = np.stack([steady(lam_bar, g) for g in gammas])

    out.mkdir(parents=True, exist_ok=True)
    png = plot_unfolding(
        out / "fig3_unfolding.png", lam_bar, p_u, gammas, n, l, kappa, density, closure
    )
    header = ",".join(["lambda_bar", "x_n"] + [f"pU_gamma={g:g}" for g in gammas])
    rows = np.column_stack([lam_bar, x_n, p_u.T])
    lines = [header] + [",".join(f"{v:.12g}" for v in row) for row in rows]
    csv = out / "fig3_unfolding.csv"
    atomic_write_text(csv, "\n".join(lines) + "\n")

    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"p_U = 1/2 (n = {n:g}, l = {l:g}, kappa = {kappa:g}, {density}/{closure})")
    table.add_column("gamma0/b", justify="right")
    table.add_column("lambda_bar at p_U = 1/2", justify="right")
    table.add_column("x_n", justify="right")
    for g, curve in zip(gammas, p_u, strict=True):
        half = half_unfolding_stretch(lam_bar, curve, lambda lam, g=g: steady(lam, g))
        if half is None:
            table.add_row(f"{g:g}", "not reached", "-")
        elif half == lam_bar[0] and curve[0] > 0.5:
            table.add_row(f"{g:g}", f"<= {half:.4f}", "-")
        else:
            table.add_row(f"{g:g}", f"{half:.4f}", f"{half / sqrt_n:.4f}")
    console = Console()
    console.print(table)
    console.print(f"wrote {png}")
    console.print(f"wrote {csv}")
