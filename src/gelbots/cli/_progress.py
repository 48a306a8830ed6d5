"""Run helpers of the commands that run simulations (``gelbots run``, ``walk``, ``swell-cube``,
``pattern``): where progress goes (:func:`progress_output`: a bar on a terminal, log lines
otherwise), clean SIGINT/SIGTERM and failure handling (:func:`guarded_run`; Ctrl-C of a
sweep or a design study: :func:`kept_on_interrupt`), ``--resume``
from ``meta.json``, the errors of a command's spec model in the words of its options
(:func:`in_option_words`), and the run-directory options."""

from __future__ import annotations

import contextlib
import json
import logging
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any

import typer

from gelbots.errors import GelbotsInputError

FAILURE_EXIT_CODE = 1
#: Exit code of a command stopped by Ctrl-C (128 + SIGINT).
INTERRUPT_EXIT_CODE = 130

OutOption = Annotated[Path, typer.Option(help="Run directory.")]
OverwriteOption = Annotated[bool, typer.Option(help="Replace a previous run in --out.")]
ResumeOption = Annotated[
    bool, typer.Option(help="Continue the run in --out (parameters from its meta.json).")
]
QuietOption = Annotated[bool, typer.Option(help="No progress bar or progress lines.")]


@contextlib.contextmanager
def progress_output(quiet: bool, bar: bool = True) -> Iterator[bool]:
    """Where the progress of the runs in the block goes.

    On a terminal the command draws a progress bar; otherwise (a file, a pipe: CI, nohup),
    or when it has no bar, the runs' progress lines (:mod:`gelbots.run.progress`: time
    reached, fraction done, ETA, every few seconds) are printed on stderr for the duration
    of the block.

    Parameters
    ----------
    quiet : bool
        Neither bar nor lines.
    bar : bool
        Whether the command can draw a bar (``gelbots sweep`` cannot: lines only).

    Yields
    ------
    bool
        Whether to draw a bar.
    """
    from gelbots.run.progress import PROGRESS_LOGGER

    bar = bar and not quiet and sys.stderr.isatty()
    if quiet or bar:
        yield bar
        return
    logger = logging.getLogger(PROGRESS_LOGGER)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        yield False
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


@contextlib.contextmanager
def kept_on_interrupt(finished: str, out: Path, command: str) -> Iterator[None]:
    """Ctrl-C in the block ends a command of many runs (``gelbots sweep``, ``design``) in
    one line on stderr and exit code :data:`INTERRUPT_EXIT_CODE`.

    Parameters
    ----------
    finished : str
        What the finished runs are ("points", "evaluations").
    out : pathlib.Path
        Where they are kept.
    command : str
        The command that continues, e.g. "gelbots sweep".
    """
    try:
        yield
    except KeyboardInterrupt:
        typer.echo(
            f"stopped: interrupted; the finished {finished} are kept in {out}: the same "
            f"{command} command continues where it stopped",
            err=True,
        )
        raise typer.Exit(INTERRUPT_EXIT_CODE) from None


@contextlib.contextmanager
def guarded_run(resume_hint: str) -> Iterator[Callable[[], bool]]:
    """SIGINT/SIGTERM stop the runs of the block cleanly; stops and failures end in one line.

    Parameters
    ----------
    resume_hint : str
        The command that continues the run, e.g. ``gelbots walk --resume --out DIR``.

    Yields
    ------
    callable
        The stop flag to pass to the runs (:func:`gelbots.run.signals.interrupt_on_signals`).

    Raises
    ------
    typer.Exit
        After one line on stderr: on an interrupt (code 128 + signal: 130, 143; the line
        names the checkpoint kept and ``resume_hint``) or a numerical failure (code 1; a
        checkpoint of the last good state has been written).
    """
    from gelbots.engine import StepFailure
    from gelbots.run.signals import RunInterrupted, interrupt_on_signals

    with interrupt_on_signals() as stop:
        try:
            yield stop
        except RunInterrupted as interrupted:
            typer.echo(f"stopped: {interrupted}; continue with {resume_hint}", err=True)
            raise typer.Exit(interrupted.exit_code) from None
        except StepFailure as failure:
            typer.echo(f"simulation failed: {failure} (checkpoint written)", err=True)
            raise typer.Exit(FAILURE_EXIT_CODE) from None


