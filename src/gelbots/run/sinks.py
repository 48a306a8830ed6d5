"""Sinks of the run program: series frames, exact checkpoints, the run log; state <-> arrays.

A sink is a callable ``sink(t, state, observables)`` (``observables`` from
:func:`gelbots.engine.observe`), called by the run program (:mod:`gelbots.run.loop`) after
every observation interval:

* :class:`SeriesSink` appends frames to a :class:`~gelbots.io.SeriesWriter` (HDF5 + XDMF);
* :class:`CheckpointSink` writes ``checkpoint_<step>.h5`` (the full engine state, bit for bit,
  :func:`state_to_arrays`, plus what is needed to resume);
* :class:`LogSink` logs every observation to the run log (:func:`run_log`).

Times are in tau0 (:data:`gelbots.units.TAU0_SECONDS` converts them to seconds).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

import jax.numpy as jnp
import numpy as np

from gelbots.engine import State
from gelbots.errors import GelbotsInputError
from gelbots.io import (
    DEFAULT_COMPRESSION,
    SeriesWriter,
    SolutionGrid,
    checkpoint_name,
    save_checkpoint,
)
from gelbots.io.checkpoint import CHECKPOINT_PATTERN
from gelbots.lattice import World
from gelbots.physics.chemistry import local_temperature
from gelbots.run.loop import next_on_grid
from gelbots.stimuli.chemistry import CHEMISTRY, CHEMISTRY_FIELDS, cell_fields
from gelbots.stimuli.light import LIGHT_FIELDS
from gelbots.units import TAU0_SECONDS

SERIES_FILE = "series.h5"
SERIES_FIELDS = ("phi", "p_u", "mean_stretch", "temperature", "region", "volume")
#: Element fields written too when the world has a light stimulus (:mod:`gelbots.stimuli.light`)
#: or a chemistry stimulus (:mod:`gelbots.stimuli.chemistry`).
LIGHT_SERIES_FIELDS = LIGHT_FIELDS
CHEMISTRY_SERIES_FIELDS = CHEMISTRY_FIELDS
LOG_FILE = "run.log"
LOGGER = "gelbots.run"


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


def open_series(
    path: str | Path,
    world: World,
    resume_time: float | None = None,
    flush_every: int = 200,
    attrs: Mapping[str, Any] | None = None,
    compression: str | None = DEFAULT_COMPRESSION,
) -> SeriesWriter:
    """A series writer for the gels of ``world`` (new file, or continue one on resume).

    Parameters
    ----------
    path : path-like
        The HDF5 file (the XDMF sidecar goes beside it).
    world : World
        Gives the element masks and gel names, and with a chemistry stimulus the solution
        box's grid (the series' second mesh).
    resume_time : float, optional
        Continue an existing file, dropping its frames after this time (tau0).
    flush_every : int
        Frames buffered between flushes. Every flush copies the file (atomic write), so it
        costs the size of the series; the series is also flushed before every checkpoint
        (:class:`CheckpointSink` ``before_save``), at an interrupt and at the end.
    attrs : mapping, optional
        Extra root attributes of a new file.
    compression : {"gzip", "lzf", None}
        HDF5 filter of the frames (:class:`gelbots.io.SeriesWriter`).

    Returns
    -------
    SeriesWriter
    """
    masks = [np.asarray(g.element_mask) for g in world.gels]
    names = [g.name for g in world.gels]
    common = {"gel_names": names, "flush_every": flush_every, "compression": compression}
    if resume_time is None:
        grid = None
        if CHEMISTRY in world.stimuli:
            box = world.stimuli[CHEMISTRY].box
            grid = SolutionGrid(
                tuple(float(v) for v in box.lower),
                tuple(float(v) for v in box.spacing),
                tuple(box.shape),
            )
        return SeriesWriter(path, masks, attrs=attrs, solution_grid=grid, **common)
    return SeriesWriter(path, masks, mode="a", resume_time=resume_time, **common)


class SeriesSink:
    """Sink that appends frames to a series writer at a chosen cadence.

    Every frame holds the node positions (Delta0) and node velocities (Delta0/tau0), and per
    element ``phi``, ``p_u`` (unfolded fraction), ``mean_stretch`` (lam_bar = (I1/3)^1/2),
    ``temperature`` (°C; the local temperature, with the reaction's heating), ``region``
    (world region index, :attr:`World.region_names`) and ``volume`` (Delta0^3), and with a light stimulus ``light`` (local intensity) and ``Z``
    (hydrophobic chromophore fraction), with a chemistry stimulus ``reagent`` (in the solvent),
    ``heating`` (K) and, with a signal, ``signal``, and the solution box's cell fields
    (:func:`gelbots.stimuli.chemistry.cell_fields`) on its own grid; its time in tau0 and in
    seconds (``t * tau0_seconds``).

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
        Seconds per tau0 (:data:`gelbots.units.TAU0_SECONDS`).
    last_time : float
        Time of the last frame already in the file (tau0; when continuing a series): frames
        at or before it are skipped.
    node_aux : mapping of str to str
        More node fields: series name -> key of the observables' ``aux`` dict (the world's
        ``node_velocity`` hook), whose value holds one array (Nx+1, Ny+1, Nz+1) per gel, e.g.
        ``{"plate_load": "normal_force"}`` for the plate hooks of :mod:`gelbots.contact`.
    """

    def __init__(
        self,
        writer: SeriesWriter,
        world: World,
        every: int = 1,
        interval: float | None = None,
        tau0_seconds: float = TAU0_SECONDS,
        last_time: float = -math.inf,
        node_aux: Mapping[str, str] = MappingProxyType({}),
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
        self._chemistry = world.stimuli.get(CHEMISTRY)
        self._calls = 0
        self._due = -math.inf
        self._last = float(last_time)
        self.node_aux = dict(node_aux)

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
                    "temperature": local_temperature(gel),  # chemistry eq. 5
                    "region": region,
                    "volume": gel["volume"],
                }
                | {
                    name: gel[name]
                    for name in LIGHT_SERIES_FIELDS + CHEMISTRY_SERIES_FIELDS
                    if name in gel
                }
            )
        aux = observables["aux"]
        nodes = [
            {"velocity": np.asarray(v)}
            | {name: np.asarray(aux[key][g]) for name, key in self.node_aux.items()}
            for g, v in enumerate(state.velocities)
        ]
        box = None
        if self._chemistry is not None:
            box = cell_fields(self._chemistry, state.stimulus_state[CHEMISTRY])
        self.writer.append(
            t,
            [np.asarray(x) for x in state.positions],
            fields,
            nodes,
            time_seconds=t * self.tau0_seconds,
            solution_fields=box,
        )
        self._last = t
        if self.interval is not None:
            self._due = next_on_grid(t, 0.0, self.interval)

    def flush(self) -> None:
        """Write the buffered frames to disk."""
        self.writer.flush()


class CheckpointSink:
    """Sink that writes exact checkpoints of the engine state every ``interval`` tau0.

    Files are ``<directory>/checkpoint_<steps>.h5`` (``steps`` = accepted steps of the state,
    :func:`gelbots.io.checkpoint_name`); only the newest ``keep`` are kept. Each holds
    :func:`state_to_arrays` and the metadata ``{**metadata, "t": t, "steps": steps,
    "reason": ..., "progress": progress}``, where ``progress`` is set by the caller (e.g.
    :func:`gelbots.run.loop.run_phases`: phase index, phase start, finished steps) before the
    state moves on.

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
            self._due = next_on_grid(t, 0.0, self.interval)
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


