"""Robust runs: series and checkpoint sinks, signal handling, resume, failure handling.

Every command drives the engine through :func:`run_phases` (or :func:`run_in_directory`, which
also creates the run directory, ``meta.json``, the series and the checkpoints):

* a run is a sequence of :class:`Phase` s (e.g. "equilibrate at 30 °C", "cool to 15 °C"), each
  with its own world (temperature schedule) and a time cap, optionally ending early at rest;
* inside a phase the state is advanced from observation time to observation time on an
  **absolute grid** ``phase_start + k * observe_every`` (steps land on it exactly); after
  every interval the sinks get ``sink(t, state, observables)``
  (:func:`gelbots.engine.observe`), the rest criterion and the stop flag are checked;
* :class:`SeriesSink` appends frames to a :class:`~gelbots.io.SeriesWriter`,
  :class:`CheckpointSink` writes ``checkpoints/checkpoint_<step>.h5`` (the full engine state,
  bit for bit, plus what is needed to resume: phase index, phase start, finished phases);
* the stop flag (:func:`interrupt_on_signals` turns SIGINT/SIGTERM into one) ends the run
  between two intervals: a checkpoint and the flushed series are written, then
  :class:`RunInterrupted` is raised (exit code 130 for SIGINT, 143 for SIGTERM);
* a numerical failure (:class:`gelbots.engine.StepFailure`) writes a checkpoint of the last
  good state and flushes the series, then re-raises. All files are written atomically, so no
  file is ever half-written.

Resuming (:func:`resume_state`) from a checkpoint continues bit-identically to an
uninterrupted run on the same machine: the state holds everything the step needs (positions,
velocities, p_U, dt, step counters), and the observation grid depends only on the phase start
stored with the checkpoint.

Times are in tau0 (docs/model.md §1); :data:`TAU0_SECONDS` converts them to seconds.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np

from gelbots import engine
from gelbots.engine import Numerics, State, StepFailure
from gelbots.errors import GelbotsInputError
from gelbots.io import (
    SeriesWriter,
    checkpoint_name,
    create_run_dir,
    latest_checkpoint,
    load_checkpoint,
    read_times,
    save_checkpoint,
    write_meta,
)
from gelbots.io.checkpoint import CHECKPOINT_PATTERN
from gelbots.io.run_dir import META_FILE
from gelbots.lattice import World

#: tau0 in seconds for Delta0 = 40 µm, D' = 0.14, D_phys = 2e-7 cm^2/s (docs/model.md §1).
TAU0_SECONDS = 11.0
CHECKPOINT_DIR = "checkpoints"
SERIES_FILE = "series.h5"
SERIES_FIELDS = ("phi", "p_u", "mean_stretch", "temperature", "region", "volume")


# ---------------------------------------------------------------------------------------------
# State <-> arrays


def state_to_arrays(state: State) -> dict[str, Any]:
    """All leaves of an engine state as numpy arrays (exact copies), for a checkpoint.

    Parameters
    ----------
    state : State

    Returns
    -------
    dict
        One entry per :class:`~gelbots.engine.State` field: a 0-d array for scalars, for
        the per-gel tuples (``positions``, ``velocities``, ``p_u``) a dict ``{"gel0": ...,
        "gel1": ...}`` of arrays (3, Nx+1, Ny+1, Nz+1) or (Nx, Ny, Nz), and for
        ``stimulus_state`` such a dict per stimulus name.
    """

    def per_gel(value):
        return {f"gel{g}": np.asarray(x) for g, x in enumerate(value)}

    arrays: dict[str, Any] = {}
    for field in dataclasses.fields(state):
        value = getattr(state, field.name)
        if isinstance(value, tuple):
            arrays[field.name] = per_gel(value)
        elif isinstance(value, Mapping):
            arrays[field.name] = {name: per_gel(v) for name, v in value.items()}
        else:
            arrays[field.name] = np.asarray(value)
    return arrays


def _restore_leaf(name: str, template, value) -> jnp.ndarray:
    expected = np.asarray(template)
    value = np.asarray(value)
    if value.shape != expected.shape or value.dtype != expected.dtype:
        raise GelbotsInputError(
            f"checkpoint array {name!r} has {value.dtype} {value.shape}, the run needs "
            f"{expected.dtype} {expected.shape} (another scenario or gel size?)"
        )
    return jnp.asarray(value)


def state_from_arrays(template: State, arrays: Mapping[str, Any]) -> State:
    """Rebuild a state from :func:`state_to_arrays` output, bit for bit.

    Parameters
    ----------
    template : State
        A state of the same world (gives the fields, shapes and dtypes), e.g. the scenario's
        initial state.
    arrays : mapping
        As returned by :func:`state_to_arrays` (or read back by
        :func:`gelbots.io.load_checkpoint`).

    Returns
    -------
    State

    Raises
    ------
    GelbotsInputError
        If a field is missing or has another shape or dtype than in ``template``.
    """
    values = {}
    for field in dataclasses.fields(template):
        name = field.name
        if name not in arrays:
            raise GelbotsInputError(f"checkpoint has no array {name!r}")
        expected = getattr(template, name)
        if isinstance(expected, tuple):
            values[name] = _restore_per_gel(name, expected, arrays[name])
        elif isinstance(expected, Mapping):
            stored = _stored_group(name, arrays[name], list(expected))
            values[name] = {
                key: _restore_per_gel(f"{name}/{key}", e, stored[key])
                for key, e in expected.items()
            }
        else:
            values[name] = _restore_leaf(name, expected, arrays[name])
    return State(**values)


def _stored_group(name: str, stored, keys: list[str]) -> Mapping:
    # HDF5 groups come back with sorted keys: compare as sets
    if not isinstance(stored, Mapping) or sorted(stored) != sorted(keys):
        raise GelbotsInputError(
            f"checkpoint array {name!r} must hold {keys}, got "
            f"{list(stored) if isinstance(stored, Mapping) else type(stored).__name__}"
        )
    return stored


def _restore_per_gel(name: str, expected: tuple, stored) -> tuple:
    keys = [f"gel{g}" for g in range(len(expected))]
    stored = _stored_group(name, stored, keys)
    return tuple(
        _restore_leaf(f"{name}/{k}", e, stored[k]) for k, e in zip(keys, expected, strict=True)
    )


# ---------------------------------------------------------------------------------------------
# Sinks


def _next_on_grid(t: float, origin: float, interval: float) -> float:
    """Smallest ``origin + k * interval`` (k integer >= 0) strictly after ``t``."""
    k = max(0, math.floor((t - origin) / interval))
    while origin + k * interval <= t:
        k += 1
    return origin + k * interval


def open_series(
    path: str | Path,
    world: World,
    resume_time: float | None = None,
    flush_every: int = 20,
    attrs: Mapping[str, Any] | None = None,
) -> SeriesWriter:
    """A series writer for the gels of ``world`` (new file, or continue one on resume).

    Parameters
    ----------
    path : path-like
        The HDF5 file (the XDMF sidecar goes beside it).
    world : World
        Gives the element masks and gel names.
    resume_time : float, optional
        Continue an existing file, dropping its frames after this time (tau0).
    flush_every : int
        Frames buffered between flushes.
    attrs : mapping, optional
        Extra root attributes of a new file.

    Returns
    -------
    SeriesWriter
    """
    masks = [np.asarray(g.element_mask) for g in world.gels]
    names = [g.name for g in world.gels]
    if resume_time is None:
        return SeriesWriter(path, masks, gel_names=names, flush_every=flush_every, attrs=attrs)
    return SeriesWriter(
        path, masks, gel_names=names, mode="a", resume_time=resume_time, flush_every=flush_every
    )


class SeriesSink:
    """Sink that appends frames to a series writer at a chosen cadence.

    Every frame holds the node positions (Delta0) and node velocities (Delta0/tau0), and per
    element ``phi``, ``p_u`` (unfolded fraction), ``mean_stretch`` (lam_bar = (I1/3)^1/2),
    ``temperature`` (°C), ``region`` (world region index, :attr:`World.region_names`) and
    ``volume`` (Delta0^3); its time in tau0 and in seconds (``t * tau0_seconds``).

    Parameters
    ----------
    writer : SeriesWriter
        Open writer for the world's gels (:func:`open_series`).
    world : World
        Gives the region index of every element.
    every : int
        Write every ``every``-th observation (counted from this sink's creation).
    interval : float, optional
        Instead, write the first observation at or after each ``k * interval`` tau0 (an
        absolute grid: the cadence survives a resume).
    tau0_seconds : float
        Seconds per tau0 (:data:`TAU0_SECONDS`).
    last_time : float
        Time of the last frame already in the file (tau0; when continuing a series): frames
        at or before it are skipped.
    """

    def __init__(
        self,
        writer: SeriesWriter,
        world: World,
        every: int = 1,
        interval: float | None = None,
        tau0_seconds: float = TAU0_SECONDS,
        last_time: float = -math.inf,
    ) -> None:
        if int(every) != every or every < 1:
            raise GelbotsInputError(f"series every = {every!r} must be an integer >= 1")
        if interval is not None and not (0.0 < interval < math.inf):
            raise GelbotsInputError(f"series interval = {interval!r} must be > 0 (tau0)")
        if not (0.0 < tau0_seconds < math.inf):
            raise GelbotsInputError(f"tau0_seconds = {tau0_seconds!r} must be > 0")
        self.writer = writer
        self.every = int(every)
        self.interval = interval
        self.tau0_seconds = float(tau0_seconds)
        self._regions = [np.asarray(r, dtype=np.int32) for r in world.region_index]
        self._calls = 0
        self._due = -math.inf
        self._last = float(last_time)

    def __call__(self, t: float, state: State, observables: Mapping[str, Any]) -> None:
        """Record the frame if the cadence asks for it."""
        self._calls += 1
        if self.interval is not None:
            due = t >= self._due
        else:
            due = (self._calls - 1) % self.every == 0
        if due:
            self.record(t, state, observables)

    def record(self, t: float, state: State, observables: Mapping[str, Any]) -> None:
        """Append the frame now (skipped if a frame at ``t`` or later is already written)."""
        t = float(t)
        if t <= self._last:
            return
        fields = []
        for gel, region in zip(observables["gels"], self._regions, strict=True):
            fields.append(
                {
                    "phi": gel["phi"],
                    "p_u": gel["p_u"],
                    "mean_stretch": gel["lam_bar"],
                    "temperature": gel["temperature"],
                    "region": region,
                    "volume": gel["volume"],
                }
            )
        self.writer.append(
            t,
            [np.asarray(x) for x in state.positions],
            fields,
            [{"velocity": np.asarray(v)} for v in state.velocities],
            time_seconds=t * self.tau0_seconds,
        )
        self._last = t
        if self.interval is not None:
            self._due = _next_on_grid(t, 0.0, self.interval)

    def flush(self) -> None:
        """Write the buffered frames to disk."""
        self.writer.flush()


class CheckpointSink:
    """Sink that writes exact checkpoints of the engine state every ``interval`` tau0.

    Files are ``<directory>/checkpoint_<steps>.h5`` (``steps`` = accepted steps of the state,
    :func:`gelbots.io.checkpoint_name`); only the newest ``keep`` are kept. Each holds
    :func:`state_to_arrays` and the metadata ``{**metadata, "t": t, "steps": steps,
    "reason": ..., "progress": progress}``, where ``progress`` is set by the caller (e.g.
    :func:`run_phases`: phase index, phase start, finished phases) before the state moves on.

    Parameters
    ----------
    directory : path-like
        Checkpoint directory (created if missing).
    interval : float
        Checkpoint period in tau0, on the absolute grid ``k * interval``.
    keep : int
        Number of checkpoints kept (>= 1).
    metadata : mapping, optional
        Static JSON-serialisable metadata (scenario name, parameters, ...).
    before_save : callable, optional
        Called with no argument before every checkpoint, e.g. the series writer's ``flush``,
        so that a checkpoint never refers to frames that are only in memory (after a
        ``kill -9`` the series on disk then reaches at least the checkpoint time).
    """

    def __init__(
        self,
        directory: str | Path,
        interval: float,
        keep: int = 3,
        metadata: Mapping[str, Any] | None = None,
        before_save: Callable[[], Any] | None = None,
    ) -> None:
        if not (0.0 < interval <= math.inf):
            raise GelbotsInputError(f"checkpoint interval = {interval!r} must be > 0 (tau0)")
        if int(keep) != keep or keep < 1:
            raise GelbotsInputError(f"checkpoint keep = {keep!r} must be an integer >= 1")
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self.interval = float(interval)
        self.keep = int(keep)
        self.metadata = dict(metadata or {})
        self.progress: dict[str, Any] = {}
        self.before_save = before_save
        self._due = self.interval
        self.last_path: Path | None = None

    def __call__(self, t: float, state: State, observables: Mapping[str, Any]) -> None:
        """Save if the next checkpoint time has been reached."""
        if t >= self._due:
            self.save(state, "periodic")

    def save(self, state: State, reason: str) -> Path:
        """Write a checkpoint of ``state`` now and prune old ones.

        Parameters
        ----------
        state : State
        reason : str
            Why it was written: "periodic", "interrupted", "failure", "complete", ...

        Returns
        -------
        pathlib.Path
            The written file.
        """
        if self.before_save is not None:
            self.before_save()
        t, steps = float(state.t), int(state.steps)
        metadata = self.metadata | {
            "t": t,
            "steps": steps,
            "reason": reason,
            "progress": self.progress,
        }
        path = save_checkpoint(
            self.directory / checkpoint_name(steps), state_to_arrays(state), metadata
        )
        self.last_path = path
        if math.isfinite(self.interval):
            self._due = _next_on_grid(t, 0.0, self.interval)
        self._prune()
        return path

    def _prune(self) -> None:
        found = []
        for entry in self.directory.iterdir():
            match = CHECKPOINT_PATTERN.match(entry.name)
            if match and entry.is_file():
                found.append((int(match.group(1)), entry))
        for _, entry in sorted(found, reverse=True)[self.keep :]:
            entry.unlink(missing_ok=True)


def resume_state(run_dir: str | Path, template: State) -> tuple[State, dict[str, Any]]:
    """The state and metadata of the newest valid checkpoint of a run directory.

    Parameters
    ----------
    run_dir : path-like
        Run directory (checkpoints in ``<run_dir>/checkpoints``).
    template : State
        A state of the same world (see :func:`state_from_arrays`).

    Returns
    -------
    state : State
    metadata : dict
        As written by :class:`CheckpointSink` (``t``, ``steps``, ``reason``, ``progress``, ...).

    Raises
    ------
    GelbotsInputError
        If there is no valid checkpoint, or it does not fit ``template``.
    """
    directory = Path(run_dir) / CHECKPOINT_DIR
    path = latest_checkpoint(directory)
    if path is None:
        raise GelbotsInputError(f"no valid checkpoint in {directory}: nothing to resume")
    arrays, metadata = load_checkpoint(path)
    return state_from_arrays(template, arrays), metadata | {"path": str(path)}


# ---------------------------------------------------------------------------------------------
# Signals


class InterruptFlag:
    """Callable stop flag: ``flag()`` is True once a handled signal has arrived.

    Attributes
    ----------
    signum : int or None
        The first signal received.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None

    def set(self, signum: int) -> None:
        """Mark the flag as set by ``signum`` (what the signal handler does)."""
        self.signum = int(signum)


@contextlib.contextmanager
def interrupt_on_signals(
    signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM),
) -> Iterator[InterruptFlag]:
    """Turn SIGINT/SIGTERM into a stop flag for the duration of the block.

    The first signal sets the flag (the run then stops cleanly after the current interval);
    a second one raises :class:`KeyboardInterrupt` at once. The previous handlers are restored
    on exit. Outside the main thread no handler can be installed and the flag stays unset.

    Yields
    ------
    InterruptFlag
    """
    flag = InterruptFlag()

    def handler(signum, _frame):
        if flag():
            raise KeyboardInterrupt
        flag.set(signum)

    previous = {}
    try:
        for sig in signals:
            try:
                previous[sig] = signal.signal(sig, handler)
            except ValueError:  # not the main thread
                break
        yield flag
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class RunInterrupted(Exception):
    """The run stopped on request (a signal); a checkpoint and the outputs were written.

    Attributes
    ----------
    state : State
        The state at the stop (the one checkpointed).
    signum : int or None
        The signal, if the stop came from :func:`interrupt_on_signals`.
    checkpoint : pathlib.Path or None
        The checkpoint written.
    exit_code : int
        128 + signal number (130 SIGINT, 143 SIGTERM), or 1 without a signal.
    """

    def __init__(self, state: State, signum: int | None, checkpoint: Path | None) -> None:
        name = signal.Signals(signum).name if signum is not None else "stop request"
        where = f"; checkpoint {checkpoint}" if checkpoint is not None else ""
        super().__init__(f"interrupted by {name} at t = {float(state.t):.6g} tau0{where}")
        self.state = state
        self.signum = signum
        self.checkpoint = checkpoint
        self.exit_code = 128 + signum if signum is not None else 1


