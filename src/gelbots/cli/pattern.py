"""``gelbots pattern``: the patterned gel of report Fig. 1, equilibrated at T0 and cooled to T1.

Runs :mod:`gelbots.scenarios.pattern`: ``--sections`` sections along x (default 8, loops in
alternate sections, the loop-unfolding gel of ``gelbots swell-cube``), relaxed to rest at
``--T0`` and again after cooling to ``--T1``. Prints the length change of every section and
the mean per kind.

Run directory (``--out``): ``meta.json``, ``series.h5`` + ``series.xdmf``, ``checkpoints/``,
``pattern_3d.png`` (initial and final shape coloured by region kind and by p_U),
``sections.png``, ``summary.json``. SIGINT/SIGTERM stop cleanly (exit code 130/143);
``--resume`` continues with the parameters recorded in ``meta.json``.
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
from gelbots.cli._types import Size3

DEFAULT_OUT = Path("gelbots-out/pattern")


def parse_section_size(text: str) -> Size3:
    """``"3"`` (a cube) or ``"4,3,3"`` (x, y, z) elements per section, each >= 1."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise typer.BadParameter(
            f"{text!r} must be one integer or three (x,y,z), e.g. 3 or 4,3,3"
        ) from None
    if len(values) == 1:
        values *= 3
    if len(values) != 3 or min(values) < 1:
        raise typer.BadParameter(f"{text!r} must be 1 or 3 integers >= 1")
    return Size3(tuple(values))


def _print_summary(summary: dict[str, Any], out: Path) -> None:
    p = summary["parameters"]
    state = "at rest" if summary["at_rest"] else "NOT at rest (time cap reached)"
    typer.echo(
        f"patterned gel, {p['sections']} sections of {'x'.join(map(str, p['section_size']))}, "
        f"{p['t0_c']:g} → {p['t1_c']:g} °C: {state} at t = {summary['t_final']:.6g} τ0"
    )
    typer.echo("  section  loops  length T0  length T1  change  volume change  p_U T1")
    for s in summary["sections"]:
        typer.echo(
            f"  {s['section']:7d}  {'yes' if s['loops'] else 'no':>5}  "
            f"{s['initial']['length']:9.4f}  {s['final']['length']:9.4f}  "
            f"{s['length_change']:6.3f}  {s['volume_change']:13.3f}  {s['final']['p_u']:6.3f}"
        )
    typer.echo(
        f"  mean length change: loops {summary['length_change_loops']:.3f}, "
        f"no loops {summary['length_change_plain']:.3f}; length ratio loops/no loops "
        f"{summary['length_ratio_initial']:.3f} → {summary['length_ratio_final']:.3f}"
    )
    typer.echo(
        f"wrote {out}: series.h5/.xdmf, pattern_3d.png, sections.png, summary.json, meta.json, "
        "checkpoints/"
    )


@app.command("pattern", short_help="Report Fig. 1: a patterned gel, loop sections swell more.")
def pattern_command(
    sections: Annotated[int, typer.Option(help="Sections along x (report Fig. 1: 8).")] = 8,
    section_size: Annotated[
        Size3,
        typer.Option(
            parser=parse_section_size,
            metavar="N|NX,NY,NZ",
            help="Elements per section: n (a cube) or x,y,z.",
        ),
    ] = "3",
    t0: Annotated[float, typer.Option("--T0", help="Equilibration temperature, °C.")] = 30.0,
    t1: Annotated[float, typer.Option("--T1", help="Temperature after cooling, °C.")] = 15.0,
    loops: Annotated[float, typer.Option(help="Kuhn segments per loop l (> 0).")] = 4.0,
    t_end: Annotated[
        float, typer.Option(help="Longest time after cooling, τ0 (stops earlier at rest).")
    ] = 20000.0,
    out: OutOption = DEFAULT_OUT,
    overwrite: OverwriteOption = False,
    resume: ResumeOption = False,
    quiet: QuietOption = False,
) -> None:
    """Patterned gel (report Fig. 1): loop sections swell more than the others on cooling."""
    from gelbots.scenarios import pattern

    spec = scenario_spec(
        pattern,
        out,
        resume,
        pattern.PatternSpec,
        {
            "sections": sections,
            "section_size": section_size,
            "t0_c": t0,
            "t1_c": t1,
            "loops": loops,
            "t_end": t_end,
        },
        {"t0_c": "--T0", "t1_c": "--T1"},
    )
    t_total = spec.t_equilibrate + spec.t_end
    summary = run_scenario("pattern", pattern, spec, out, t_total, resume, overwrite, quiet)
    _print_summary(summary, out)