class LogSink:
    """Sink that logs every observation (time, steps, dt, largest speed) at level INFO.

    Parameters
    ----------
    logger : logging.Logger
        E.g. the run log of :func:`run_log`.
    """

    def __init__(self, logger: logging.Logger) -> None:
        self.logger = logger

    def __call__(self, t: float, state: State, observables: Mapping[str, Any]) -> None:
        """Log one line: t (tau0), accepted and rejected steps, dt (tau0), max speed (Delta0/tau0)."""
        self.logger.info(
            "t = %.6g tau0, steps %d (%d rejected), dt %.4g, max speed %.3g",
            t,
            int(state.steps),
            int(state.rejections),
            float(state.dt),
            float(observables["max_speed"]),
        )


class StabilitySink:
    """Sink that counts observations at which the next step exceeds the stability estimate.

    The step about to be taken is ``min(dt, dt_max)``, capped at ``safety * dt_stable`` when
    the safety is on (docs/model.md §4.6); with ``safety = "off"`` (or a safety above 1) it
    can exceed the estimate ``dt_stable``, and forward Euler may then oscillate or drift
    without any guard noticing. Such a trajectory is kept, with a warning (:meth:`summary`).

    Parameters
    ----------
    numerics : Numerics
        The run's time stepping (``dt_max``, ``safety``).
    """

    def __init__(self, numerics) -> None:
        self.numerics = numerics
        self.observations = 0
        self.over = 0
        self.worst = 0.0

    def __call__(self, t: float, state: State, observables: Mapping[str, Any]) -> None:
        """Compare the next step with the stability estimate at this state."""
        stable = float(state.dt_stable)
        step = min(float(state.dt), self.numerics.dt_max)
        if self.numerics.safety is not None:
            step = min(step, self.numerics.safety * stable)
        self.observations += 1
        if step > stable:
            self.over += 1
            self.worst = max(self.worst, step / stable)

    def warning(self) -> str | None:
        """One line when steps exceeded the estimate, else None."""
        if not self.over:
            return None
        return (
            f"{self.over} of {self.observations} observed steps exceeded the stability estimate "
            f"(up to {self.worst:.3g} x dt_stable, numerics.safety = "
            f"{'off' if self.numerics.safety is None else self.numerics.safety}): the trajectory "
            "may oscillate; set numerics.safety = 1 (the default) to keep steps stable"
        )

    def summary(self) -> dict[str, Any]:
        """``{"observations", "over_estimate", "max_ratio", "warning"}`` for summary.json."""
        return {
            "observations": self.observations,
            "over_estimate": self.over,
            "max_ratio": self.worst,
            "warning": self.warning(),
        }


@contextlib.contextmanager
def run_log(run_dir: str | Path) -> Iterator[logging.Logger]:
    """A logger that appends to ``<run_dir>/run.log`` for the duration of the block.

    The logger (``gelbots.run.<run_dir>``) does not propagate to the root logger; its file
    handler is removed and closed on exit.

    Yields
    ------
    logging.Logger
    """
    run_dir = Path(run_dir)
    logger = logging.getLogger(f"{LOGGER}.{run_dir.resolve()}")
    logger.setLevel(logging.INFO)
    logger.propagate = False
    handler = logging.FileHandler(run_dir / LOG_FILE, delay=True, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    try:
        yield logger
    finally:
        logger.removeHandler(handler)
        handler.close()


__all__ = [
    "LOG_FILE",
    "LOGGER",
    "CHEMISTRY_SERIES_FIELDS",
    "LIGHT_SERIES_FIELDS",
    "SERIES_FIELDS",
    "SERIES_FILE",
    "CheckpointSink",
    "LogSink",
    "SeriesSink",
    "StabilitySink",
    "open_series",
    "run_log",
    "state_from_arrays",
    "state_to_arrays",
]
