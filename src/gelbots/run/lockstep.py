"""Advance many run programs together; chunks of members that share a shape run as one batch.

A run program (:class:`gelbots.run.loop.ChunkRequest`, e.g.
:func:`gelbots.scenario_run.scenario_program`) is a generator that yields a chunk request
whenever its state has to move on. :func:`drive_together` runs a list of them in rounds:

1. every unfinished program has one pending request;
2. the requests are grouped by :func:`gelbots.batch.batch_key` of their world and by their
   numerics (integrator already chosen; a world with a stimulus that does not batch well, the
   solution box of chemistry, is a group of its own:
   :attr:`gelbots.stimuli.base.Stimulus.lockstep_batches`); a group of two or more runs as one
   vmapped chunk
   (:func:`gelbots.batch.run_chunks`), a lone request on its own
   (:func:`gelbots.run.loop.run_request`);
3. every program is sent its new state and runs on (rest and failure checks, observations,
   series and checkpoints, phase changes) up to its next request, or to its end.

Members of a group may be at different times and phases: each has its own target time, and a
member that reaches it earlier is held until the group's chunk is done. A group is padded with
idle members to a power of two, so that a batch that shrinks as its members finish compiles
its chunk for a few sizes only (16, 8, 4, 2) rather than for every size. Every program sees
the states it would see alone (the same step attempts; values to round-off, docs/batching.md).
A program that raises (e.g. :class:`gelbots.engine.StepFailure`) ends with that error and
the others go on. If a batched chunk itself raises (e.g. out of device memory), its requests
are run again one by one, so that only the members whose own chunk fails see an error.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
from typing import Any

import jax

from gelbots import batch
from gelbots.engine import State
from gelbots.lattice import World
from gelbots.run.loop import ChunkRequest, run_request

LOGGER = logging.getLogger(__name__)
#: Stacked worlds kept between rounds (one per combination of member phases in use).
STACK_CACHE_SIZE = 4


@dataclass(frozen=True)
class Outcome:
    """How one program of :func:`drive_together` ended.

    Attributes
    ----------
    value : object
        Its return value (None if it raised).
    error : Exception or None
        What it raised.
    seconds : float
        Wall time from the start of :func:`drive_together` to its end, s.
    """

    value: Any
    error: Exception | None
    seconds: float


class _Stacks:
    """:func:`gelbots.batch.stack_worlds` of recent member combinations, and batch keys of
    worlds (both by identity: the cache holds the worlds, so their ids stay unique)."""

    def __init__(self) -> None:
        self._stacked: dict[tuple[int, ...], tuple[tuple[World, ...], World]] = {}
        self._keys: dict[int, tuple[World, tuple]] = {}

    def key(self, world: World) -> tuple:
        """The batch key of a world, or a key of its own where a stimulus does not batch
        well (:attr:`gelbots.stimuli.base.Stimulus.lockstep_batches`)."""
        if id(world) not in self._keys:
            alone = not all(type(s).lockstep_batches for s in world.stimuli.values())
            key = ("alone", id(world)) if alone else batch.batch_key(world)
            self._keys[id(world)] = (world, key)
        return self._keys[id(world)][1]

    def stacked(self, worlds: Sequence[World]) -> World:
        ids = tuple(id(w) for w in worlds)
        if ids not in self._stacked:
            if len(self._stacked) >= STACK_CACHE_SIZE:
                del self._stacked[next(iter(self._stacked))]
            self._stacked[ids] = (tuple(worlds), batch.stack_worlds(worlds))
        return self._stacked[ids][1]


def _one_by_one(requests: Sequence[ChunkRequest]) -> list[State | Exception]:
    results: list[State | Exception] = []
    for request in requests:
        try:
            results.append(run_request(request))
        except Exception as error:  # noqa: BLE001 - delivered to the member's program
            results.append(error)
    return results


def padded_size(count: int) -> int:
    """Batch size a group of ``count`` requests runs at: the next power of two (1 stays 1)."""
    return 1 << (count - 1).bit_length()


def _run_group(requests: Sequence[ChunkRequest], stacks: _Stacks) -> list:
    """Per request, the new state, or the exception its chunk raised."""
    if len(requests) == 1:
        return _one_by_one(requests)
    first = requests[0]
    idle = ChunkRequest(first.world, first.state, float(first.state.t), first.numerics)
    members = [*requests, *[idle] * (padded_size(len(requests)) - len(requests))]
    try:
        states = batch.run_chunks(
            stacks.stacked([r.world for r in members]),
            [r.state for r in members],
            [r.t_end for r in members],
            first.numerics,
        )
        return jax.block_until_ready(states[: len(requests)])  # device errors surface here
    except Exception as error:  # noqa: BLE001 - fall back to the members' own chunks
        LOGGER.warning(
            "batched chunk of %d members failed (%s: %s); running them one by one",
            len(requests),
            type(error).__name__,
            error,
        )
        return _one_by_one(requests)


def drive_together(programs: Sequence[Generator]) -> list[Outcome]:
    """Run programs to their ends, their chunks batched where they can share a batch.

    Parameters
    ----------
    programs : sequence of generator
        Run programs (:class:`gelbots.run.loop.ChunkRequest`), not started yet.

    Returns
    -------
    list of Outcome
        In the order of ``programs``.
    """
    started = time.perf_counter()
    outcomes: list[Outcome | None] = [None] * len(programs)
    pending: dict[int, ChunkRequest] = {}

    def resume(index: int, step: Callable[[], ChunkRequest]) -> None:
        try:
            pending[index] = step()
        except StopIteration as done:
            outcomes[index] = Outcome(done.value, None, time.perf_counter() - started)
        except Exception as error:  # noqa: BLE001 - this program failed, the others go on
            outcomes[index] = Outcome(None, error, time.perf_counter() - started)

    def deliver(program: Generator, result: State | Exception) -> ChunkRequest:
        if isinstance(result, Exception):
            return program.throw(result)
        return program.send(result)

    for index, program in enumerate(programs):
        resume(index, program.__next__)
    stacks = _Stacks()
    while pending:
        groups: dict[tuple, list[int]] = {}
        for index, request in pending.items():
            groups.setdefault((stacks.key(request.world), request.numerics), []).append(index)
        for members in groups.values():
            requests = [pending.pop(index) for index in members]
            for index, result in zip(members, _run_group(requests, stacks), strict=True):
                resume(index, lambda p=programs[index], r=result: deliver(p, r))
    return outcomes


__all__ = ["Outcome", "drive_together", "padded_size"]