class ProgressSink:
    """A rich progress bar over the simulated time (t, hours, max node speed, elapsed, ETA);
    a context manager and a sink.

    Parameters
    ----------
    t_total : float
        Longest simulated time of the run (tau0), the bar's total.
    enabled : bool
        False draws nothing (``--quiet``, or output that is not a terminal).
    start : float
        Simulated time the run starts from (later than 0 on a resume), tau0.
    tau0_seconds : float, optional
        Seconds per tau0 (the line then also shows hours).
    rest_speed : float, optional
        Rest criterion shown beside the current max node speed (Delta0/tau0).
    """

    def __init__(
        self,
        t_total: float,
        enabled: bool,
        start: float = 0.0,
        tau0_seconds: float | None = None,
        rest_speed: float | None = None,
    ):
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.tau0_seconds = tau0_seconds
        self.rest_speed = rest_speed
        self.progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[status]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            disable=not enabled,
        )
        self.task = self.progress.add_task("simulating", total=t_total, completed=start, status="")

    def __enter__(self) -> ProgressSink:
        self.progress.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.progress.stop()

    def __call__(self, t: float, state, observables) -> None:
        status = f"t = {t:.0f} τ0"
        if self.tau0_seconds is not None:
            status += f" ({t * self.tau0_seconds / 3600.0:.2f} h)"
        status += f", max|v| = {observables['max_speed']:.1e}"
        if self.rest_speed is not None:
            status += f" (rest < {self.rest_speed:.0e})"
        self.progress.update(self.task, completed=t, status=status)


def run_with_progress(
    run: Callable[[list, Callable[[], bool]], dict[str, Any]],
    t_total: float,
    tau0_seconds: float,
    rest_speed: float,
    quiet: bool,
    resume_hint: str,
) -> dict[str, Any]:
    """Run a scenario with its progress shown (:func:`progress_output`) inside
    :func:`guarded_run`.

    Parameters
    ----------
    run : callable
        ``run(sinks, stop) -> summary``, e.g. a scenario's ``run`` with its arguments bound.
    t_total, tau0_seconds, rest_speed : float
        For the progress bar (:class:`ProgressSink`).
    quiet : bool
        No progress.
    resume_hint : str
        The command that continues an interrupted run.

    Returns
    -------
    dict
        The summary.
    """
    with progress_output(quiet) as bar, guarded_run(resume_hint) as stop:
        with ProgressSink(t_total, bar, 0.0, tau0_seconds, rest_speed) as progress:
            return run([progress], stop)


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


def in_option_words(
    error: GelbotsInputError,
    fields: Iterable[str],
    renames: Mapping[str, str] = MappingProxyType({}),
) -> GelbotsInputError:
    """The error of a spec model with its fields named by the options that set them.

    Every field name of ``fields`` that the message uses as a name (followed by ``:`` or
    `` =``, as in ``"size: Input should be ..."`` or ``"middle_size = [12, 8, 4] must ..."``)
    becomes ``renames[field]``, else ``--field-name``.
    """
    names = "|".join(sorted(map(re.escape, fields), key=len, reverse=True))
    if not names:
        return error
    message = re.sub(
        rf"\b({names})\b(?=:| =)",
        lambda m: renames.get(m[1], "--" + m[1].replace("_", "-")),
        str(error),
    )
    return GelbotsInputError(message)


def scenario_spec(
    scenario,
    out: Path,
    resume: bool,
    spec_class,
    values: Mapping[str, Any],
    renames: Mapping[str, str] = MappingProxyType({}),
):
    """The spec of a scenario command: recorded in ``<out>/meta.json`` with ``resume``
    (:func:`recorded_parameters`, ``scenario.spec_from_mapping``), else
    ``spec_class(**values)``, whose errors name the options (:func:`in_option_words` with
    ``renames``)."""
    if resume:
        return scenario.spec_from_mapping(recorded_parameters(out, scenario.SCENARIO))
    try:
        return spec_class(**values)
    except GelbotsInputError as error:
        raise in_option_words(error, spec_class.model_fields, renames) from None


def run_scenario(
    command: str,
    scenario,
    spec,
    out: Path,
    t_total: float,
    resume: bool,
    overwrite: bool,
    quiet: bool,
) -> dict[str, Any]:
    """``scenario.run(spec, out, ...)`` of ``gelbots <command>`` through
    :func:`run_with_progress` (bar total ``t_total`` tau0; the spec gives tau0 in seconds
    and the rest speed)."""
    return run_with_progress(
        lambda sinks, stop: scenario.run(
            spec, out, sinks=sinks, stop=stop, resume=resume, overwrite=overwrite
        ),
        t_total,
        spec.tau0_seconds,
        spec.rest_speed,
        quiet,
        f"gelbots {command} --resume --out {out}",
    )
