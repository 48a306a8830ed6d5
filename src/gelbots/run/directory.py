"""Run directories: a run program with its series, checkpoints and ``meta.json``; resume.

:func:`run_in_directory` runs phases (:mod:`gelbots.run.loop`) in a run directory::

    <run_dir>/meta.json          provenance, scenario name and parameters (io.write_meta)
    <run_dir>/series.h5, .xdmf   frames (gelbots.run.sinks.SeriesSink)
    <run_dir>/checkpoints/       checkpoint_<steps>.h5 (gelbots.run.sinks.CheckpointSink)

The stop flag (:func:`gelbots.run.signals.interrupt_on_signals`) ends the run between two
intervals: a checkpoint and the flushed series are written, then
:class:`~gelbots.run.signals.RunInterrupted` is raised. A numerical failure
(:class:`gelbots.engine.StepFailure`) writes a checkpoint of the last good state and flushes the
series, then re-raises. All files are written atomically, so no file is ever half-written.

Resuming (``resume=True``, :func:`resume_state`) from the newest checkpoint continues
bit-identically to an uninterrupted run on the same machine, also after a ``kill -9``: the state
holds everything the step needs (positions, velocities, p_U, dt, step counters), and the
observation grid depends only on the phase start stored with the checkpoint. Resuming a
complete run runs nothing and returns its outcome again. Resuming first removes the hidden
temporary files (``.<name>.<random>.tmp``) that a killed atomic write may have left in the
directory and its checkpoints.

Every run also logs progress lines (time reached, fraction done, ETA) on the logger
``gelbots.progress`` at INFO (:mod:`gelbots.run.progress`; shown by the command line when its
output is not a terminal, opt-in in Python with ``logging.basicConfig(level=logging.INFO)``).

Times are in tau0.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from gelbots import engine
from gelbots.engine import Numerics, State
from gelbots.errors import GelbotsInputError
from gelbots.io import (
    DEFAULT_COMPRESSION,
    create_run_dir,
    latest_checkpoint,
    load_checkpoint,
    read_times,
    remove_stale_temporaries_in,
    write_meta,
)
from gelbots.io.run_dir import META_FILE
from gelbots.run.loop import ChunkRequest, Phase, StepRecord, drive, phases_program
from gelbots.run.progress import ProgressLog
from gelbots.run.sinks import (
    SERIES_FILE,
    CheckpointSink,
    SeriesSink,
    open_series,
    state_from_arrays,
)
from gelbots.units import TAU0_SECONDS

CHECKPOINT_DIR = "checkpoints"


def resume_state(run_dir: str | Path, template: State) -> tuple[State, dict[str, Any]]:
    """The state and metadata of the newest valid checkpoint of a run directory.

    Parameters
    ----------
    run_dir : path-like
        Run directory (checkpoints in ``<run_dir>/checkpoints``).
    template : State
        A state of the same world (see :func:`gelbots.run.sinks.state_from_arrays`).

    Returns
    -------
    state : State
    metadata : dict
        As written by :class:`~gelbots.run.sinks.CheckpointSink` (``t``, ``steps``,
        ``reason``, ``progress``, ...), plus ``path``: the checkpoint file.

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


@dataclass(frozen=True)
class RunOutcome:
    """Result of :func:`run_in_directory`.

    Attributes
    ----------
    state : State
        Final state.
    records : list of StepRecord
        One per phase.
    run_dir : pathlib.Path
    series_path : pathlib.Path
        The HDF5 series (``series.xdmf`` beside it).
    resumed_from : str or None
        Checkpoint the run continued from.
    """

    state: State
    records: list[StepRecord]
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
    node_aux: Mapping[str, str] = MappingProxyType({}),
    on_step_end: Callable[[StepRecord, State], Any] | None = None,
    compression: str | None = DEFAULT_COMPRESSION,
) -> Generator[ChunkRequest, State, RunOutcome]:
    """:func:`run_in_directory` as a program (see :class:`gelbots.run.loop.ChunkRequest`);
    same arguments and result."""
    run_dir = Path(run_dir)
    progress, resumed_from = None, None
    if resume:
        if not (run_dir / META_FILE).is_file():
            raise GelbotsInputError(f"{run_dir} is not a run directory (no {META_FILE})")
        for directory in (run_dir, run_dir / CHECKPOINT_DIR):  # what a kill left behind
            remove_stale_temporaries_in(directory)
        state, metadata = resume_state(run_dir, initial_state)
        progress, resumed_from = metadata["progress"], metadata["path"]
        writer = open_series(
            run_dir / SERIES_FILE,
            phases[0].world,
            resume_time=float(state.t),
            compression=compression,
        )
        kept = read_times(writer.path)[0]
        last = float(kept[-1]) if kept.size else -math.inf
    else:
        create_run_dir(run_dir, overwrite=overwrite)
        write_meta(run_dir, {"scenario": scenario, "parameters": dict(parameters)})
        state, last = initial_state, -math.inf
        writer = open_series(
            run_dir / SERIES_FILE,
            phases[0].world,
            attrs={"scenario": scenario},
            compression=compression,
        )
    with writer:
        series = SeriesSink(
            writer,
            phases[0].world,
            interval=frame_every,
            tau0_seconds=tau0_seconds,
            last_time=last,
            node_aux=node_aux,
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
        where = progress or {"phase": 0, "phase_start": float(state.t)}
        progress_log = ProgressLog(
            str(run_dir), [p.duration for p in phases], where["phase"], where["phase_start"]
        )

        def step_end(record: StepRecord, state: State) -> None:
            progress_log.step_end(record, state)
            if on_step_end is not None:
                on_step_end(record, state)

        state, records = yield from phases_program(
            phases,
            state,
            numerics,
            (*sinks, progress_log),
            series,
            checkpoints,
            stop,
            progress,
            step_end,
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
    node_aux: Mapping[str, str] = MappingProxyType({}),
    on_step_end: Callable[[StepRecord, State], Any] | None = None,
    compression: str | None = DEFAULT_COMPRESSION,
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
        Extra sinks (progress bar, metrics, log).
    stop : callable, optional
        Stop flag (:func:`gelbots.run.signals.interrupt_on_signals`).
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
        Series frame interval in tau0 (:class:`~gelbots.run.sinks.SeriesSink` ``interval``;
        the end of every phase is always recorded); default: every observation.
    node_aux : mapping of str to str
        More node fields of the series (:class:`~gelbots.run.sinks.SeriesSink`).
    on_step_end : callable, optional
        ``on_step_end(record, state)`` after every phase (:func:`gelbots.run.loop.run_phases`).
    compression : {"gzip", "lzf", None}
        HDF5 filter of the series frames (:class:`gelbots.io.SeriesWriter`).

    Returns
    -------
    RunOutcome

    Raises
    ------
    RunInterrupted, StepFailure
        As :func:`gelbots.run.loop.run_phases`.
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
            node_aux,
            on_step_end,
            compression,
        )
    )


__all__ = [
    "CHECKPOINT_DIR",
    "RunOutcome",
    "directory_program",
    "resume_state",
    "run_in_directory",
]
