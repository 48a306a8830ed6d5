"""The run program: protocol -> phases -> observation intervals -> compiled chunks.

Every run of the package goes through the programs of this module:

* a protocol (:class:`gelbots.protocol.Protocol`) becomes one :class:`Phase` per step
  (:func:`protocol_phases`): the world with the step's temperatures, the step's duration or
  cap, and for an until-rest step its rest speed and a settle time before the first rest check;
* a phase advances from observation time to observation time on an **absolute grid**
  ``phase start + k * observe_every`` (steps land on it exactly) and ends at its cap, or at
  rest: max node speed < ``rest_speed``, checked after every compiled chunk once the settle
  time is over, or only on a grid ``phase start + k * rest_check_every`` when the phase has
  one (then the result does not depend on the observation interval but through the landing
  of steps on observation times). After every interval the sinks get ``sink(t, state,
  observables)`` (:func:`gelbots.engine.observe`); the stop flag is checked after every request
  of a chunk (:class:`ChunkPacer`: chunks run as requests of about half a second of wall time);
* at a phase change the state enters the next world re-evaluated (:func:`enter_world`): the
  cached velocities of the old temperatures are recomputed, so a gel at rest before a switch
  does not count as at rest after it;
* every phase ends with one :class:`StepRecord` (times, target temperatures, whether the rest
  criterion was met or the cap reached).

The loops are *programs*: generators that yield a :class:`ChunkRequest` whenever the state has
to move on and are sent the resulting state back. :func:`drive` executes the requests of one
program one by one; :func:`gelbots.run.lockstep.drive_together` executes those of many programs
at once, as vmapped batches (docs/batching.md). Either way a program sees the same states.
:func:`advance_to` and :func:`advance_to_rest` are the plain forms for one world (no phases).

Times are in tau0, speeds in Delta0/tau0, temperatures in °C.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from gelbots import engine, integrators
from gelbots.engine import Numerics, State, StepFailure
from gelbots.errors import GelbotsInputError
from gelbots.lattice import World
from gelbots.protocol import INITIAL, SETTLE_TIME, Protocol, ScheduledStep, step_schedule
from gelbots.run.signals import RunInterrupted
from gelbots.stimuli.chemistry import CHEMISTRY
from gelbots.stimuli.light import LIGHT

#: Time stepping of :func:`advance_to` and :func:`advance_to_rest` when none is given.
DEFAULT_NUMERICS = Numerics()


# ---------------------------------------------------------------------------------------------
# Phases and records


@dataclass(frozen=True)
class Phase:
    """One step of a run, as the run program runs it.

    Attributes
    ----------
    name : str
        Label (stored in the step's record, checkpoints and summaries).
    world : World
        The world during this phase (its schedule sets the temperatures).
    duration : float
        Longest duration in tau0 (the phase ends at ``start + duration``).
    observe_every : float or None
        Observation interval in tau0 (sinks and stop checks); None observes at the end (and
        at the end of the settle time) only.
    rest_speed : float, optional
        End the phase early once max node speed < ``rest_speed`` (Delta0/tau0).
    settle : float
        Time in tau0 from the phase start before the rest criterion is checked, in
        [0, duration].
    cycle : int
        Cycle of the protocol step (:data:`gelbots.protocol.INITIAL` outside a cycle), for
        the record.
    temperatures : mapping of str to float
        Target temperature of every region during the phase, °C, for the record.
    rest_check_every : float, optional
        With ``rest_speed``: check the rest criterion at the end of the settle time and then
        on the grid ``start + k * rest_check_every`` only (tau0), whatever ``observe_every``;
        None: after every compiled chunk (and observation).
    """

    name: str
    world: World
    duration: float
    observe_every: float | None
    rest_speed: float | None = None
    settle: float = 0.0
    cycle: int = INITIAL
    temperatures: Mapping[str, float] = field(default_factory=dict)
    rest_check_every: float | None = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.duration < math.inf):
            raise GelbotsInputError(f"phase {self.name!r}: duration must be >= 0 and finite")
        if self.observe_every is not None and not (0.0 < self.observe_every < math.inf):
            raise GelbotsInputError(f"phase {self.name!r}: observe_every must be > 0")
        if self.rest_speed is not None and not self.rest_speed > 0.0:
            raise GelbotsInputError(f"phase {self.name!r}: rest_speed must be > 0")
        if self.rest_check_every is not None and not (0.0 < self.rest_check_every < math.inf):
            raise GelbotsInputError(f"phase {self.name!r}: rest_check_every must be > 0")
        if not (0.0 <= self.settle <= self.duration):
            raise GelbotsInputError(
                f"phase {self.name!r}: settle = {self.settle!r} must be in [0, duration]"
            )
        object.__setattr__(self, "temperatures", MappingProxyType(dict(self.temperatures)))


@dataclass(frozen=True)
class StepRecord:
    """One step (phase) of a run as it was run.

    Attributes
    ----------
    index : int
        Position of the step in the run (0 = first; for a protocol, in
        :meth:`gelbots.protocol.Protocol.steps`).
    name : str
        Step name, e.g. ``"cool M"``.
    cycle : int
        Cycle index: :data:`gelbots.protocol.INITIAL` (-1) outside the repeated cycle.
    temperatures : mapping of str to float
        Target temperature of every region during the step, °C.
    t_start, t_end : float
        Start and end time, tau0.
    at_rest : bool or None
        Steps with a rest criterion: whether it was met (False: the step ran to its cap);
        None for fixed-duration steps.
    rest_speed : float or None
        The rest criterion max node speed < rest_speed, Delta0/tau0 (None: fixed duration).
    end_speed : float or None
        Largest node speed at the step end, Delta0/tau0 (None in records written before it
        was kept); not compared by ``==`` (batched and single runs agree to round-off).
    """

    index: int
    name: str
    cycle: int
    temperatures: Mapping[str, float]
    t_start: float
    t_end: float
    at_rest: bool | None
    rest_speed: float | None = None
    end_speed: float | None = field(default=None, compare=False)  # a diagnostic (round-off)

    def __post_init__(self) -> None:
        object.__setattr__(self, "temperatures", MappingProxyType(dict(self.temperatures)))

    @property
    def duration(self) -> float:
        """t_end - t_start, tau0."""
        return self.t_end - self.t_start

    @property
    def reached_cap(self) -> bool:
        """Whether the step has a rest criterion and ended at its cap without meeting it."""
        return self.at_rest is False

    def interval(self) -> tuple:
        """``(t_start, t_end, name, temperatures, cycle)``, the step format of
        :mod:`gelbots.analysis` and :mod:`gelbots.plotting`."""
        return (self.t_start, self.t_end, self.name, dict(self.temperatures), self.cycle)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (``reached_cap`` included; :meth:`from_dict` reads it back)."""
        return {
            "index": self.index,
            "name": self.name,
            "cycle": self.cycle,
            "temperatures": dict(self.temperatures),
            "t_start": self.t_start,
            "t_end": self.t_end,
            "at_rest": self.at_rest,
            "reached_cap": self.reached_cap,
            "rest_speed": self.rest_speed,
            "end_speed": self.end_speed,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StepRecord:
        """The record of a :meth:`to_dict` output (e.g. from checkpoint metadata)."""
        fields = dataclasses.fields(cls)
        required = [f.name for f in fields if f.default is dataclasses.MISSING]
        missing = [name for name in required if name not in data]
        if missing:
            raise GelbotsInputError(f"step record {dict(data)!r} lacks {', '.join(missing)}")
        return cls(**{f.name: data[f.name] for f in fields if f.name in data})


def cap_warnings(records: Sequence[StepRecord]) -> list[str]:
    """One line per step name whose steps ran to their cap without meeting the rest
    criterion (their results are not converged); none when every step came to rest.

    Parameters
    ----------
    records : sequence of StepRecord

    Returns
    -------
    list of str
        E.g. ``"step 'cool M' stopped at its cap (20000 τ0) in cycles 1, 2, not at rest
        (max node speed up to 9.5e-05 >= tol 3e-05 Δ0/τ0): not converged"``.
    """
    capped: dict[str, list[StepRecord]] = {}
    for record in records:
        if record.reached_cap:
            capped.setdefault(record.name, []).append(record)
    lines = []
    for name, steps in capped.items():
        cycles = [r.cycle + 1 for r in steps if r.cycle >= 0]
        where = f" in cycle{'s' if len(cycles) > 1 else ''} {', '.join(map(str, cycles))}"
        speeds = [r.end_speed for r in steps if r.end_speed is not None]
        speed = f"max node speed up to {max(speeds):.2g}" if speeds else "moving"
        tol = steps[0].rest_speed
        tol_text = "" if tol is None else f" >= tol {tol:.2g} Δ0/τ0"
        lines.append(
            f"step {name!r} stopped at its cap ({max(r.duration for r in steps):g} τ0)"
            f"{where if cycles else ''}, not at rest ({speed}{tol_text}): not converged"
        )
    return lines


# ---------------------------------------------------------------------------------------------
# Programs and their execution


@dataclass(frozen=True)
class ChunkRequest:
    """What a run program asks for next: one compiled chunk of step attempts.

    Attributes
    ----------
    world : World
    state : State
    t_end : float
        Target time, tau0: the chunk stops there, after ``numerics.chunk_steps`` attempts, or
        on failure (``status == 1``).
    numerics : Numerics
        With the integrator chosen: "explicit" or "implicit", never "auto".
    """

    world: World
    state: State
    t_end: float
    numerics: Numerics


def run_request(request: ChunkRequest) -> State:
    """Execute one chunk request on its own (:func:`gelbots.integrators.run_chunk`)."""
    return integrators.run_chunk(request.world, request.state, request.t_end, request.numerics)


def drive(program: Generator, execute: Callable[[ChunkRequest], State] = run_request) -> Any:
    """Run a program to its end, executing its chunk requests one by one.

    Parameters
    ----------
    program : generator
        Yields :class:`ChunkRequest` s, is sent the resulting states (e.g.
        :func:`phases_program`).
    execute : callable
        ``execute(request) -> State``. What it raises is raised inside the program, at the
        ``yield`` of the request, as if the program had run the chunk itself.

    Returns
    -------
    object
        The program's return value.
    """
    try:
        request = next(program)
        while True:
            try:
                state = execute(request)
            except BaseException as error:  # noqa: B036 - re-raised inside the program
                request = program.throw(error)
            else:
                request = program.send(state)
    except StopIteration as done:
        return done.value


def next_on_grid(t: float, origin: float, interval: float) -> float:
    """Smallest ``origin + k * interval`` (k integer >= 0) strictly after ``t`` (tau0)."""
    k = max(0, math.floor((t - origin) / interval))
    while origin + k * interval <= t:
        k += 1
    return origin + k * interval


def _observe_into(world: World, state: State, sinks: Sequence[Callable]) -> None:
    """Call every sink with the state's observables (nothing is observed without sinks)."""
    if sinks:
        observables = engine.observe(world, state)
        for sink in sinks:
            sink(float(state.t), state, observables)


#: Wall time one chunk request should take, s: a stop request waits for at most about this.
REQUEST_SECONDS = 0.5
#: Step attempts of the first request of a run (before its wall time is known).
FIRST_REQUEST_STEPS = 16


@dataclass
class ChunkPacer:
    """How a run splits its compiled chunks into requests short in wall time.

    A *chunk* is ``numerics.chunk_steps`` step attempts (fewer at an interval end): the rest
    criterion is checked after every chunk, so chunks fix the results. Each chunk runs as one
    or more requests of ``size`` attempts, sized to take about :data:`REQUEST_SECONDS` of wall
    time (a power of two, at most 4 times the last one), and the stop flag is checked after
    every request: a stop is honoured within about that time even where a whole chunk takes
    much longer. How a chunk is split never changes the steps it takes.

    Attributes
    ----------
    size : int
        Attempts of the next request.
    done : int
        Attempts already made in the current chunk (after a stop inside a chunk it is stored
        with the checkpoint's progress as ``chunk_done``, so that a resumed run completes that
        chunk first, as the uninterrupted run did).
    """

    size: int = FIRST_REQUEST_STEPS
    done: int = 0

    def next_size(self, chunk_steps: int) -> int:
        """Attempts of the next request inside a chunk of ``chunk_steps`` attempts."""
        return max(1, min(self.size, chunk_steps - self.done))

    def record(self, attempts: int, seconds: float) -> None:
        """Adapt the request size to the wall time of the last request of ``attempts``."""
        wanted = 4 * attempts if seconds <= 0 else attempts * REQUEST_SECONDS / seconds
        wanted = min(wanted, 4 * attempts)
        self.size = 2 ** max(0, math.floor(math.log2(max(wanted, 1.0))))


def _attempts(state: State) -> int:
    return int(state.steps) + int(state.rejections)


def _interval_program(
    world, state, target: float, numerics: Numerics, rest_speed, stop, pacer: ChunkPacer
):
    """Program: chunks until ``target``, or until rest (max node speed < ``rest_speed``,
    checked after every chunk; None: no check), or until the stop flag is set (checked after
    every request of the :class:`ChunkPacer`, so within about :data:`REQUEST_SECONDS`). The
    integrator is chosen once for the interval; a failed chunk raises :class:`StepFailure`.

    Returns ``(state, stopped)``: ``stopped`` when the flag ended the interval early (then
    ``pacer.done`` tells how far the current chunk had got).
    """
    chosen = integrators.resolve_integrator(numerics, state, target - float(state.t))
    while float(state.t) < target:
        size = pacer.next_size(chosen.chunk_steps)
        before, started = _attempts(state), time.perf_counter()
        request = dataclasses.replace(chosen, chunk_steps=size)
        state = yield ChunkRequest(world, state, target, request)
        if int(state.status) != 0:
            raise engine.step_failure(
                world, state, f"time step fell below dt_min = {chosen.dt_min:g}"
            )
        pacer.record(size, time.perf_counter() - started)
        pacer.done += _attempts(state) - before
        stopping = float(state.t) < target and stop is not None and stop()
        if pacer.done < chosen.chunk_steps and float(state.t) < target:
            if stopping:
                return state, True
            continue  # the chunk goes on
        pacer.done = 0
        if rest_speed is not None and engine.max_node_speed(state) < rest_speed:
            break
        if stopping:
            return state, True
    return state, False


def advance_program(
    world: World,
    state: State,
    t_end: float,
    numerics: Numerics,
    observe_every: float | None = None,
    origin: float | None = None,
    rest_speed: float | None = None,
    rest_after: float = -math.inf,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    pacer: ChunkPacer | None = None,
    rest_check_every: float | None = None,
) -> Generator[ChunkRequest, State, tuple[State, bool, bool]]:
    """Program: advance to ``t_end`` or to rest, observing on a grid.

    The stop flag is checked before every interval and after every compiled chunk inside
    one; after an interval the sinks are called at the grid time, at ``rest_after``, at
    ``t_end`` and when the rest criterion is met, but not at a rest check between them (a
    ``rest_check_every`` finer than ``observe_every`` costs no frames).

    Parameters
    ----------
    world : World
    state : State
    t_end : float
        Final time in tau0.
    numerics : Numerics
    observe_every : float, optional
        Observation interval in tau0 (default: observe at ``t_end`` only).
    origin : float, optional
        Start of the observation grid ``origin + k * observe_every`` (tau0); default
        ``state.t``.
    rest_speed : float, optional
        Stop once the largest node speed is below this (Delta0/tau0), checked from
        ``rest_after`` on after every compiled chunk, or on the grid of ``rest_check_every``.
    rest_after : float
        Time (tau0) before which the rest criterion is not checked; an interval ends there.
    sinks : sequence of callables
        ``sink(t, state, observables)``.
    stop : callable, optional
        ``stop() -> bool``; when True the run stops after the current chunk request (within
        about :data:`REQUEST_SECONDS` of wall time).
    pacer : ChunkPacer, optional
        How chunks are split into requests (a run's phases share one; default: a new one).
    rest_check_every : float, optional
        Check the rest criterion only at ``rest_after`` and at ``origin + k *
        rest_check_every`` (intervals end there): the time a step comes to rest then does
        not depend on ``observe_every`` or the chunk length. None: after every chunk.

    Returns
    -------
    state : State
    at_rest : bool
        Whether the rest criterion holds at ``state`` (False without ``rest_speed``).
    stopped : bool
        Whether the stop flag ended the run (``state`` is then where it stopped).

    Raises
    ------
    StepFailure
        From the engine, with the last good state.
    """
    origin = float(state.t) if origin is None else float(origin)
    pacer = ChunkPacer() if pacer is None else pacer

    def due(t: float) -> bool:
        """Whether the rest criterion is checked at time t (on the check grid, or the end)."""
        if rest_check_every is None or t >= t_end or math.isclose(t, rest_after):
            return True
        k = round((t - origin) / rest_check_every)
        return math.isclose(t, origin + k * rest_check_every, rel_tol=1e-12, abs_tol=1e-9)

    def at_rest(s: State) -> bool:
        t = float(s.t)
        checked = rest_speed is not None and t >= rest_after and due(t)
        return checked and engine.max_node_speed(s) < rest_speed

    rested = at_rest(state)
    while not rested and float(state.t) < t_end:
        if stop is not None and stop():
            return state, rested, True
        t = float(state.t)
        target = t_end
        if observe_every is not None:
            target = min(target, next_on_grid(t, origin, observe_every))
        observed_at = target  # a frame at the grid time, the end or the settle end
        if t < rest_after:
            target = min(target, rest_after)
        elif rest_speed is not None and rest_check_every is not None:
            target = min(target, next_on_grid(t, origin, rest_check_every))
        check = rest_speed if t >= rest_after and rest_check_every is None else None
        state, stopped = yield from _interval_program(
            world, state, target, numerics, check, stop, pacer
        )
        if stopped:
            return state, False, True
        rested = at_rest(state)
        t = float(state.t)
        if rested or t >= observed_at or math.isclose(t, rest_after):
            _observe_into(world, state, sinks)  # not at a rest check between frames
    return state, rested, False


def _check_interval(t_end: float, observe_every: float | None) -> None:
    if not math.isfinite(t_end):
        raise GelbotsInputError(f"t_end = {t_end!r} must be finite")
    if observe_every is not None and not (0.0 < observe_every < math.inf):
        raise GelbotsInputError(f"observe_every = {observe_every!r} must be > 0")


def advance_to(
    world: World,
    state: State,
    t_end: float,
    numerics: Numerics = DEFAULT_NUMERICS,
    sinks: Sequence[Callable] = (),
    observe_every: float | None = None,
    observe_initial: bool = False,
) -> State:
    """Advance ``state`` to ``t_end``, handing observables to ``sinks`` between chunks.

    Observation times are ``t0 + k * observe_every`` (t0 = ``state.t``) and ``t_end``; steps
    land on them exactly. Splitting a run at an observation time into two calls gives
    bit-identical results to one call.

    Parameters
    ----------
    world : World
    state : State
    t_end : float
        Final time in tau0.
    numerics : Numerics
    sinks : sequence of callables
        ``sink(t, state, observables)`` with ``observables`` from
        :func:`gelbots.engine.observe`.
    observe_every : float, optional
        Observation interval in tau0 (default: only at ``t_end``).
    observe_initial : bool
        Also call the sinks with the initial state.

    Returns
    -------
    State
        At ``t_end``.

    Raises
    ------
    StepFailure
        If dt fell below ``numerics.dt_min``; the exception carries the last good state.
    GelbotsInputError
        On an infinite ``t_end`` or an ``observe_every`` that is not > 0.
    """
    t_end = float(t_end)
    _check_interval(t_end, observe_every)
    if observe_initial:
        _observe_into(world, state, sinks)
    program = advance_program(world, state, t_end, numerics, observe_every, sinks=sinks)
    return drive(program)[0]


def advance_to_rest(
    world: World,
    state: State,
    speed_tol: float,
    t_cap: float,
    numerics: Numerics = DEFAULT_NUMERICS,
    sinks: Sequence[Callable] = (),
    observe_every: float | None = None,
) -> tuple[State, bool]:
    """Advance until the largest node speed is below ``speed_tol`` or ``t_cap`` is reached.

    The speed is checked after every compiled chunk (``numerics.chunk_steps`` attempts) and
    at every observation time.

    Parameters
    ----------
    world : World
    state : State
    speed_tol : float
        Rest criterion on max |v| in Delta0/tau0 (docs/model.md §4.6 suggests 1e-6).
    t_cap : float
        Latest time in tau0.
    numerics, sinks, observe_every
        As for :func:`advance_to`.

    Returns
    -------
    state : State
    at_rest : bool
        Whether max |v| < speed_tol at the returned state.
    """
    t_cap = float(t_cap)
    _check_interval(t_cap, observe_every)
    if not speed_tol > 0:
        raise GelbotsInputError(f"speed_tol = {speed_tol!r} must be > 0")
    program = advance_program(
        world, state, t_cap, numerics, observe_every, rest_speed=speed_tol, sinks=sinks
    )
    state, at_rest, _ = drive(program)
    return state, at_rest


def enter_world(world: World, state: State, numerics: Numerics) -> State:
    """The state re-evaluated in another world, at a phase change.

    Velocities, p_U and the stability estimate are recomputed at the state's positions and
    time (the cached velocities belong to the old world's temperatures); the stimulus states
    are carried over, the shared ones restarted (:func:`gelbots.engine.restart_shared_states`:
    the solution box is stepped at once, before the evaluation, and its interval starts again
    from the shortest); dt restarts at ``numerics.dt``; the step counters are kept
    (checkpoint names keep increasing).

    Parameters
    ----------
    world : World
        The next phase's world.
    state : State
    numerics : Numerics

    Returns
    -------
    State
    """
    fresh = engine.init_state(
        world,
        numerics,
        positions=state.positions,
        p_u=state.p_u,
        t0=float(state.t),
        stimulus_state=engine.restart_shared_states(world, state.stimulus_state),
    )
    return dataclasses.replace(fresh, steps=state.steps, rejections=state.rejections)


# ---------------------------------------------------------------------------------------------
# Phases


def phases_program(
    phases: Sequence[Phase],
    state: State,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    series=None,
    checkpoints=None,
    stop: Callable[[], bool] | None = None,
    progress: Mapping[str, Any] | None = None,
    on_step_end: Callable[[StepRecord, State], Any] | None = None,
) -> Generator[ChunkRequest, State, tuple[State, list[StepRecord]]]:
    """:func:`run_phases` as a program (see :class:`ChunkRequest`); same arguments and result."""
    progress = dict(progress or {"phase": 0, "phase_start": float(state.t), "finished": []})
    records = [StepRecord.from_dict(r) for r in progress["finished"]]
    all_sinks = [s for s in (series, *sinks, checkpoints) if s is not None]
    index, start = int(progress["phase"]), float(progress["phase_start"])
    pacer = ChunkPacer(done=int(progress.get("chunk_done", 0)))
    try:
        while index < len(phases):
            phase = phases[index]
            _set_progress(checkpoints, index, start, records)
            state, at_rest, stopped = yield from advance_program(
                phase.world,
                state,
                start + phase.duration,
                numerics,
                phase.observe_every,
                origin=start,
                rest_speed=phase.rest_speed,
                rest_after=start + phase.settle,
                sinks=all_sinks,
                stop=stop,
                pacer=pacer,
                rest_check_every=phase.rest_check_every,
            )
            if stopped:
                if checkpoints is not None:
                    checkpoints.progress = {**checkpoints.progress, "chunk_done": pacer.done}
                path = _finish(series, checkpoints, state, "interrupted")
                raise RunInterrupted(state, getattr(stop, "signum", None), path)
            if series is not None:
                series.record(float(state.t), state, engine.observe(phase.world, state))
            record = StepRecord(
                index=index,
                name=phase.name,
                cycle=phase.cycle,
                temperatures=phase.temperatures,
                t_start=start,
                t_end=float(state.t),
                at_rest=bool(at_rest) if phase.rest_speed is not None else None,
                rest_speed=phase.rest_speed,
                end_speed=float(engine.max_node_speed(state)),
            )
            records.append(record)
            if on_step_end is not None:
                on_step_end(record, state)
            index, start = index + 1, float(state.t)
            if index < len(phases):
                state = enter_world(phases[index].world, state, numerics)
    except StepFailure as failure:
        _finish(series, checkpoints, failure.state, "failure")
        raise
    _set_progress(checkpoints, index, start, records)
    _finish(series, checkpoints, state, "complete")
    return state, records


def run_phases(
    phases: Sequence[Phase],
    state: State,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    series=None,
    checkpoints=None,
    stop: Callable[[], bool] | None = None,
    progress: Mapping[str, Any] | None = None,
    on_step_end: Callable[[StepRecord, State], Any] | None = None,
) -> tuple[State, list[StepRecord]]:
    """Run the phases in order, with checkpoints, clean interrupts and failure handling.

    At every phase change the state enters the next phase's world (:func:`enter_world`).
    The series gets a frame at the end of every phase (whatever its cadence). Checkpoints
    carry ``progress = {"phase": index of the running phase, "phase_start": its start (tau0),
    "finished": [StepRecord.to_dict(), ...]}``; pass that dict back as ``progress`` (with the
    checkpointed state) to resume.

    Parameters
    ----------
    phases : sequence of Phase
    state : State
        Initial (or checkpointed) state.
    numerics : Numerics
    sinks : sequence of callables
        More sinks (metrics, progress bar), called before ``checkpoints``.
    series : gelbots.run.sinks.SeriesSink, optional
        Called first; flushed at the end, on interrupt and on failure.
    checkpoints : gelbots.run.sinks.CheckpointSink, optional
        Called last; also writes a checkpoint at the end, on interrupt and on failure.
    stop : callable, optional
        ``stop() -> bool`` (e.g. a :class:`gelbots.run.signals.InterruptFlag`), checked
        after every chunk request (:class:`ChunkPacer`).
    progress : mapping, optional
        Where to resume (from checkpoint metadata); default: the start of phase 0 at
        ``state.t``.
    on_step_end : callable, optional
        ``on_step_end(record, state)`` after every phase run by this call (e.g. a progress
        bar).

    Returns
    -------
    state : State
        At the end of the last phase.
    records : list of StepRecord
        One per phase.

    Raises
    ------
    RunInterrupted
        When ``stop()`` became True (checkpoint and series written first).
    StepFailure
        On a numerical failure (checkpoint of the last good state and series written first).
    """
    return drive(
        phases_program(
            phases, state, numerics, sinks, series, checkpoints, stop, progress, on_step_end
        )
    )


def _set_progress(checkpoints, index: int, start: float, records) -> None:
    if checkpoints is not None:
        checkpoints.progress = {
            "phase": index,
            "phase_start": start,
            "finished": [r.to_dict() for r in records],
        }


def _finish(series, checkpoints, state: State, reason: str) -> Path | None:
    if series is not None:
        series.flush()
    if checkpoints is not None:
        return checkpoints.save(state, reason)
    return None


# ---------------------------------------------------------------------------------------------
# Protocols


@dataclass(frozen=True)
class ProtocolPhases:
    """The phases of a protocol, one per step.

    Attributes
    ----------
    phases : tuple of Phase
    steps : tuple of ScheduledStep
        The protocol steps, in the order of ``phases``.
    """

    phases: tuple[Phase, ...]
    steps: tuple[ScheduledStep, ...]

    @property
    def total_time(self) -> float:
        """Longest possible run time (sum of step durations and caps), tau0."""
        return float(sum(step.max_duration for step in self.steps))


def protocol_phases(
    world: World,
    protocol: Protocol,
    observe_every: float | None,
    settle_time: float = SETTLE_TIME,
    rest_check_every: float | None = None,
) -> ProtocolPhases:
    """Turn a protocol into the phases of the run program, one per step.

    Every phase's world carries the two-row schedule of
    :func:`gelbots.protocol.step_schedule` and the light intensities the steps have set so far
    (:meth:`gelbots.stimuli.light.Light.with_intensities`); the same shapes for every step:
    switching steps does not recompile. An until-rest step checks its rest criterion only after
    ``min(max(ramp, settle_time), cap)``. A ramp needs the step's start time in advance, so a
    ramped step may not follow an until-rest step (a jump may: its schedule holds the targets
    from any earlier time).

    Parameters
    ----------
    world : World
        The scenario's world (its regions are the protocol's).
    protocol : Protocol
    observe_every : float or None
        Observation (series frame) interval, tau0; None: at step ends only.
    settle_time : float
        Minimum time before a rest check, tau0, > 0.
    rest_check_every : float, optional
        Rest-check grid of the until-rest steps (:class:`Phase`), tau0; None: after every
        compiled chunk.

    Returns
    -------
    ProtocolPhases

    Raises
    ------
    GelbotsInputError
        On a ramped step after an until-rest step, a ``settle_time`` that is not > 0, or
        protocol regions other than the world's.
    """
    if not (0.0 < settle_time < math.inf):
        raise GelbotsInputError(f"settle_time = {settle_time!r} must be > 0 (tau0)")
    if set(world.region_names) != set(protocol.regions):
        raise GelbotsInputError(
            f"protocol regions {', '.join(protocol.regions)} must be the world's regions "
            f"{', '.join(world.region_names)}"
        )
    steps = tuple(protocol.steps())
    phases = []
    start: float | None = 0.0
    for placed in steps:
        if start is None and placed.ramp > 0:
            raise GelbotsInputError(
                f"protocol step {placed.name!r}: a ramp cannot follow an until_rest step (its "
                "start time is not known in advance); use ramp = 0 or a fixed duration before it"
            )
        settle = 0.0
        if placed.until_rest:
            settle = min(max(placed.ramp, settle_time), placed.max_duration)
        phases.append(
            Phase(
                placed.name,
                _step_world(world, placed, 0.0 if start is None else start),
                placed.max_duration,
                observe_every,
                rest_speed=placed.speed_tol,
                settle=settle,
                cycle=placed.cycle,
                temperatures=placed.target_temperatures(),
                rest_check_every=rest_check_every if placed.until_rest else None,
            )
        )
        if start is not None and not placed.until_rest:
            start += placed.max_duration
        else:
            start = None
    return ProtocolPhases(tuple(phases), steps)


def _step_world(world: World, placed: ScheduledStep, start: float) -> World:
    """The world of one step: its temperature schedule and, where the step or an earlier one
    set light intensities, the reagent of box faces or the reagent fed to regions, the light or
    chemistry stimulus with them (same shapes: no recompilation)."""
    stepped = world.with_schedule(step_schedule(placed, start))
    switched = (
        (LIGHT, placed.light, "light", "with_intensities"),
        (CHEMISTRY, placed.reagent, "reagent on faces", "with_reagent_faces"),
        (CHEMISTRY, placed.feed, "reagent fed to regions", "with_feed"),
    )
    for name, values, what, method in switched:
        if not values:
            continue
        if name not in world.stimuli:
            raise GelbotsInputError(
                f"protocol step {placed.name!r} sets {what} {dict(values)} but the world has "
                f"no {name} stimulus"
            )
        stepped = stepped.with_stimulus(name, getattr(stepped.stimuli[name], method)(values))
    return stepped


__all__ = [
    "DEFAULT_NUMERICS",
    "ChunkPacer",
    "ChunkRequest",
    "Phase",
    "ProtocolPhases",
    "StepRecord",
    "advance_program",
    "advance_to",
    "advance_to_rest",
    "cap_warnings",
    "drive",
    "enter_world",
    "next_on_grid",
    "phases_program",
    "protocol_phases",
    "run_phases",
    "run_request",
]
