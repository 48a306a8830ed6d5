"""``gelbots swelling``: equilibrium swelling curves with loops (report Fig. 4).

For each loop length l it computes every free-swelling equilibrium lam(T) (stable and unstable
branches) and the quasi-static cooling and heating paths with their jumps, then writes

* ``fig4_swelling.png``: lam vs T per l; stable branches solid, unstable dashed, jumps as arrows
  annotated with their temperatures;
* ``fig4_swelling.csv``: every root, one row each, columns

  ``l``          Kuhn segments in the loop,
  ``T_C``        temperature (°C),
  ``lam``        isotropic stretch relative to the as-prepared state,
  ``stable``     1 if stable (d sigma/d lam > 0), 0 if unstable,
  ``branch_id``  branch number within this l (0, 1, ...; one continuous curve, one stability),

and prints a table of lam(15 °C) and lam(30 °C) on the cooling path and the jump temperatures.
15 °C and 30 °C are added to the temperature grid when they lie inside it.

With ``--light I1,I2,...`` (SP photo-gels, docs/light.md) every loop length is drawn under each
steady uniform intensity I: chi0 gains chi_SP Z_ss(I) (light eq. 2), which moves the transition
down by about dT = chi_SP Z_ss / |dchi0/dT| (printed per curve); the CSV gains a column ``I``
after ``l``.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from gelbots.cli import app
from gelbots.cli._types import Numbers, StrandModel, Temperatures, number_list, temperatures
from gelbots.errors import GelbotsInputError, require
from gelbots.physics.material import GelMaterial

CSV_COLUMNS = ("l", "T_C", "lam", "stable", "branch_id")
LIGHT_CSV_COLUMNS = ("l", "I", "T_C", "lam", "stable", "branch_id")
REPORT_TEMPERATURES = (15.0, 30.0)
DEFAULT_OUT = Path("gelbots-out/swelling")


def _materials(n, loops, phi0, c0, gamma, kappa, strand_model) -> list[tuple[float, GelMaterial]]:
    require(0 < phi0 < 1, "--phi0", phi0, "must be in (0, 1)")
    require(0 < c0 < math.inf, "--c0", c0, "must be > 0")
    require(n > 0, "--n", n, "must be > 0 (inf for neo-Hookean strands without loops)")
    require(0 < gamma < math.inf, "--gamma", gamma, "must be > 0")
    require(0 < kappa < math.inf, "--kappa", kappa, "must be > 0")
    for l in loops:
        require(0 <= l < math.inf, "--l", l, "must be >= 0 (Kuhn segments in the loop)")
        require(l == 0 or math.isfinite(n), "--n", n, "must be finite when --l has loops")
    return [
        (
            l,
            GelMaterial(
                phi0=phi0,
                c0=c0,
                n=n,
                l=l,
                gamma_over_b=gamma,
                kappa=kappa,
                strand_model=strand_model,
            ),
        )
        for l in loops
    ]


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", newline="") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def branches_csv(curves, intensities=None) -> str:
    """CSV text of every root of every curve (columns :data:`CSV_COLUMNS`; with
    ``intensities``, one per curve, :data:`LIGHT_CSV_COLUMNS`)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS if intensities is None else LIGHT_CSV_COLUMNS)
    for k, (l, result) in enumerate(curves):
        light = [] if intensities is None else [f"{intensities[k]:g}"]
        for t, lam, stable, branch in zip(
            result.root_temperature,
            result.root_lam,
            result.root_stable,
            result.root_branch,
            strict=True,
        ):
            row = [f"{t:.6g}", f"{lam:.10g}", int(stable), int(branch)]
            writer.writerow([f"{l:g}", *light, *row])
    return buffer.getvalue()


def transition_temperature(result) -> float:
    """Where the cooling path's size is halfway between its ends (°C, linear interpolation):
    a measure of the transition that exists with and without a jump."""
    lam, temps = result.cooling_lam, result.temperatures
    ok = np.isfinite(lam)
    lam, temps = lam[ok], temps[ok]
    if lam.size < 2:
        return math.nan
    half = 0.5 * (lam.max() + lam.min())
    above = np.nonzero(lam < half)[0]
    if not above.size or above[0] == 0:
        return math.nan
    k = above[0]
    return float(np.interp(half, [lam[k], lam[k - 1]], [temps[k], temps[k - 1]]))