# ---------------------------------------------------------------------------------------------
# Running


@dataclass(frozen=True)
class Phase:
    """One stage of a run.

    Attributes
    ----------
    name : str
        Label (stored in checkpoints and summaries).
    world : World
        The world during this phase (its schedule sets the temperatures).
    duration : float
        Longest duration in tau0 (the phase ends at ``start + duration``).
    observe_every : float
        Observation interval in tau0 (sinks, rest and stop checks).
    rest_speed : float, optional
        End the phase early once max node speed < ``rest_speed`` (Delta0/tau0).
    """

    name: str
    world: World
    duration: float
    observe_every: float
    rest_speed: float | None = None

    def __post_init__(self) -> None:
        if not (0.0 <= self.duration < math.inf):
            raise GelbotsInputError(f"phase {self.name!r}: duration must be >= 0 and finite")
        if not (0.0 < self.observe_every < math.inf):
            raise GelbotsInputError(f"phase {self.name!r}: observe_every must be > 0")
        if self.rest_speed is not None and not self.rest_speed > 0.0:
            raise GelbotsInputError(f"phase {self.name!r}: rest_speed must be > 0")


@dataclass(frozen=True)
class PhaseRecord:
    """How a phase ended: ``name``, ``t_start`` and ``t_end`` (tau0), ``at_rest``."""

    name: str
    t_start: float
    t_end: float
    at_rest: bool


