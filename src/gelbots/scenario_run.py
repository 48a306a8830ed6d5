"""Run a validated scenario into a run directory; resume an interrupted one.

A scenario's protocol (:class:`gelbots.protocol.Protocol`) becomes one phase per step
(:func:`gelbots.run.loop.protocol_phases`), run by the run-directory program
(:func:`gelbots.run.directory.directory_program`: series, checkpoints on an absolute time grid,
clean SIGINT/SIGTERM stops, bit-identical resume).

Run directory (:func:`run_scenario`): ``meta.json`` (provenance and the resolved
configuration, the source of truth for ``--resume``), ``config.resolved.toml``, ``run.log``,
``series.h5`` + ``series.xdmf``, ``checkpoints/``, ``summary.json`` (written last: its presence
marks a finished run; its ``status`` says whether every until-rest step came to rest) and the scenario kind's figures (:mod:`gelbots.scenarios.registry`).

Units: time in τ0, lengths in Δ0, temperatures in °C.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from pathlib import Path

from gelbots import config, engine
from gelbots.errors import GelbotsInputError
from gelbots.io import create_run_dir, write_json
from gelbots.io.atomic import atomic_write_text
from gelbots.io.run_dir import META_FILE
from gelbots.run.directory import RunOutcome, directory_program
from gelbots.run.loop import ChunkRequest, drive, protocol_phases
from gelbots.run.signals import RunInterrupted
from gelbots.run.sinks import LogSink, StabilitySink, run_log
from gelbots.scenarios import registry

RESOLVED_FILE = "config.resolved.toml"
SUMMARY_FILE = "summary.json"


# ---------------------------------------------------------------------------------------------
# Running


@dataclass(frozen=True)
class ScenarioRun:
    """Result of :func:`run_scenario` / :func:`resume_scenario`.

    Attributes
    ----------
    run_dir : pathlib.Path
    summary : dict
        The summary.json content.
    outcome : RunOutcome
    """

    run_dir: Path
    summary: dict
    outcome: RunOutcome


def prepare(cfg: registry.ScenarioConfig):
    """Build a validated scenario up to its first step: every check a run makes before it
    steps (``gelbots validate`` runs exactly these).

    Returns
    -------
    built : gelbots.scenarios.base.Built
        The world, its evaluated initial state (the guards of the initial configuration:
        overlapping or inverted elements, a bot that does not fit between its plates),
        protocol and numerics.
    plan : gelbots.run.loop.ProtocolPhases
        The phases of the protocol.

    Raises
    ------
    GelbotsInputError
        On a scenario the builders reject (e.g. overlapping blocks).
    gelbots.engine.StepFailure
        On an initial configuration that violates a guard.
    """
    built = registry.build(cfg)
    plan = protocol_phases(
        built.world,
        built.protocol,
        cfg.outputs.series_every,
        cfg.numerics.settle_time,
        cfg.numerics.rest_check_every,
    )
    return built, plan


def _execute_program(cfg, run_dir: Path, resume: bool, sinks, stop, on_start):
    """Program (:class:`gelbots.run.loop.ChunkRequest`) of a new or resumed run; returns a
    :class:`ScenarioRun`."""
    built, plan = prepare(cfg)
    if on_start is not None:
        on_start(plan, built)
    stability = StabilitySink(built.numerics)
    with run_log(run_dir) as logger:
        try:
            outcome = yield from directory_program(
                run_dir,
                cfg.scenario.kind,
                registry.config_dict(cfg),
                plan.phases,
                built.state,
                built.numerics,
                sinks=(LogSink(logger), stability, *sinks),
                stop=stop,
                resume=resume,
                checkpoint_every=cfg.outputs.checkpoint_every,
                keep=cfg.outputs.keep_checkpoints,
                tau0_seconds=cfg.outputs.seconds_per_tau0,
                compression=cfg.outputs.series_compression(),
            )
            data = registry.run_data(outcome)
            summary = registry.summarize(cfg, built, data, outcome)
            summary["stability"] = stability.summary()
            if stability.warning() is not None:
                logger.warning("%s", stability.warning())
            if cfg.outputs.figures:
                registry.write_figures(cfg, built, data, summary)
            write_json(run_dir / SUMMARY_FILE, summary)
            logger.info("complete: %s = %r", summary["headline_metric"], summary["headline"])
            return ScenarioRun(run_dir, summary, outcome)
        except (RunInterrupted, engine.StepFailure) as stopped:
            logger.error("%s", stopped)
            raise
        finally:
            atomic_write_text(run_dir / RESOLVED_FILE, config.to_toml(registry.config_dict(cfg)))


def run_scenario(
    cfg: registry.ScenarioConfig,
    run_dir: str | Path,
    overwrite: bool = False,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    on_start: Callable | None = None,
) -> ScenarioRun:
    """Run a scenario into a new run directory.

    Parameters
    ----------
    cfg : ScenarioConfig
        Validated (:func:`gelbots.scenarios.registry.load_scenario`).
    run_dir : path-like
        The run directory; an existing non-empty one is refused unless ``overwrite`` (and
        it is a previous run directory).
    overwrite : bool
        Replace a previous run.
    sinks : sequence of callables
        Extra ``sink(t, state, observables)`` (e.g. a progress bar).
    stop : callable, optional
        Stop flag (:func:`gelbots.run.signals.interrupt_on_signals`).
    on_start : callable, optional
        ``on_start(plan, built)`` once the world is built (e.g. to size a progress bar).

    Returns
    -------
    ScenarioRun

    Raises
    ------
    GelbotsInputError
        On an unusable run directory or a scenario the builders reject.
    gelbots.run.signals.RunInterrupted
        On a stop request (checkpoint and outputs written).
    gelbots.engine.StepFailure
        On a numerical failure (checkpoint of the last good state written).
    """
    return drive(scenario_program(cfg, run_dir, overwrite, sinks, stop, on_start))


def scenario_program(
    cfg: registry.ScenarioConfig,
    run_dir: str | Path,
    overwrite: bool = False,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    on_start: Callable | None = None,
) -> Generator[ChunkRequest, engine.State, ScenarioRun]:
    """:func:`run_scenario` as a program (:class:`gelbots.run.loop.ChunkRequest`), e.g. for
    :func:`gelbots.run.lockstep.drive_together`; same arguments, result and exceptions."""
    run_dir = create_run_dir(run_dir, overwrite=overwrite)
    return (yield from _execute_program(cfg, run_dir, False, sinks, stop, on_start))


def load_run_config(run_dir: str | Path) -> registry.ScenarioConfig:
    """The resolved configuration of a run directory (from its ``meta.json``)."""
    import json

    meta = Path(run_dir) / META_FILE
    if not meta.is_file():
        raise GelbotsInputError(f"{run_dir} is not a run directory (no {META_FILE})")
    try:
        recorded = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise GelbotsInputError(f"{meta} is unreadable ({error}); cannot resume") from None
    parameters = recorded.get("parameters") if isinstance(recorded, dict) else None
    if not isinstance(parameters, dict):
        raise GelbotsInputError(f"{meta} holds no scenario configuration")
    return registry.validate_data(parameters, str(meta))


def resume_scenario(
    run_dir: str | Path,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    on_start: Callable | None = None,
) -> ScenarioRun:
    """Continue a run from the newest checkpoint of its directory (see :func:`run_scenario`).

    The result equals an uninterrupted run bit for bit on the same machine, also after a
    ``kill -9`` (the newest periodic checkpoint is used; later series frames are dropped).
    """
    run_dir = Path(run_dir)
    program = _execute_program(load_run_config(run_dir), run_dir, True, sinks, stop, on_start)
    return drive(program)


def is_finished(run_dir: str | Path) -> bool:
    """Whether a run directory holds a finished run (a readable summary.json whose status is
    "complete" or "not converged": :data:`gelbots.scenarios.registry.FINISHED`)."""
    import json

    path = Path(run_dir) / SUMMARY_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("status") in registry.FINISHED
    except (OSError, ValueError):
        return False


__all__ = [
    "RESOLVED_FILE",
    "SUMMARY_FILE",
    "ScenarioRun",
    "is_finished",
    "load_run_config",
    "prepare",
    "resume_scenario",
    "run_scenario",
    "scenario_program",
]
