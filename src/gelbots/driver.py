"""Run a stimulus protocol on a world, one step after the other (docs/model.md §8.2).

:func:`drive_protocol` walks the flattened steps of a :class:`~gelbots.protocol.Protocol`
(:meth:`~gelbots.protocol.Protocol.step_plans`). For every step it

1. sets the region temperatures: the world gets a two-row schedule (:func:`step_schedule`),
   the step's start temperatures before its start time and its targets from then on (a jump,
   or a linear ramp of ``ramp`` τ0);
2. runs the step: a fixed duration with :func:`~gelbots.engine.simulate`, or until rest with
   :func:`~gelbots.engine.run_until_rest` capped at the step's ``t_cap``. The rest check
   begins only after ``max(ramp, settle_time)``: at the start of a step the cached node
   velocities still belong to the previous temperatures, so a gel at rest before the switch
   would otherwise count as at rest at once;
3. records a :class:`StepRecord` and calls ``on_step_end(record, state)`` (checkpoint hook).

Every step's schedule has the same array shapes (times (2,), values (2, R), ramp ()), and the
schedule values are pytree leaves of the world, so switching temperatures does not recompile
the engine's compiled chunk.

Units: time in τ0, temperatures in °C, speeds in Δ0/τ0.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

from gelbots import engine
from gelbots.engine import Numerics, State
from gelbots.errors import GelbotsInputError
from gelbots.lattice import World
from gelbots.protocol import INITIAL, Protocol, StepPlan
from gelbots.stimuli import schedule

DEFAULT_NUMERICS = Numerics()

#: Default time (τ0) a step runs before its rest check starts (see the module docstring).
SETTLE_TIME = 1.0


@dataclass(frozen=True)
class StepRecord:
    """One protocol step as it was run.

    Attributes
    ----------
    index : int
        Position in the flattened schedule (0 = first step of the protocol).
    cycle : int
        Cycle index: :data:`~gelbots.protocol.INITIAL` (-1) for the initial steps, then 0, 1, ...
    step_in_cycle : int
        Index of the step within its list (initial steps or the cycle).
    name : str
        Step name, e.g. ``"cool M"``.
    temperatures : mapping of str to float
        Target temperature of every protocol region during the step, °C.
    t_start, t_end : float
        Start and end time, τ0.
    at_rest : bool or None
        Until-rest steps: whether the rest criterion was met before the cap; None for
        fixed-duration steps.
    """

    index: int
    cycle: int
    step_in_cycle: int
    name: str
    temperatures: Mapping[str, float]
    t_start: float
    t_end: float
    at_rest: bool | None

    @property
    def duration(self) -> float:
        """t_end - t_start, τ0."""
        return self.t_end - self.t_start

    def interval(self) -> tuple:
        """``(t_start, t_end, name, temperatures, cycle)``, the step format of
        :mod:`gelbots.analysis` and :mod:`gelbots.plotting`."""
        return (self.t_start, self.t_end, self.name, dict(self.temperatures), self.cycle)

    def to_dict(self) -> dict:
        """JSON-friendly dict."""
        return {
            "index": self.index,
            "cycle": self.cycle,
            "step_in_cycle": self.step_in_cycle,
            "name": self.name,
            "temperatures": dict(self.temperatures),
            "t_start": self.t_start,
            "t_end": self.t_end,
            "at_rest": self.at_rest,
        }


@dataclass(frozen=True)
class ProtocolRun:
    """Result of :func:`drive_protocol`.

    Attributes
    ----------
    state : State
        State at the end of the last step run.
    world : World
        The world with the last step's schedule (observe ``state`` with it).
    records : tuple of StepRecord
        The steps run by this call, in order (from ``start_step`` on).
    """

    state: State
    world: World
    records: tuple[StepRecord, ...]


def step_schedule(plan: StepPlan, t_start: float) -> schedule.TemperatureSchedule:
    """The two-row schedule of one step started at ``t_start``.

    Parameters
    ----------
    plan : StepPlan
        The step (start temperatures, targets, ramp, region names).
    t_start : float
        Start time of the step, τ0.

    Returns
    -------
    TemperatureSchedule
        times (2,) = (t_start - max(ramp, 1), t_start), values (2, R) = (start temperatures,
        targets) with named columns, the step's ramp. The same shapes for every step.
    """
    lead = max(plan.ramp, 1.0)
    return schedule.piecewise(
        [t_start - lead, t_start],
        [plan.start_temperatures, plan.temperatures],
        ramp=plan.ramp,
        region_names=plan.regions,
    )


def _run_step(world, state, plan, numerics, sinks, observe_every, settle_time):
    """Run one step from ``state.t``; returns (state, at_rest or None)."""
    t_start = float(state.t)
    t_end = t_start + plan.max_duration
    if not plan.until_rest:
        return engine.simulate(world, state, t_end, numerics, sinks, observe_every), None
    t_check = min(t_start + max(plan.ramp, settle_time), t_end)
    state = engine.simulate(world, state, t_check, numerics, sinks, observe_every)
    return engine.run_until_rest(
        world, state, plan.speed_tol, t_end, numerics, sinks, observe_every
    )


def drive_protocol(
    world: World,
    state: State,
    protocol: Protocol,
    numerics: Numerics = DEFAULT_NUMERICS,
    sinks=(),
    observe_every: float | None = None,
    start_step: int = 0,
    on_step_end: Callable[[StepRecord, State], None] | None = None,
    settle_time: float = SETTLE_TIME,
) -> ProtocolRun:
    """Run the steps of ``protocol`` in order, from ``start_step`` on.

    Parameters
    ----------
    world : World
        Its region names must include every protocol region; regions the protocol does not
        name are not allowed (every region needs a temperature).
    state : State
        Start state; the first step run starts at ``state.t`` (to resume, pass the state at
        the end of step ``start_step - 1``).
    protocol : Protocol
        The steps (fixed duration or until rest, optional ramps).
    numerics : Numerics
        Time stepping.
    sinks : callable or sequence of callables
        ``sink(t, state, observables)``, called at every observation time and at the end of
        every step (see :func:`gelbots.engine.simulate`).
    observe_every : float, optional
        Observation interval within a step, τ0 (default: at step ends only).
    start_step : int
        Index in the flattened schedule of the first step to run (0 <= start_step <= number of
        steps).
    on_step_end : callable, optional
        ``on_step_end(record, state)`` after every step (e.g. to write a checkpoint).
    settle_time : float
        Minimum time an until-rest step runs before its rest check, τ0, > 0.

    Returns
    -------
    ProtocolRun

    Raises
    ------
    GelbotsInputError
        On a bad ``start_step`` or ``settle_time``, or regions that do not match the world.
    StepFailure
        If a step fails numerically (carries the last good state).
    """
    plans = list(protocol.step_plans())
    if isinstance(start_step, bool) or not isinstance(start_step, int):
        raise GelbotsInputError(f"start_step = {start_step!r} must be an integer")
    if not 0 <= start_step <= len(plans):
        raise GelbotsInputError(
            f"start_step = {start_step} must be in [0, {len(plans)}] (steps of the protocol)"
        )
    if not settle_time > 0:
        raise GelbotsInputError(f"settle_time = {settle_time!r} must be > 0 (τ0)")
    if set(world.region_names) != set(protocol.regions):
        raise GelbotsInputError(
            f"protocol regions {', '.join(protocol.regions)} must be the world's regions "
            f"{', '.join(world.region_names)}"
        )
    records = []
    for index in range(start_step, len(plans)):
        plan = plans[index]
        t_start = float(state.t)
        world = world.with_schedule(step_schedule(plan, t_start))
        state, at_rest = _run_step(world, state, plan, numerics, sinks, observe_every, settle_time)
        record = StepRecord(
            index=index,
            cycle=plan.cycle,
            step_in_cycle=plan.index,
            name=plan.name,
            temperatures=MappingProxyType(dict(zip(plan.regions, plan.temperatures))),
            t_start=t_start,
            t_end=float(state.t),
            at_rest=at_rest,
        )
        records.append(record)
        if on_step_end is not None:
            on_step_end(record, state)
    return ProtocolRun(state=state, world=world, records=tuple(records))


__all__ = [
    "INITIAL",
    "SETTLE_TIME",
    "ProtocolRun",
    "StepRecord",
    "drive_protocol",
    "step_schedule",
]
