"""``gelbots swell-cube``: a free gel cube after a temperature jump, against the equilibrium.

Runs :mod:`gelbots.scenarios.free_swelling` (defaults: 8³ elements, 30 -> 15 °C, loops with
l = 4 in the loop-unfolding gel phi0 = 0.2, c0 v0 = 1e-3, n = 4, gamma0/b = 1, kappa = 1e3;
``--loops 0`` uses the thermo gel phi0 = 0.1, c0 v0 = 1e-3, n = 4) until rest and prints the
final stretch (mean V^1/3 and cube edge / size) against the homogeneous equilibrium root.

Run directory (``--out``): ``meta.json``, ``series.h5`` + ``series.xdmf`` (ParaView),
``checkpoints/``, ``stretch.png``, ``summary.json``. SIGINT/SIGTERM stop the run cleanly
within about a second (a checkpoint is written; exit code 130/143); ``--resume``
continues it with the parameters recorded in ``meta.json``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from gelbots.cli import app
from gelbots.cli._progress import (
    OutOption,
    OverwriteOption,
    QuietOption,
    ResumeOption,
    run_scenario,
    scenario_spec,
)

DEFAULT_OUT = Path("gelbots-out/swell-cube")


def _print_summary(summary: dict[str, Any], out: Path) -> None:
    p = summary["parameters"]
    state = "at rest" if summary["at_rest"] else "NOT at rest (t_end reached)"
    hours = summary["t_final_seconds"] / 3600.0
    lam = summary["lam_equilibrium"]
    typer.echo(
        f"free cube {p['size']}³, l = {p['loops']:g}, {p['t0_c']:g} → {p['t1_c']:g} °C: "
        f"{state} at t = {summary['t_final']:.6g} τ0 ({hours:.3g} h), {summary['steps']} steps"
    )
    typer.echo(f"  equilibrium root λ({p['t1_c']:g} °C)  {lam:.6f}")
    for label, key, diff in (
        ("mean V^1/3           ", "lam_volume", "relative_difference_volume"),
        ("cube edge / size     ", "lam_edge", "relative_difference_edge"),
    ):
        typer.echo(f"  {label}  {summary[key]:.6f}  (relative difference {summary[diff]:+.2e})")
    typer.echo(f"wrote {out}: series.h5/.xdmf, stretch.png, summary.json, meta.json, checkpoints/")


@app.command(
    "swell-cube", short_help="Free gel cube after a temperature jump, against the equilibrium."
)
def swell_cube(
    size: Annotated[int, typer.Option(help="Elements per cube edge (size³ elements).")] = 8,
    t0: Annotated[float, typer.Option("--T0", help="Initial temperature, °C.")] = 30.0,
    t1: Annotated[float, typer.Option("--T1", help="Temperature after the jump, °C.")] = 15.0,
    loops: Annotated[
        float, typer.Option(help="Kuhn segments per loop l (0: no loops, thermo gel).")
    ] = 4.0,
    phi0: Annotated[
        float | None,
        typer.Option(help="Polymer fraction φ0 (default 0.2 with loops, 0.1 without)."),
    ] = None,
    c0: Annotated[float | None, typer.Option(help="Strand density c0·v0 (default 1e-3).")] = None,
    n: Annotated[float | None, typer.Option(help="Kuhn segments per strand (default 4).")] = None,
    gamma: Annotated[float | None, typer.Option(help="Bell sensitivity γ0/b (default 1).")] = None,
    kappa: Annotated[
        float | None, typer.Option(help="Closure ratio κ (default 1e3 with loops).")
    ] = None,
    t_end: Annotated[
        float, typer.Option(help="Longest time after the jump, τ0 (stops earlier at rest).")
    ] = 20000.0,
    rest_speed: Annotated[
        float | None, typer.Option(help="Rest criterion: max node speed, Δ0/τ0 (default 1e-8).")
    ] = None,
    out: OutOption = DEFAULT_OUT,
    overwrite: OverwriteOption = False,
    resume: ResumeOption = False,
    quiet: QuietOption = False,
) -> None:
    """Free gel cube after a temperature jump: final size against the equilibrium root."""
    from gelbots.scenarios import free_swelling

    spec = scenario_spec(
        free_swelling,
        out,
        resume,
        free_swelling.FreeSwellingSpec,
        {
            "size": size,
            "t0_c": t0,
            "t1_c": t1,
            "loops": loops,
            "phi0": phi0,
            "c0": c0,
            "n": n,
            "gamma_over_b": gamma,
            "kappa": kappa,
            "t_end": t_end,
            **({} if rest_speed is None else {"rest_speed": rest_speed}),
        },
        {"t0_c": "--T0", "t1_c": "--T1", "gamma_over_b": "--gamma"},
    )
    summary = run_scenario(
        "swell-cube", free_swelling, spec, out, spec.t_end, resume, overwrite, quiet
    )
    _print_summary(summary, out)