@dataclass(frozen=True)
class ChunkRequest:
    """What a run program asks for next: one compiled chunk of step attempts.

    The run loops of this module are *programs*: generators that yield a request whenever the
    state has to move on and are sent the resulting state back. :func:`drive` executes the
    requests of one program one by one (:func:`run_request`);
    :func:`gelbots.lockstep.drive_together` executes those of many programs at once, as
    vmapped batches (docs/batching.md). Either way a program sees the same states.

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
    """Execute one chunk request on its own (:func:`gelbots.engine.run_chunk`)."""
    return engine.run_chunk(request.world, request.state, request.t_end, request.numerics)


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


def _interval_program(world, state, target: float, numerics: Numerics, rest_speed):
    """Program: chunks until ``target``, or until rest (max node speed < ``rest_speed``).

    The chunks of :func:`gelbots.engine.simulate` (``rest_speed`` None) or
    :func:`gelbots.engine.run_until_rest` for one observation interval: the integrator is
    chosen once for the interval, a failed chunk raises :class:`StepFailure`, rest is checked
    after every chunk.
    """
    chosen = engine._resolve_integrator(numerics, state, target - float(state.t))
    while float(state.t) < target:
        state = yield ChunkRequest(world, state, target, chosen)
        if int(state.status) != 0:
            raise engine._failure(world, state, f"time step fell below dt_min = {chosen.dt_min:g}")
        if rest_speed is not None and engine.max_node_speed(state) < rest_speed:
            break
    return state


def advance_program(
    world: World,
    state: State,
    t_end: float,
    numerics: Numerics,
    observe_every: float,
    origin: float = 0.0,
    rest_speed: float | None = None,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
) -> Generator[ChunkRequest, State, tuple[State, bool, bool]]:
    """:func:`advance` as a program (see :class:`ChunkRequest`); same arguments and result."""
    at_rest = rest_speed is not None and engine.max_node_speed(state) < rest_speed
    while not at_rest and float(state.t) < t_end:
        if stop is not None and stop():
            return state, at_rest, True
        target = min(t_end, _next_on_grid(float(state.t), origin, observe_every))
        state = yield from _interval_program(world, state, target, numerics, rest_speed)
        at_rest = rest_speed is not None and engine.max_node_speed(state) < rest_speed
        engine._emit(world, state, sinks)  # observe and call the sinks (none: nothing)
    return state, at_rest, False


def advance(
    world: World,
    state: State,
    t_end: float,
    numerics: Numerics,
    observe_every: float,
    origin: float = 0.0,
    rest_speed: float | None = None,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
) -> tuple[State, bool, bool]:
    """Advance to ``t_end`` or to rest, observing on the grid ``origin + k * observe_every``.

    Before every interval the stop flag is checked; after it the sinks are called (at the
    grid time, at ``t_end``, or when the rest criterion is met inside an interval). Within an
    interval the state moves as in :func:`gelbots.engine.simulate` (or
    :func:`gelbots.engine.run_until_rest`, rest checked after every chunk).

    Parameters
    ----------
    world, state, numerics
        As for :func:`gelbots.engine.simulate`.
    t_end : float
        Final time in tau0.
    observe_every : float
        Observation interval in tau0.
    origin : float
        Start of the observation grid (tau0).
    rest_speed : float, optional
        Stop once the largest node speed is below this (Delta0/tau0).
    sinks : sequence of callables
        ``sink(t, state, observables)``.
    stop : callable, optional
        ``stop() -> bool``; when True the run stops before the next interval.

    Returns
    -------
    state : State
    at_rest : bool
    stopped : bool
        Whether the stop flag ended the run (``state`` is then where it stopped).

    Raises
    ------
    StepFailure
        From the engine, with the last good state.
    """
    return drive(
        advance_program(
            world, state, t_end, numerics, observe_every, origin, rest_speed, sinks, stop
        )
    )


def enter_world(world: World, state: State, numerics: Numerics) -> State:
    """The state re-evaluated in another world, at a phase change.

    Velocities, p_U and the stability estimate are recomputed at the state's positions and
    time (the cached velocities belong to the old world's temperatures); dt restarts at
    ``numerics.dt``; the step counters are kept (checkpoint names keep increasing).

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
        world, numerics, positions=state.positions, p_u=state.p_u, t0=float(state.t)
    )
    return dataclasses.replace(fresh, steps=state.steps, rejections=state.rejections)


