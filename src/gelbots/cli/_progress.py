"""Run helpers shared by the 3D scenario commands (``gelbots swell-cube``, ``gelbots pattern``):
a progress line, clean SIGINT/SIGTERM and failure handling, ``--resume`` from ``meta.json``,
and the run-directory options."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer

from gelbots.errors import GelbotsInputError

FAILURE_EXIT_CODE = 1

OutOption = Annotated[Path, typer.Option(help="Run directory.")]
OverwriteOption = Annotated[bool, typer.Option(help="Replace a previous run in --out.")]
ResumeOption = Annotated[
    bool, typer.Option(help="Continue the run in --out (parameters from its meta.json).")
]
QuietOption = Annotated[bool, typer.Option(help="No progress bar.")]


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
        from rich.console import Console
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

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
    from gelbots.engine import StepFailure
    from gelbots.run.signals import RunInterrupted, interrupt_on_signals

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
    from gelbots.io import META_FILE

    path = out / META_FILE
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        raise GelbotsInputError(f"--resume: {path} is missing or unreadable") from None
    if meta.get("scenario") != scenario or not isinstance(meta.get("parameters"), dict):
        raise GelbotsInputError(f"--resume: {out} is not a {scenario} run directory")
    return meta["parameters"]


def scenario_spec(scenario, out: Path, resume: bool, make: Callable[[], Any]):
    """The spec of a scenario command: recorded in ``<out>/meta.json`` with ``resume``
    (:func:`recorded_parameters`, ``scenario.spec_from_mapping``), else ``make()``."""
    if resume:
        return scenario.spec_from_mapping(recorded_parameters(out, scenario.SCENARIO))
    return make()


def run_scenario(
    scenario, spec, out: Path, t_total: float, resume: bool, overwrite: bool, quiet: bool
) -> dict[str, Any]:
    """``scenario.run(spec, out, ...)`` through :func:`run_with_progress` (bar total
    ``t_total`` tau0; the spec gives tau0 in seconds and the rest speed)."""
    return run_with_progress(
        lambda sinks, stop: scenario.run(
            spec, out, sinks=sinks, stop=stop, resume=resume, overwrite=overwrite
        ),
        t_total,
        spec.tau0_seconds,
        spec.rest_speed,
        quiet,
    )
