"""``gelbots design``: search for the gel bot that walks best (docs/design.md).

Needs the ``cluster`` extra (dask.distributed, pandas, pyarrow, optuna); without it the
command says so in one line. Optuna, dask and JAX are imported inside the command body.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gelbots.cli import app
from gelbots.cli._progress import kept_on_interrupt, progress_output
from gelbots.cli.sweep import CLUSTER_MODULES, check_scheduler, require_cluster_extra


@app.command(short_help="Search for the bot design that walks best (Optuna on dask).")
def design(
    file: Annotated[
        Path, typer.Argument(help="Design spec TOML (base bot, objective, variables).")
    ],
    out: Annotated[
        Path | None, typer.Option("--out", help="Study directory (default gelbots-out/<stem>).")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of a running dask scheduler (tcp://host:8786)."),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option("--workers", min=1, help="Evaluations at once (default: the spec's)."),
    ] = None,
    budget: Annotated[
        int | None,
        typer.Option("--budget", min=1, help="Finished evaluations in all (default: the spec's)."),
    ] = None,
    refine: Annotated[
        int,
        typer.Option(
            "--refine",
            min=0,
            help="Projected gradient steps from the best design (durations, temperatures) on "
            "the differentiable gait; writes refined.toml.",
        ),
    ] = 0,
    quiet: Annotated[
        bool, typer.Option("--quiet", help="No progress lines (one per evaluation).")
    ] = False,
) -> None:
    """Run (or continue) a design study: every evaluation is a scenario run of the base bot
    with the trial's variables, scored by the objective and the constraints. The study is kept
    in <out>/study.db, so the same command continues an interrupted study (also after kill -9)
    without repeating a finished evaluation. Writes evaluations.csv/.parquet, best.toml (replay
    it with gelbots run), history.png, parallel.png, pareto.png and gait.png."""
    require_cluster_extra("gelbots design", (*CLUSTER_MODULES, "optuna"))
    if scheduler is not None:
        check_scheduler(scheduler)

    from gelbots.design import load_design, run_design
    from gelbots.design.spec import OBJECTIVE_UNITS

    spec = load_design(file, out)
    with kept_on_interrupt("evaluations", spec.out, "gelbots design"):
        with progress_output(quiet, bar=False):
            result = run_design(
                spec, scheduler=scheduler, workers=workers, budget=budget, refine=refine
            )
    table = result.table
    done = table[table["state"] == "complete"]
    feasible = int(done["feasible"].fillna(False).astype(bool).sum())
    typer.echo(
        f"{len(done)} evaluations ({result.ran} run now, {feasible} feasible); "
        f"results in {spec.out / 'evaluations.csv'}"
    )
    best = result.best
    if best is None:
        typer.echo("no feasible design found", err=True)
        return
    typer.echo(f"best: trial {int(best['trial'])} -> {result.best_file}")
    width = max(len(n) for n in (*spec.names, "stride", "speed"))
    base = done[done["baseline"]]
    base_row = None if base.empty else base.iloc[0]
    typer.echo(f"  {'':{width}}  {'best':>12}  {'base':>12}")
    for name in (*spec.names, "stride", "speed"):
        unit = OBJECTIVE_UNITS.get(name, "")
        base_text = "" if base_row is None else _cell(base_row[name])
        typer.echo(f"  {name:{width}}  {_cell(best[name]):>12}  {base_text:>12}  {unit}")
    if result.refinement is not None and result.refinement.path is not None:
        history = result.refinement.history
        objective = spec.spec.objectives()[0]
        for k, entry in enumerate(history):
            gradient = entry["gradient"] or {}
            slopes = ", ".join(f"d/d{n} {g:.3g}" for n, g in gradient.items())
            typer.echo(f"refine {k}: {objective} {entry['objective']:.5g} (path) {slopes}")
        typer.echo(f"refined design -> {result.refinement.path} (replay it with gelbots run)")


def _cell(value) -> str:
    if isinstance(value, bool) or value is None:
        return str(value)
    try:
        return f"{float(value):.5g}"
    except (TypeError, ValueError):
        return str(value)