def phases_program(
    phases: Sequence[Phase],
    state: State,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    series: SeriesSink | None = None,
    checkpoints: CheckpointSink | None = None,
    stop: Callable[[], bool] | None = None,
    progress: Mapping[str, Any] | None = None,
) -> Generator[ChunkRequest, State, tuple[State, list[PhaseRecord]]]:
    """:func:`run_phases` as a program (see :class:`ChunkRequest`); same arguments and result."""
    progress = dict(progress or {"phase": 0, "phase_start": float(state.t), "finished": []})
    records = [PhaseRecord(**r) for r in progress["finished"]]
    all_sinks = [s for s in (series, *sinks, checkpoints) if s is not None]
    index, start = int(progress["phase"]), float(progress["phase_start"])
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
                sinks=all_sinks,
                stop=stop,
            )
            if stopped:
                path = _finish(series, checkpoints, state, "interrupted")
                raise RunInterrupted(state, getattr(stop, "signum", None), path)
            if series is not None:
                series.record(float(state.t), state, engine.observe(phase.world, state))
            records.append(PhaseRecord(phase.name, start, float(state.t), bool(at_rest)))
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
    series: SeriesSink | None = None,
    checkpoints: CheckpointSink | None = None,
    stop: Callable[[], bool] | None = None,
    progress: Mapping[str, Any] | None = None,
) -> tuple[State, list[PhaseRecord]]:
    """Run the phases in order, with checkpoints, clean interrupts and failure handling.

    At every phase change the state enters the next phase's world (:func:`enter_world`).
    The series gets a frame at the end of every phase (whatever its cadence). Checkpoints
    carry ``progress = {"phase": index of the running phase, "phase_start": its start (tau0),
    "finished": [PhaseRecord as dict, ...]}``; pass that dict back as ``progress`` (with the
    checkpointed state) to resume.

    Parameters
    ----------
    phases : sequence of Phase
    state : State
        Initial (or checkpointed) state.
    numerics : Numerics
    sinks : sequence of callables
        More sinks (metrics, progress bar), called before ``checkpoints``.
    series : SeriesSink, optional
        Called first; flushed at the end, on interrupt and on failure.
    checkpoints : CheckpointSink, optional
        Called last; also writes a checkpoint at the end, on interrupt and on failure.
    stop : callable, optional
        ``stop() -> bool`` (e.g. an :class:`InterruptFlag`), checked between intervals.
    progress : mapping, optional
        Where to resume (from checkpoint metadata); default: the start of phase 0 at
        ``state.t``.

    Returns
    -------
    state : State
        At the end of the last phase.
    records : list of PhaseRecord
        One per phase.

    Raises
    ------
    RunInterrupted
        When ``stop()`` became True (checkpoint and series written first).
    StepFailure
        On a numerical failure (checkpoint of the last good state and series written first).
    """
    return drive(
        phases_program(phases, state, numerics, sinks, series, checkpoints, stop, progress)
    )


