"""Progress lines of a run: every run in a run directory logs, every :data:`LOG_EVERY_S`
seconds of wall time, the simulated time reached, the fraction done and an ETA on the logger
:data:`PROGRESS_LOGGER` at level INFO.

Python's logging drops INFO by default, so the lines are opt-in: the command line shows them
on stderr when stderr is not a terminal (CI, nohup; a terminal gets a progress bar), and a
Python user sees them after ``logging.basicConfig(level=logging.INFO)``.

The fraction done counts the phases (protocol steps) of the run: finished phases count 1,
the running one its elapsed share of its longest duration (its cap for an until-rest step,
which usually ends earlier, so the fraction moves in jumps and the ETA is an upper estimate).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

#: Logger of the progress lines.
PROGRESS_LOGGER = "gelbots.progress"
#: Wall seconds between two progress lines of a run.
LOG_EVERY_S = 10.0


def format_duration(seconds: float) -> str:
    """``75`` -> ``"1 min 15 s"``; hours above an hour, ``"?"`` when not finite."""
    if not math.isfinite(seconds):
        return "?"
    seconds = max(seconds, 0.0)
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds // 60:.0f} min {seconds % 60:02.0f} s"
    return f"{seconds // 3600:.0f} h {seconds % 3600 // 60:02.0f} min"


class ProgressLog:
    """Progress lines of one run; a sink plus a step-end hook.

    Parameters
    ----------
    label : str
        Name of the run in the lines (e.g. its run directory).
    durations : sequence of float
        Longest duration of every phase, tau0.
    phase : int
        Index of the phase the run starts in (later than 0 on a resume).
    phase_start : float
        Start time of that phase, tau0.
    every_s : float, optional
        Wall seconds between lines (default :data:`LOG_EVERY_S`).
    clock : callable
        Wall clock in seconds (``time.monotonic``; a test passes its own).
    logger : logging.Logger, optional
        Default: :data:`PROGRESS_LOGGER`.
    """

    def __init__(
        self,
        label: str,
        durations: Sequence[float],
        phase: int = 0,
        phase_start: float = 0.0,
        every_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        logger: logging.Logger | None = None,
    ) -> None:
        self.label = label
        self.durations = [float(d) for d in durations]
        self.phase, self.phase_start = int(phase), float(phase_start)
        self.every_s = LOG_EVERY_S if every_s is None else every_s
        self.clock = clock
        self.logger = logger or logging.getLogger(PROGRESS_LOGGER)
        self.started = clock()
        self.last_line = self.started
        self.start_fraction: float | None = None

    def fraction(self, t: float) -> float:
        """Fraction of the run done at simulated time ``t`` (tau0), in [0, 1]."""
        n = len(self.durations)
        if n == 0 or self.phase >= n:
            return 1.0
        duration = self.durations[self.phase]
        within = min(1.0, (t - self.phase_start) / duration) if duration > 0 else 1.0
        return (self.phase + max(within, 0.0)) / n

    def line(self, t: float) -> str:
        """The progress line at time ``t``: time reached, fraction, elapsed, ETA."""
        done = self.fraction(t)
        start = self.start_fraction if self.start_fraction is not None else 0.0
        elapsed = self.clock() - self.started
        rate = (done - start) / elapsed if elapsed > 0 else 0.0
        eta = (1.0 - done) / rate if rate > 0 else math.inf
        step = min(self.phase + 1, len(self.durations))
        return (
            f"{self.label}: t = {t:.6g} tau0, step {step}/{len(self.durations)}, "
            f"{100 * done:.0f} % done, {format_duration(elapsed)} elapsed, "
            f"ETA {format_duration(eta)}"
        )

    def __call__(self, t: float, state: Any, observables: Mapping[str, Any]) -> None:
        """Sink: log a line when :attr:`every_s` wall seconds have passed since the last."""
        if self.start_fraction is None:
            self.start_fraction = self.fraction(t)
        now = self.clock()
        if now - self.last_line >= self.every_s:
            self.last_line = now
            self.logger.info(self.line(t))

    def step_end(self, record: Any, state: Any) -> None:
        """Step-end hook: the next phase starts at the end of ``record`` (a StepRecord)."""
        self.phase, self.phase_start = record.index + 1, float(record.t_end)


__all__ = ["LOG_EVERY_S", "PROGRESS_LOGGER", "ProgressLog", "format_duration"]
