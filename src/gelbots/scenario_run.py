"""Run a validated scenario into a run directory; resume an interrupted one.

A scenario's protocol (:class:`gelbots.protocol.Protocol`) becomes a list of
:class:`gelbots.runner.Phase` s, run by :func:`gelbots.runner.run_in_directory` (series,
checkpoints on an absolute time grid, clean SIGINT/SIGTERM stops, bit-identical resume):

* a fixed-duration step is one phase;
* an until-rest step is two: a fixed "settle" phase of ``max(ramp, numerics.settle_time)``
  (the cached velocities at the switch still belong to the old temperatures, see
  :mod:`gelbots.driver`), then a phase that ends at rest or at the step's cap;
* every phase's world carries the two-row schedule of :func:`gelbots.driver.step_schedule`.
  A ramp needs the step's start time in advance, so a ramped step may not follow an
  until-rest step (a jump does not: its schedule holds the targets from any earlier time).

Run directory (:func:`run_scenario`): ``meta.json`` (provenance and the resolved
configuration, the source of truth for ``--resume``), ``config.resolved.toml``, ``run.log``,
``series.h5`` + ``series.xdmf``, ``checkpoints/``, ``summary.json`` (written last: its presence
marks a complete run) and the scenario kind's figures (:mod:`gelbots.scenarios.registry`).

Units: time in τ0, lengths in Δ0, temperatures in °C.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from pathlib import Path

from gelbots import config, engine, runner
from gelbots.driver import step_schedule
from gelbots.errors import GelbotsInputError
from gelbots.io import create_run_dir, write_json
from gelbots.io.atomic import atomic_write_text
from gelbots.io.run_dir import META_FILE
from gelbots.scenarios import registry

RESOLVED_FILE = "config.resolved.toml"
SUMMARY_FILE = "summary.json"
LOG_FILE = "run.log"
LOGGER = "gelbots.run"


@dataclass(frozen=True)
class ProtocolPhases:
    """The phases of a protocol and the protocol step each one belongs to.

    Attributes
    ----------
    phases : tuple of runner.Phase
    step_of_phase : tuple of int
        Index (in :meth:`Protocol.step_plans`) of the step of every phase.
    plans : tuple of StepPlan
        The protocol steps.
    """

    phases: tuple
    step_of_phase: tuple[int, ...]
    plans: tuple

    @property
    def total_time(self) -> float:
        """Longest possible run time (sum of step durations and caps), τ0."""
        return float(sum(plan.max_duration for plan in self.plans))

    def step_intervals(self, records: Sequence[runner.PhaseRecord]) -> list[tuple]:
        """Steps as run, ``(t_start, t_end, name, temperatures, cycle)`` (analysis format)."""
        spans: dict[int, list[float]] = {}
        for record, step in zip(records, self.step_of_phase, strict=False):
            span = spans.setdefault(step, [record.t_start, record.t_end])
            span[1] = record.t_end
        out = []
        for step, (t0, t1) in spans.items():
            plan = self.plans[step]
            temperatures = dict(zip(plan.regions, plan.temperatures, strict=True))
            out.append((t0, t1, plan.name, temperatures, plan.cycle))
        return out


def protocol_phases(world, protocol, observe_every: float, settle_time: float) -> ProtocolPhases:
    """Turn a protocol into runner phases (see the module docstring).

    Parameters
    ----------
    world : World
        The scenario's world (its regions are the protocol's).
    protocol : Protocol
    observe_every : float
        Observation (series frame) interval, τ0.
    settle_time : float
        Minimum time before a rest check, τ0.

    Returns
    -------
    ProtocolPhases

    Raises
    ------
    GelbotsInputError
        On a ramped step after an until-rest step.
    """
    plans = tuple(protocol.step_plans())
    phases, owners = [], []
    start: float | None = 0.0
    for index, plan in enumerate(plans):
        if start is None and plan.ramp > 0:
            raise GelbotsInputError(
                f"protocol step {plan.name!r}: a ramp cannot follow an until_rest step (its "
                "start time is not known in advance); use ramp = 0 or a fixed duration before it"
            )
        stepped = world.with_schedule(step_schedule(plan, 0.0 if start is None else start))
        settle = min(max(plan.ramp, settle_time), plan.max_duration) if plan.until_rest else 0.0
        if not plan.until_rest:
            parts = [(plan.name, plan.max_duration, None)]
        else:
            parts = [(f"{plan.name} (settle)", settle, None)]
            if plan.max_duration > settle:
                parts.append((plan.name, plan.max_duration - settle, plan.speed_tol))
        for name, duration, rest in parts:
            phases.append(runner.Phase(name, stepped, duration, observe_every, rest))
            owners.append(index)
        start = start + plan.max_duration if start is not None and not plan.until_rest else None
    return ProtocolPhases(tuple(phases), tuple(owners), plans)


# ---------------------------------------------------------------------------------------------
# Running


class LogSink:
    """Sink that logs every observation (time, steps, dt, largest speed) to ``run.log``."""

    def __init__(self, logger: logging.Logger) -> None:
        self.logger = logger

    def __call__(self, t, state, observables) -> None:
        self.logger.info(
            "t = %.6g tau0, steps %d (%d rejected), dt %.4g, max speed %.3g",
            t,
            int(state.steps),
            int(state.rejections),
            float(state.dt),
            float(observables["max_speed"]),
        )


def _logger(run_dir: Path) -> tuple[logging.Logger, logging.Handler]:
    logger = logging.getLogger(f"{LOGGER}.{run_dir.resolve()}")
    logger.setLevel(logging.INFO)
    logger.propagate = False
    handler = logging.FileHandler(run_dir / LOG_FILE, delay=True, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    return logger, handler


@dataclass(frozen=True)
class ScenarioRun:
    """Result of :func:`run_scenario` / :func:`resume_scenario`.

    Attributes
    ----------
    run_dir : pathlib.Path
    summary : dict
        The summary.json content.
    outcome : runner.RunOutcome
    """

    run_dir: Path
    summary: dict
    outcome: runner.RunOutcome


def _execute_program(cfg, run_dir: Path, resume: bool, sinks, stop, on_start):
    """Program (:class:`gelbots.runner.ChunkRequest`) of a new or resumed run; returns a
    :class:`ScenarioRun`."""
    built = registry.build(cfg)
    plan = protocol_phases(
        built.world, built.protocol, cfg.outputs.series_every, cfg.numerics.settle_time
    )
    if on_start is not None:
        on_start(plan, built)
    logger, handler = _logger(run_dir)
    try:
        outcome = yield from runner.directory_program(
            run_dir,
            cfg.scenario.kind,
            registry.config_dict(cfg),
            plan.phases,
            built.state,
            built.numerics,
            sinks=(LogSink(logger), *sinks),
            stop=stop,
            resume=resume,
            checkpoint_every=cfg.outputs.checkpoint_every,
            keep=cfg.outputs.keep_checkpoints,
            tau0_seconds=cfg.outputs.seconds_per_tau0,
        )
        data = registry.run_data(plan, outcome)
        summary = registry.summarize(cfg, built, data, outcome)
        if cfg.outputs.figures:
            registry.write_figures(cfg, built, data, summary)
        write_json(run_dir / SUMMARY_FILE, summary)
        logger.info("complete: %s = %r", summary["headline_metric"], summary["headline"])
        return ScenarioRun(run_dir, summary, outcome)
    except (runner.RunInterrupted, engine.StepFailure) as stopped:
        logger.error("%s", stopped)
        raise
    finally:
        atomic_write_text(run_dir / RESOLVED_FILE, config.to_toml(registry.config_dict(cfg)))
        logger.removeHandler(handler)
        handler.close()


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
        Stop flag (:func:`gelbots.runner.interrupt_on_signals`).
    on_start : callable, optional
        ``on_start(plan, built)`` once the world is built (e.g. to size a progress bar).

    Returns
    -------
    ScenarioRun

    Raises
    ------
    GelbotsInputError
        On an unusable run directory or a scenario the builders reject.
    gelbots.runner.RunInterrupted
        On a stop request (checkpoint and outputs written).
    gelbots.engine.StepFailure
        On a numerical failure (checkpoint of the last good state written).
    """
    return runner.drive(scenario_program(cfg, run_dir, overwrite, sinks, stop, on_start))


