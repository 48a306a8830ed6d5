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
marks a complete run) and figures (``walk.png`` for a gel bot, ``stretch.png`` otherwise).

Units: time in τ0, lengths in Δ0, temperatures in °C.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gelbots import analysis, config, engine, runner
from gelbots.driver import step_schedule
from gelbots.errors import GelbotsInputError
from gelbots.io import create_run_dir, read_frame, read_times, write_json
from gelbots.io.atomic import atomic_write_text
from gelbots.io.run_dir import META_FILE

RESOLVED_FILE = "config.resolved.toml"
SUMMARY_FILE = "summary.json"
LOG_FILE = "run.log"
LOGGER = "gelbots.run"

#: Headline metric of each scenario kind (a key of summary.json).
HEADLINE = {
    "custom": "mean_stretch",
    "free_swelling": "lam_final",
    "pattern": "stretch_ratio_loops_plain",
    "gelbot": "stride_mean",
}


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
# Summaries


def _frames(series_path: Path) -> tuple[np.ndarray, list]:
    times, _ = read_times(series_path)
    return times, [read_frame(series_path, k).gels for k in range(len(times))]


def _mean_stretch(volume, mask) -> float:
    return float(np.mean(np.cbrt(np.asarray(volume)[np.asarray(mask)])))


def _region_stretch(world, gel_frames) -> dict[str, float]:
    """Mean V^(1/3) of every world region in one frame."""
    out = {}
    for name_index, name in enumerate(world.region_names):
        values = [
            np.cbrt(frame.element_fields["volume"][frame.mask & (np.asarray(index) == name_index)])
            for frame, index in zip(gel_frames, world.region_index, strict=True)
        ]
        out[name] = float(np.mean(np.concatenate(values)))
    return out


def _stretch_curves(world, frames) -> dict[str, np.ndarray]:
    curves = {name: [] for name in world.region_names}
    for gel_frames in frames:
        for name, value in _region_stretch(world, gel_frames).items():
            curves[name].append(value)
    return {name: np.asarray(v) for name, v in curves.items()}


def _gelbot_summary(cfg, built, times, frames, steps) -> dict[str, Any]:
    positions = np.nan_to_num(np.stack([f[0].positions for f in frames]))
    metrics = analysis.walk_metrics(
        times,
        positions,
        built.gelbot.layout,
        steps,
        seconds_per_tau0=cfg.outputs.seconds_per_tau0,
        microns_per_unit=cfg.outputs.microns_per_unit,
    )
    return {"gelbot": built.gelbot.to_dict(), **metrics.to_dict()}


def _free_swelling_summary(cfg, built, times, frames, steps) -> dict[str, Any]:
    from gelbots.scenarios.free_swelling import reachable_equilibrium

    gel = built.world.gels[0]
    temperature = steps[-1][3][cfg.region_names()[0]]
    first, last = frames[0][0], frames[-1][0]
    lam_start = _mean_stretch(first.element_fields["volume"], first.mask)
    lam_final = _mean_stretch(last.element_fields["volume"], last.mask)
    target = reachable_equilibrium(gel.materials[0], temperature, lam_start)
    return {
        "temperature_final": temperature,
        "lam_initial": lam_start,
        "lam_final": lam_final,
        "lam_equilibrium": target,
        "relative_difference": lam_final / target - 1.0,
    }


def _pattern_summary(cfg, built, times, frames, steps) -> dict[str, Any]:
    gel = built.world.gels[0]
    final = _region_stretch(built.world, frames[-1])
    loops = {name: m.has_loops for name, m in zip(gel.region_names, gel.materials, strict=True)}
    mean_loops = np.mean([v for k, v in final.items() if loops[k]])
    mean_plain = np.mean([v for k, v in final.items() if not loops[k]])
    return {
        "section_stretch": final,
        "section_has_loops": loops,
        "stretch_loops": float(mean_loops),
        "stretch_plain": float(mean_plain),
        "stretch_ratio_loops_plain": float(mean_loops / mean_plain),
    }


_SUMMARIES: dict[str, Callable] = {
    "gelbot": _gelbot_summary,
    "free_swelling": _free_swelling_summary,
    "pattern": _pattern_summary,
}


