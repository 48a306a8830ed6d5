"""``gelbots sweep``: run a parameter sweep of a scenario on dask.distributed."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from gelbots.cli import app
from gelbots.sweep import DEFAULT_BATCH_SIZE, RESULTS_CSV, load_sweep, run_sweep


@app.command()
def sweep(
    file: Annotated[Path, typer.Argument(help="Sweep TOML file (base scenario + axes).")],
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of a running dask scheduler (tcp://host:8786)."),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", help="Worker processes of the local cluster.")
    ] = 2,
    out: Annotated[
        Path | None, typer.Option("--out", help="Sweep directory (default gelbots-out/<stem>).")
    ] = None,
    batch_size: Annotated[
        int,
        typer.Option(
            "--batch-size",
            help="Most points per task; points of one task that share a shape run as one "
            "vmapped batch (docs/batching.md). 1 = every point on its own.",
        ),
    ] = DEFAULT_BATCH_SIZE,
) -> None:
    """Run every point of a sweep (one run directory each) and write results.csv,
    results.parquet and sweep.png. Points with a complete summary.json are skipped, so an
    interrupted sweep continues where it stopped; failed points are recorded, not fatal."""
    spec = load_sweep(file, out)
    table = run_sweep(spec, scheduler, workers, batch_size)
    counts = table["status"].value_counts().to_dict()
    summary = ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "skipped"))
    typer.echo(f"{len(table)} points: {summary}; results in {spec.out / RESULTS_CSV}")
    for row in table[table["status"] == "failed"].itertuples():
        typer.echo(f"point {row.point} failed: {row.error}", err=True)