def scenario_program(
    cfg: registry.ScenarioConfig,
    run_dir: str | Path,
    overwrite: bool = False,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    on_start: Callable | None = None,
) -> Generator[runner.ChunkRequest, engine.State, ScenarioRun]:
    """:func:`run_scenario` as a program (:class:`gelbots.runner.ChunkRequest`), e.g. for
    :func:`gelbots.lockstep.drive_together`; same arguments, result and exceptions."""
    run_dir = create_run_dir(run_dir, overwrite=overwrite)
    return (yield from _execute_program(cfg, run_dir, False, sinks, stop, on_start))


def load_run_config(run_dir: str | Path) -> registry.ScenarioConfig:
    """The resolved configuration of a run directory (from its ``meta.json``)."""
    import json

    meta = Path(run_dir) / META_FILE
    if not meta.is_file():
        raise GelbotsInputError(f"{run_dir} is not a run directory (no {META_FILE})")
    parameters = json.loads(meta.read_text(encoding="utf-8")).get("parameters")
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
    return runner.drive(program)


def is_complete(run_dir: str | Path) -> bool:
    """Whether a run directory holds a complete run (a readable summary.json, status complete)."""
    import json

    path = Path(run_dir) / SUMMARY_FILE
    try:
        return json.loads(path.read_text(encoding="utf-8")).get("status") == "complete"
    except (OSError, ValueError):
        return False


__all__ = [
    "LOG_FILE",
    "RESOLVED_FILE",
    "SUMMARY_FILE",
    "ProtocolPhases",
    "ScenarioRun",
    "is_complete",
    "load_run_config",
    "protocol_phases",
    "resume_scenario",
    "run_scenario",
    "scenario_program",
]