def _set_progress(checkpoints, index, start, records) -> None:
    if checkpoints is not None:
        checkpoints.progress = {
            "phase": index,
            "phase_start": start,
            "finished": [dataclasses.asdict(r) for r in records],
        }


def _finish(series, checkpoints, state, reason) -> Path | None:
    if series is not None:
        series.flush()
    if checkpoints is not None:
        return checkpoints.save(state, reason)
    return None


@dataclass(frozen=True)
class RunOutcome:
    """Result of :func:`run_in_directory`.

    Attributes
    ----------
    state : State
        Final state.
    records : list of PhaseRecord
    run_dir : pathlib.Path
    series_path : pathlib.Path
        The HDF5 series (``series.xdmf`` beside it).
    resumed_from : str or None
        Checkpoint the run continued from.
    """

    state: State
    records: list[PhaseRecord]
    run_dir: Path
    series_path: Path
    resumed_from: str | None


def directory_program(
    run_dir: str | Path,
    scenario: str,
    parameters: Mapping[str, Any],
    phases: Sequence[Phase],
    initial_state: State,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    checkpoint_every: float = 500.0,
    keep: int = 3,
    tau0_seconds: float = TAU0_SECONDS,
    frame_every: float | None = None,
) -> Generator[ChunkRequest, State, RunOutcome]:
    """:func:`run_in_directory` as a program (see :class:`ChunkRequest`); same arguments
    and result."""
    run_dir = Path(run_dir)
    progress, resumed_from = None, None
    if resume:
        if not (run_dir / META_FILE).is_file():
            raise GelbotsInputError(f"{run_dir} is not a run directory (no {META_FILE})")
        state, metadata = resume_state(run_dir, initial_state)
        progress, resumed_from = metadata["progress"], metadata["path"]
        writer = open_series(run_dir / SERIES_FILE, phases[0].world, resume_time=float(state.t))
        kept = read_times(writer.path)[0]
        last = float(kept[-1]) if kept.size else -math.inf
    else:
        create_run_dir(run_dir, overwrite=overwrite)
        write_meta(run_dir, {"scenario": scenario, "parameters": dict(parameters)})
        state, last = initial_state, -math.inf
        writer = open_series(run_dir / SERIES_FILE, phases[0].world, attrs={"scenario": scenario})
    with writer:
        series = SeriesSink(
            writer,
            phases[0].world,
            interval=frame_every,
            tau0_seconds=tau0_seconds,
            last_time=last,
        )
        checkpoints = CheckpointSink(
            run_dir / CHECKPOINT_DIR,
            checkpoint_every,
            keep,
            {"scenario": scenario, "parameters": dict(parameters)},
            before_save=series.flush,
        )
        if not resume:
            series.record(float(state.t), state, engine.observe(phases[0].world, state))
        state, records = yield from phases_program(
            phases, state, numerics, sinks, series, checkpoints, stop, progress
        )
    return RunOutcome(state, records, run_dir, writer.path, resumed_from)


