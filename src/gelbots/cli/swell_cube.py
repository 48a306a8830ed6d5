"""``gelbots swell-cube``: a free gel cube after a temperature jump, against the equilibrium.

Runs :mod:`gelbots.scenarios.free_swelling` (defaults: 8³ elements, 30 -> 15 °C, loops with
l = 4 in the loop-unfolding gel phi0 = 0.2, c0 v0 = 1e-3, n = 4, gamma0/b = 1, kappa = 1e3;
``--loops 0`` uses the thermo gel phi0 = 0.1, c0 v0 = 1e-3, n = 4) until rest and prints the
final stretch (mean V^1/3 and cube edge / size) against the homogeneous equilibrium root.

Run directory (``--out``): ``meta.json``, ``series.h5`` + ``series.xdmf`` (ParaView),
``checkpoints/``, ``stretch.png``, ``summary.json``. SIGINT/SIGTERM stop the run cleanly
after the current interval (a checkpoint is written; exit code 130/143); ``--resume``
continues it with the parameters recorded in ``meta.json``.

Also the run helpers shared by the 3D commands: :func:`run_with_progress` and
:func:`recorded_parameters`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from gelbots.cli import app
from gelbots.engine import StepFailure
from gelbots.errors import GelbotsInputError
from gelbots.io import META_FILE
from gelbots.runner import RunInterrupted, interrupt_on_signals
from gelbots.scenarios import free_swelling

DEFAULT_OUT = Path("gelbots-out/swell-cube")
FAILURE_EXIT_CODE = 1


class ProgressSink:
    """A rich progress line showing the simulated time; call it as a sink.

    Parameters
    ----------
    t_total : float
        Longest simulated time of the run (tau0), the bar's total.
    tau0_seconds : float
        Seconds per tau0 (the line also shows hours).
    rest_speed : float
        Rest criterion shown beside the current max node speed (Delta0/tau0).
    enabled : bool
        False draws nothing (``--quiet``).
    """

    def __init__(self, t_total: float, tau0_seconds: float, rest_speed: float, enabled: bool):
        self.tau0_seconds = tau0_seconds
        self.rest_speed = rest_speed
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[status]}"),
            TimeElapsedColumn(),
            console=Console(stderr=True),
            disable=not enabled,
        )
        self.task = self.progress.add_task("simulating", total=t_total, status="")

    def __enter__(self) -> ProgressSink:
        self.progress.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.progress.stop()

    def __call__(self, t: float, state, observables) -> None:
        hours = t * self.tau0_seconds / 3600.0
        status = (
            f"t = {t:.0f} τ0 ({hours:.2f} h), max|v| = {observables['max_speed']:.1e} "
            f"(rest < {self.rest_speed:.0e})"
        )
        self.progress.update(self.task, completed=t, status=status)


def run_with_progress(
    run: Callable[[list, Callable[[], bool]], dict[str, Any]],
    t_total: float,
    tau0_seconds: float,
    rest_speed: float,
    quiet: bool,
) -> dict[str, Any]:
    """Run a scenario with a progress line and clean SIGINT/SIGTERM handling.

    Parameters
    ----------
    run : callable
        ``run(sinks, stop) -> summary``, e.g. a scenario's ``run`` with its arguments bound.
    t_total, tau0_seconds, rest_speed : float
        For the progress line (:class:`ProgressSink`).
    quiet : bool
        No progress line.

    Returns
    -------
    dict
        The summary.

    Raises
    ------
    typer.Exit
        After one message line: on an interrupt (code 128 + signal: 130, 143) or a numerical
        failure (code 1); a checkpoint has been written in both cases.
    """
    with interrupt_on_signals() as stop:
        try:
            with ProgressSink(t_total, tau0_seconds, rest_speed, not quiet) as progress:
                return run([progress], stop)
        except RunInterrupted as interrupted:
            typer.echo(f"{interrupted}; continue with --resume", err=True)
            raise typer.Exit(interrupted.exit_code) from None
        except StepFailure as failure:
            typer.echo(f"numerical failure: {failure} (checkpoint written)", err=True)
            raise typer.Exit(FAILURE_EXIT_CODE) from None


def recorded_parameters(out: Path, scenario: str) -> dict[str, Any]:
    """The scenario parameters recorded in ``<out>/meta.json`` (for ``--resume``).

    Raises
    ------
    GelbotsInputError
        If ``out`` has no readable meta.json of ``scenario``.
    """
    path = out / META_FILE
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        raise GelbotsInputError(f"--resume: {path} is missing or unreadable") from None
    if meta.get("scenario") != scenario or not isinstance(meta.get("parameters"), dict):
        raise GelbotsInputError(f"--resume: {out} is not a {scenario} run directory")
    return meta["parameters"]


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


@app.command("swell-cube")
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
        float, typer.Option(help="Rest criterion: max node speed, Δ0/τ0.")
    ] = free_swelling.FreeSwellingSpec.rest_speed,
    out: Annotated[Path, typer.Option(help="Run directory.")] = DEFAULT_OUT,
    overwrite: Annotated[bool, typer.Option(help="Replace a previous run in --out.")] = False,
    resume: Annotated[
        bool, typer.Option(help="Continue the run in --out (parameters from its meta.json).")
    ] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Free gel cube after a temperature jump: final size against the equilibrium root."""
    if resume:
        spec = free_swelling.spec_from_mapping(recorded_parameters(out, free_swelling.SCENARIO))
    else:
        spec = free_swelling.FreeSwellingSpec(
            size=size,
            t0_c=t0,
            t1_c=t1,
            loops=loops,
            phi0=phi0,
            c0=c0,
            n=n,
            gamma_over_b=gamma,
            kappa=kappa,
            t_end=t_end,
            rest_speed=rest_speed,
        )
    summary = run_with_progress(
        lambda sinks, stop: free_swelling.run(
            spec, out, sinks=sinks, stop=stop, resume=resume, overwrite=overwrite
        ),
        spec.t_end,
        spec.tau0_seconds,
        spec.rest_speed,
        quiet,
    )
    _print_summary(summary, out)
