"""``gelbots sweep``: run a parameter sweep of a scenario on dask.distributed.

Sweeps need the ``cluster`` extra (dask.distributed, pandas, pyarrow); without it the command
says so in one line. A ``--scheduler`` address is checked (a TCP connection within
:data:`SCHEDULER_CONNECT_TIMEOUT` seconds) before any work is planned.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Annotated
from urllib.parse import urlsplit

import typer

from gelbots.cli import app
from gelbots.cli._progress import kept_on_interrupt, progress_output
from gelbots.errors import GelbotsInputError

#: Modules of the ``cluster`` extra that a sweep imports.
CLUSTER_MODULES = ("distributed", "pandas", "pyarrow")
CLUSTER_INSTALL = 'pip install "gelbots[cluster]"'
#: Seconds to wait for a TCP connection to ``--scheduler``.
SCHEDULER_CONNECT_TIMEOUT = 3.0
DEFAULT_SCHEDULER_PORT = 8786


def require_cluster_extra(
    command: str = "gelbots sweep", modules: tuple[str, ...] = CLUSTER_MODULES
) -> None:
    """Import the ``cluster`` extra's modules that ``command`` needs.

    Raises
    ------
    GelbotsInputError
        Naming the command, the missing module and the install command.
    """
    import importlib

    for name in modules:
        try:
            importlib.import_module(name)
        except ImportError:
            raise GelbotsInputError(
                f"{command} needs the cluster extra ({name} is not installed): {CLUSTER_INSTALL}"
            ) from None


def check_scheduler(address: str) -> None:
    """Fail fast unless a TCP connection to the dask scheduler at ``address`` opens.

    Parameters
    ----------
    address : str
        ``tcp://host:port``, ``host:port`` or ``host`` (port 8786).

    Raises
    ------
    GelbotsInputError
        If the address cannot be parsed or nothing accepts a connection there within
        :data:`SCHEDULER_CONNECT_TIMEOUT` seconds.
    """
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port or DEFAULT_SCHEDULER_PORT
    except ValueError:
        host = None
    if parts.scheme != "tcp" or not host:
        raise GelbotsInputError(f"--scheduler = {address!r} must look like tcp://host:8786")
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_CONNECT_TIMEOUT).close()
    except OSError as error:
        reason = "timed out" if isinstance(error, TimeoutError) else (error.strerror or error)
        raise GelbotsInputError(
            f"--scheduler = {address!r}: no dask scheduler reachable at {host}:{port} "
            f"({reason}); start one with `dask scheduler` or leave --scheduler out for a "
            "local cluster"
        ) from None


@app.command(short_help="Run a parameter sweep of a scenario file on dask.")
def sweep(
    file: Annotated[Path, typer.Argument(help="Sweep TOML file (base scenario + axes).")],
    scheduler: Annotated[
        str | None,
        typer.Option("--scheduler", help="Address of a running dask scheduler (tcp://host:8786)."),
    ] = None,
    workers: Annotated[
        int, typer.Option("--workers", min=1, help="Worker processes of the local cluster.")
    ] = 2,
    out: Annotated[
        Path | None, typer.Option("--out", help="Sweep directory (default gelbots-out/<stem>).")
    ] = None,
    batch_size: Annotated[
        int | None,
        typer.Option(
            "--batch-size",
            min=1,
            help="Most points per task (default 16); points of one task that share a shape run "
            "as one vmapped batch. 1 = every point on its own.",
        ),
    ] = None,
    quiet: Annotated[
        bool, typer.Option("--quiet", help="No progress lines (points done, ETA).")
    ] = False,
) -> None:
    """Run every point of a sweep (one run directory each) and write results.csv,
    results.parquet and sweep.png. Points with a complete run of the same resolved scenario
    are skipped, so an interrupted sweep continues where it stopped; points whose scenario
    changed since (values, overrides, base) run again, and are named; failed points are
    recorded, not fatal. A progress line (points done, ETA) follows every finished task.
    Needs the cluster extra: pip install "gelbots[cluster]"."""
    require_cluster_extra()
    if scheduler is not None:
        check_scheduler(scheduler)

    from gelbots.sweep import (
        DEFAULT_BATCH_SIZE,
        RESULTS_CSV,
        base_changed,
        load_sweep,
        run_sweep,
        stale_points,
    )

    spec = load_sweep(file, out)
    if base_changed(spec):
        typer.echo(
            f"the base scenario changed since the last sweep in {spec.out}: every point whose "
            "resolved scenario changed runs again"
        )
    changed = stale_points(spec)
    if changed:
        indices = ", ".join(str(p.index) for p in changed)
        typer.echo(f"{len(changed)} point(s) changed since the last sweep run again: {indices}")
    with kept_on_interrupt("points", spec.out, "gelbots sweep"), progress_output(quiet, bar=False):
        table = run_sweep(spec, scheduler, workers, batch_size or DEFAULT_BATCH_SIZE)
    counts = table["status"].value_counts().to_dict()
    summary = ", ".join(f"{counts.get(s, 0)} {s}" for s in ("ok", "failed", "skipped"))
    typer.echo(f"{len(table)} points: {summary}; results in {spec.out / RESULTS_CSV}")
    for row in table[table["status"] == "failed"].itertuples():
        typer.echo(f"point {row.point} failed: {row.error}", err=True)
    for row in table[table["converged"] == False].itertuples():  # noqa: E712 - None: no run
        typer.echo(
            f"warning: point {row.point}: a step ran to its cap, not at rest: the value is "
            f"not converged (see {row.run_dir}/summary.json)",
            err=True,
        )
