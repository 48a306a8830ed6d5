"""Stop requests: SIGINT/SIGTERM as a stop flag of the run program, and the stop it causes.

:func:`interrupt_on_signals` turns the first SIGINT or SIGTERM into an :class:`InterruptFlag`;
the run program (:mod:`gelbots.run.loop`) checks it after every compiled chunk (so within the
wall time of one chunk, ``numerics.chunk_steps`` step attempts), writes a checkpoint and the
flushed series, and raises :class:`RunInterrupted` (exit code 130 for SIGINT, 143 for
SIGTERM). A second signal, for a run that does not stop soon enough, ends the process at
once: one line on stderr says so, the exit code is 128 + signal number, and no checkpoint is
written (``--resume`` continues from the newest periodic one, as after ``kill -9``). Times
are in tau0.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Iterator, Sequence
from pathlib import Path

from gelbots.engine import State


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

    The first signal sets the flag (the run then stops cleanly after the current compiled
    chunk); a second one ends the process at once with one line on stderr and exit code
    128 + signal number (:func:`exit_now`: nothing can swallow it, and no checkpoint is
    written). The previous handlers are restored on exit. Outside the main thread no handler
    can be installed and the flag stays unset.

    Yields
    ------
    InterruptFlag
    """
    flag = InterruptFlag()

    def handler(signum, _frame):
        if flag():
            exit_now(signum)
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


def exit_now(signum: int) -> None:
    """End the process at once on a repeated signal: one line on stderr, exit 128 + signum.

    ``os._exit`` runs no Python clean-up, so no exception handler, weakref callback or
    ``finally`` can swallow the signal. Atomic writes in progress leave at most a hidden
    temporary file (removed when the run is resumed), never a damaged output.
    """
    name = signal.Signals(signum).name
    message = (
        f"stopped: second {name}: exiting at once without a checkpoint; --resume continues "
        "from the newest periodic checkpoint\n"
    )
    os.write(2, message.encode("utf-8"))
    os._exit(128 + signum)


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


__all__ = ["InterruptFlag", "RunInterrupted", "exit_now", "interrupt_on_signals"]