def _path_value(result, t: float) -> str:
    mask = np.isclose(result.temperatures, t, rtol=0, atol=1e-9)
    if not mask.any() or not np.isfinite(result.cooling_lam[mask][0]):
        return "—"
    return f"{result.cooling_lam[mask][0]:.4f}"


def _jump_text(jumps) -> str:
    if not jumps:
        return "—"
    return ", ".join(
        f"{0.5 * (j.temperature_c + j.previous_temperature_c):.2f} ({j.lam_from:.3f}→{j.lam_to:.3f})"
        for j in jumps
    )


def _photo(light, chi_sp, k_light, k_dark):
    """The photo-gel constants of --light (validated; dark defaults without --light)."""
    from gelbots.physics.light import PhotoParameters

    if light is not None:
        for i in light:
            require(0 <= i < math.inf, "--light", i, "must be intensities >= 0")
    given = {"k_light": k_light, "k_dark": k_dark, "chi_sp": chi_sp}
    try:
        return PhotoParameters(absorbance=0.0, **{k: v for k, v in given.items() if v is not None})
    except GelbotsInputError as error:
        raise GelbotsInputError(str(error).replace("light.", "--").replace("_", "-")) from None


def chi0_slope(temperature_c: float) -> float:
    """|dchi0/dT| at ``temperature_c`` (°C), per K (central difference of report eq. 8)."""
    from gelbots.physics.flory_huggins import chi0

    return abs(float(chi0(temperature_c + 0.5) - chi0(temperature_c - 0.5)))


