"""``gelbots run``, ``gelbots validate``, ``gelbots show``: scenario files from the command line."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Annotated

import typer

from gelbots.cli import app
from gelbots.cli._progress import ProgressSink, guarded_run, progress_output
from gelbots.errors import GelbotsInputError

DEFAULT_OUT = Path("gelbots-out")

SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override a key: --set numerics.dt=0.2 (value as a TOML literal; repeatable).",
    ),
]


def load_scenario_file(file: Path, overrides):
    """:func:`gelbots.scenarios.registry.load_scenario`; a sweep file or a design spec given
    instead of a scenario is named as such, with the command that runs it."""
    from gelbots import config
    from gelbots.scenarios import registry

    try:
        return registry.load_scenario(file, overrides)
    except GelbotsInputError:
        data = config.read_toml(file)
        if "base" in data and ("grid" in data or "points" in data):
            raise GelbotsInputError(
                f"{file} is a sweep file (a base scenario with [grid] or [[points]]), not a "
                f"scenario file: run it with gelbots sweep {file}, or give its base scenario "
                f"({data['base'] if isinstance(data['base'], str) else 'the [base] table'})"
            ) from None
        if "base" in data and "variables" in data:
            raise GelbotsInputError(
                f"{file} is a design spec (a base scenario with [variables]), not a scenario "
                f"file: run it with gelbots design {file}"
            ) from None
        raise


def describe(cfg) -> str:
    """One-line summary of a scenario: kind, gels, regions, protocol steps."""
    from gelbots.config import WalkingProtocol

    protocol = cfg.protocol
    if isinstance(protocol, WalkingProtocol):
        steps = f"walking gait, {protocol.cycles} cycle(s)"
    else:
        steps = f"{len(protocol.steps)} step(s), cycle of {len(protocol.cycle)} x {protocol.repeat}"
    gels = cfg.scenario.describe_gels(cfg)
    regions = ", ".join(cfg.region_names())
    plates = "plates" if cfg.plates is not None else "no plates"
    boundaries = f", {len(cfg.boundaries)} boundary condition(s)" if cfg.boundaries else ""
    return (
        f"{cfg.title!r}: {cfg.scenario.kind}, {gels}, regions {regions}, {plates}{boundaries}, "
        f"{steps}"
    )


def execute(start, quiet: bool, resume_hint: str):
    """Run ``start(sinks, stop, on_start)`` with its progress shown and signals handled.

    ``on_start`` adds a progress bar to ``sinks`` once the world is built (the bar needs the
    protocol's total time), before the run reads the list; without a terminal the run's
    progress lines go to stderr instead (:func:`gelbots.cli._progress.progress_output`).
    Interrupts and numerical failures print one line on stderr and exit non-zero
    (:func:`gelbots.cli._progress.guarded_run`).
    """
    with contextlib.ExitStack() as stack:
        bar = stack.enter_context(progress_output(quiet))
        stop = stack.enter_context(guarded_run(resume_hint))
        sinks: list = []

        def on_start(plan, built) -> None:
            if bar:
                progress = ProgressSink(plan.total_time, True, start=float(built.state.t))
                sinks.append(stack.enter_context(progress))

        return start(sinks, stop, on_start)


@app.command(short_help="Run a scenario file into a run directory (or --resume one).")
def run(
    file: Annotated[Path | None, typer.Argument(help="Scenario TOML file.")] = None,
    set_: SetOption = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Run directory (default gelbots-out/<stem>).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="Replace a previous run in the directory.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
    resume: Annotated[
        Path | None, typer.Option("--resume", help="Continue the run in this directory.")
    ] = None,
) -> None:
    """Run a scenario file into a run directory (or continue one with --resume DIR).

    The directory gets meta.json, config.resolved.toml, run.log, series.h5 + series.xdmf
    (open the .xdmf in ParaView), checkpoints/, summary.json and figures. SIGINT/SIGTERM stop
    the run cleanly within about a second with a checkpoint; --resume continues it.
    """
    from gelbots import scenario_run
    from gelbots.scenarios import registry

    if resume is not None:
        if file is not None or set_:
            raise GelbotsInputError("--resume DIR takes no scenario file and no --set")
        result = execute(
            lambda sinks, stop, on_start: scenario_run.resume_scenario(
                resume, sinks, stop, on_start
            ),
            quiet,
            f"gelbots run --resume {resume}",
        )
    else:
        if file is None:
            raise GelbotsInputError("give a scenario file (gelbots run FILE.toml) or --resume DIR")
        cfg = load_scenario_file(file, set_ or ())
        run_dir = out if out is not None else DEFAULT_OUT / file.stem
        result = execute(
            lambda sinks, stop, on_start: scenario_run.run_scenario(
                cfg, run_dir, overwrite, sinks, stop, on_start
            ),
            quiet,
            f"gelbots run --resume {run_dir}",
        )
    summary = result.summary
    warning = summary.get("stability", {}).get("warning")
    if warning is not None:
        typer.echo(f"warning: {warning}", err=True)
    for warning in summary["warnings"]:
        typer.echo(f"warning: {warning}", err=True)
    status = "" if summary["status"] == registry.COMPLETE else f" ({summary['status']})"
    value = summary["headline"]
    shown = "none (this run does not measure it)" if value is None else f"{value:.6g}"
    typer.echo(f"{result.run_dir}: {summary['headline_metric']} = {shown}{status}")


@app.command(short_help="Check a scenario file.")
def validate(
    file: Annotated[Path, typer.Argument(help="Scenario TOML file.")],
    set_: SetOption = None,
) -> None:
    """Check a scenario file: prints "ok: <summary>", or one error line and exits 2.

    Runs every check that ``gelbots run`` makes before its first step: the file's
    validation (keys, values, memory estimate), the world's construction (overlapping
    blocks, ...) and the guards of the initial configuration (e.g. a bot that does not fit
    between its plates)."""
    from gelbots import engine, scenario_run

    cfg = load_scenario_file(file, set_ or ())
    try:
        scenario_run.prepare(cfg)
    except (GelbotsInputError, engine.StepFailure) as error:
        raise GelbotsInputError(f"{file}: {error}") from None
    typer.echo(f"ok: {describe(cfg)}")


@app.command(short_help="Print a scenario file with every default filled in.")
def show(
    file: Annotated[Path, typer.Argument(help="Scenario TOML file.")],
    set_: SetOption = None,
    json_: Annotated[bool, typer.Option("--json", help="JSON instead of TOML.")] = False,
) -> None:
    """Print the resolved configuration with every default filled in (TOML or --json)."""
    from gelbots import config
    from gelbots.scenarios import registry

    data = registry.config_dict(load_scenario_file(file, set_ or ()))
    typer.echo(json.dumps(data, indent=2) if json_ else config.to_toml(data), nl=False)