def summarize(cfg, built, plan: ProtocolPhases, outcome: runner.RunOutcome) -> dict[str, Any]:
    """The summary.json content: run statistics, per-region stretch, scenario metrics."""
    times, frames = _frames(outcome.series_path)
    steps = plan.step_intervals(outcome.records)
    final = _region_stretch(built.world, frames[-1])
    state = outcome.state
    summary = {
        "title": cfg.title,
        "scenario": cfg.scenario.kind,
        "status": "complete",
        "t_final": float(state.t),
        "accepted_steps": int(state.steps),
        "rejected_steps": int(state.rejections),
        "n_frames": len(times),
        "region_stretch": final,
        "mean_stretch": float(np.mean(list(final.values()))),
        "steps": [
            {"name": s[2], "cycle": s[4], "t_start": s[0], "t_end": s[1], "temperatures": s[3]}
            for s in steps
        ],
        "resumed_from": outcome.resumed_from,
    }
    extra = _SUMMARIES.get(cfg.scenario.kind)
    if extra is not None:
        summary.update(extra(cfg, built, times, frames, steps))
    summary["headline_metric"] = HEADLINE[cfg.scenario.kind]
    summary["headline"] = summary[HEADLINE[cfg.scenario.kind]]
    return summary


def write_figures(cfg, built, plan: ProtocolPhases, outcome, summary) -> list[Path]:
    """``walk.png`` (gel bot) or ``stretch.png`` (size of every region against time)."""
    times, frames = _frames(outcome.series_path)
    run_dir = outcome.run_dir
    if cfg.scenario.kind == "gelbot":
        from gelbots.plotting.walk import WalkRun, plot_walk

        positions = np.nan_to_num(np.stack([f[0].positions for f in frames]))
        x = analysis.bot_centroid(positions, built.gelbot.layout)[:, 0]
        steps = tuple(plan.step_intervals(outcome.records))
        return [plot_walk(run_dir / "walk.png", [WalkRun(cfg.title, times, x, steps)])]
    from gelbots.plotting.timeseries import plot_stretch_history

    references = {}
    if "lam_equilibrium" in summary:
        references["equilibrium"] = summary["lam_equilibrium"]
    return [
        plot_stretch_history(
            run_dir / "stretch.png",
            times,
            _stretch_curves(built.world, frames),
            references=references,
            seconds_per_tau0=cfg.outputs.seconds_per_tau0,
            title=cfg.title,
        )
    ]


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
    built = config.to_world(cfg)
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
            config.config_dict(cfg),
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
        summary = summarize(cfg, built, plan, outcome)
        if cfg.outputs.figures:
            write_figures(cfg, built, plan, outcome, summary)
        write_json(run_dir / SUMMARY_FILE, summary)
        logger.info("complete: %s = %r", summary["headline_metric"], summary["headline"])
        return ScenarioRun(run_dir, summary, outcome)
    except (runner.RunInterrupted, engine.StepFailure) as stopped:
        logger.error("%s", stopped)
        raise
    finally:
        atomic_write_text(run_dir / RESOLVED_FILE, config.to_toml(config.config_dict(cfg)))
        logger.removeHandler(handler)
        handler.close()


def run_scenario(
    cfg: config.ScenarioConfig,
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
        Validated (:func:`gelbots.config.load_scenario`).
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
    cfg: config.ScenarioConfig,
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


def load_run_config(run_dir: str | Path) -> config.ScenarioConfig:
    """The resolved configuration of a run directory (from its ``meta.json``)."""
    import json

    meta = Path(run_dir) / META_FILE
    if not meta.is_file():
        raise GelbotsInputError(f"{run_dir} is not a run directory (no {META_FILE})")
    parameters = json.loads(meta.read_text(encoding="utf-8")).get("parameters")
    if not isinstance(parameters, dict):
        raise GelbotsInputError(f"{meta} holds no scenario configuration")
    return config.validate_data(parameters, str(meta))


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
    "HEADLINE",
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
    "summarize",
    "write_figures",
]