@app.command(short_help="Report Fig. 4: equilibrium swelling curves with loops.")
def swelling(
    n: Annotated[
        float,
        typer.Option(help="Kuhn segments of the load-bearing (folded) strand; inf = neo-Hookean."),
    ] = 4.0,
    l: Annotated[
        Numbers,
        typer.Option(
            parser=number_list, metavar="L1,L2,...", help="Loop lengths (Kuhn segments), >= 0."
        ),
    ] = "0,2,4,8,16",
    phi0: Annotated[
        float, typer.Option(help="Polymer fraction in the as-prepared state, in (0, 1).")
    ] = 0.3,
    c0: Annotated[float, typer.Option(help="Strand density c0 v0 (dimensionless), > 0.")] = 5e-4,
    gamma: Annotated[
        float, typer.Option(help="Bell sensitivity gamma0/b of the loop bond, > 0.")
    ] = 1.0,
    kappa: Annotated[float, typer.Option(help="Closure/rupture ratio k_f0/(k_r0 b^3), > 0.")] = 1e4,
    strand_model: Annotated[
        StrandModel,
        typer.Option(
            help="Unfolded-strand model (the report's literal one or the shared end-to-end)."
        ),
    ] = "shared-end-to-end",
    temperature_grid: Annotated[
        Temperatures,
        typer.Option(
            "--T",
            parser=temperatures,
            metavar="START:STOP:STEP|T1,T2,...",
            help="Temperatures in °C: start:stop:step (stop included) or a comma list.",
        ),
    ] = "5:40:0.25",
    light: Annotated[
        Numbers | None,
        typer.Option(
            parser=number_list,
            metavar="I1,I2,...",
            help="Steady uniform light intensities (1 = full) of an SP photo-gel: curves per "
            "intensity, the transition shifted by chi_SP Z_ss (docs/light.md).",
        ),
    ] = None,
    chi_sp: Annotated[
        float | None,
        typer.Option(help="With --light: chi_SP, chi0 rises by chi_SP Z (default 0.2)."),
    ] = None,
    k_light: Annotated[
        float | None,
        typer.Option(help="With --light: photo-conversion rate at I = 1, 1/tau0 (default 0.9)."),
    ] = None,
    k_dark: Annotated[
        float | None,
        typer.Option(help="With --light: dark relaxation rate, 1/tau0 (default 0.1)."),
    ] = None,
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = DEFAULT_OUT,
) -> None:
    """Equilibrium swelling curves lam(T) with loops, all branches and the hysteresis (report Fig. 4).

    Writes fig4_swelling.png and fig4_swelling.csv (columns l, T_C, lam, stable, branch_id:
    one row per equilibrium; stable = 1 when d sigma/d lam > 0; branch_id numbers the continuous
    curves within each l) into --out, and prints lam(15 °C), lam(30 °C) on the cooling path and
    the jump temperatures per l.
    """
    from rich.console import Console
    from rich.table import Table

    from gelbots.equilibrium import swelling_branches
    from gelbots.plotting.fig4 import write_swelling_figure

    started = time.perf_counter()
    curves_in = _materials(n, l, phi0, c0, gamma, kappa, StrandModel(strand_model).value)
    temps = temperature_grid
    extra = [t for t in REPORT_TEMPERATURES if temps.min() <= t <= temps.max()]
    temps = np.unique(np.concatenate([temps, extra]))
    photo = _photo(light, chi_sp, k_light, k_dark)
    intensities = [0.0] if light is None else [float(i) for i in light]
    runs = [(loop, material, i) for loop, material in curves_in for i in intensities]
    curves = [
        (loop, swelling_branches(material, temps, chi_shift=float(photo.steady_chi_shift(i))))
        for loop, material, i in runs
    ]
    labels = None
    if light is not None:
        labels = [f"l = {loop:g}, I = {i:g}" for loop, _, i in runs]

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise GelbotsInputError(
            f"--out = {str(out)!r} cannot be created: {error.strerror}"
        ) from None
    csv_path = out / "fig4_swelling.csv"
    _atomic_write_text(
        csv_path, branches_csv(curves, None if light is None else [i for _, _, i in runs])
    )
    m0 = curves_in[0][1]
    title = f"n = {m0.n:g}, phi0 = {m0.phi0:g}, c0 v0 = {m0.c0:g}"
    if any(material.has_loops for _, material in curves_in):
        title += f", gamma0/b = {m0.gamma_over_b:g}, kappa = {m0.kappa:g}, {m0.strand_model}"
    if light is not None:
        title += (
            f"; light: chi_SP = {photo.chi_sp:g}, k_L = {photo.k_light:g}, "
            f"k_D = {photo.k_dark:g} 1/τ0"
        )
    png_path = write_swelling_figure(curves, out / "fig4_swelling.png", title=title, labels=labels)

    table = Table(title="Free swelling: cooling path and jumps (report Fig. 4)")
    table.add_column("l", justify="right")
    table.add_column("λ(15 °C)", justify="right")
    table.add_column("λ(30 °C)", justify="right")
    table.add_column("cooling jump: T °C (λ)")
    table.add_column("heating jump: T °C (λ)")
    shifts = []
    dark = {}
    for (loop, result), (_, _, i) in zip(curves, runs, strict=True):
        table.add_row(
            f"{loop:g}" if light is None else f"{loop:g}, I = {i:g}",
            _path_value(result, 15.0),
            _path_value(result, 30.0),
            _jump_text(result.cooling_jumps),
            _jump_text(result.heating_jumps),
        )
        if light is not None:
            transition = transition_temperature(result)
            dark.setdefault(loop, transition if i == 0 else math.nan)
            predicted = float(photo.steady_chi_shift(i)) / chi0_slope(transition)
            shifts.append(
                f"l = {loop:g}, I = {i:g}: transition (half size) at {transition:.2f} °C, "
                f"shifted by {transition - dark[loop]:+.2f} K "
                f"(chi_SP Z_ss / |dchi0/dT|: {-predicted:+.2f} K)"
            )
    console = Console()
    console.print(title, soft_wrap=True)
    console.print(table)
    for line in shifts:
        console.print(line, soft_wrap=True, highlight=False)
    step = np.min(np.diff(temps)) if temps.size > 1 else 0.0
    console.print(
        f"jump temperatures: midpoint of the grid step (±{step / 2:g} °C)", soft_wrap=True
    )
    console.print(f"wrote {png_path}", soft_wrap=True, highlight=False)
    console.print(f"wrote {csv_path}", soft_wrap=True, highlight=False)
    console.print(f"done in {time.perf_counter() - started:.1f} s", highlight=False)