def run_in_directory(
    run_dir: str | Path,
    scenario: str,
    parameters: Mapping[str, Any],
    phases: Sequence[Phase],
    initial_state: State,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    checkpoint_every: float = 500.0,
    keep: int = 3,
    tau0_seconds: float = TAU0_SECONDS,
    frame_every: float | None = None,
) -> RunOutcome:
    """Run phases in a run directory: ``meta.json``, ``series.h5/.xdmf``, ``checkpoints/``.

    A new run creates the directory (:func:`gelbots.io.create_run_dir`), writes ``meta.json``
    with ``scenario`` and ``parameters`` and records the initial state as the first frame. With
    ``resume`` the newest valid checkpoint of the directory is loaded (``initial_state``
    serves as the template) and the series is continued from its time.

    Parameters
    ----------
    run_dir : path-like
    scenario : str
        Scenario name (meta.json, checkpoint metadata).
    parameters : mapping
        JSON-serialisable parameters of the scenario (meta.json, checkpoint metadata).
    phases : sequence of Phase
    initial_state : State
    numerics : Numerics
    sinks : sequence of callables
        Extra sinks (progress bar, metrics).
    stop : callable, optional
        Stop flag (:func:`interrupt_on_signals`).
    resume : bool
        Continue the run in ``run_dir`` from its newest checkpoint.
    overwrite : bool
        Replace a previous run in ``run_dir`` (new runs only).
    checkpoint_every : float
        Checkpoint period in tau0.
    keep : int
        Checkpoints kept.
    tau0_seconds : float
        Seconds per tau0 for the series.
    frame_every : float, optional
        Series frame interval in tau0 (:class:`SeriesSink` ``interval``; the end of every
        phase is always recorded); default: every observation.

    Returns
    -------
    RunOutcome

    Raises
    ------
    RunInterrupted, StepFailure
        As :func:`run_phases`.
    GelbotsInputError
        On a directory that cannot be used (not empty, nothing to resume, ...).
    """
    return drive(
        directory_program(
            run_dir,
            scenario,
            parameters,
            phases,
            initial_state,
            numerics,
            sinks,
            stop,
            resume,
            overwrite,
            checkpoint_every,
            keep,
            tau0_seconds,
            frame_every,
        )
    )


__all__ = [
    "CHECKPOINT_DIR",
    "SERIES_FIELDS",
    "SERIES_FILE",
    "TAU0_SECONDS",
    "CheckpointSink",
    "ChunkRequest",
    "InterruptFlag",
    "Phase",
    "PhaseRecord",
    "RunInterrupted",
    "RunOutcome",
    "SeriesSink",
    "advance",
    "advance_program",
    "directory_program",
    "drive",
    "interrupt_on_signals",
    "open_series",
    "phases_program",
    "resume_state",
    "run_in_directory",
    "run_phases",
    "run_request",
    "state_from_arrays",
    "state_to_arrays",
]
