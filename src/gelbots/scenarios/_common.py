"""What the 3D scenarios (:mod:`.free_swelling`, :mod:`.pattern`) share: input checks, running
a spec's phases in a run directory, the run statistics and the summary file."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from gelbots.engine import Numerics
from gelbots.io import write_json
from gelbots.run.directory import CHECKPOINT_DIR, RunOutcome, run_in_directory

SUMMARY_FILE = "summary.json"


def run_spec(
    scenario: str,
    spec,
    setup,
    run_dir: str | Path,
    numerics: Numerics,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> RunOutcome:
    """:func:`gelbots.run.directory.run_in_directory` for a built scenario (``setup.phases`` from
    ``setup.initial_state``), with the spec's parameters, checkpoint, frame and tau0 settings."""
    return run_in_directory(
        run_dir,
        scenario,
        spec.parameters(),
        setup.phases,
        setup.initial_state,
        numerics,
        sinks=sinks,
        stop=stop,
        resume=resume,
        overwrite=overwrite,
        checkpoint_every=spec.checkpoint_every,
        tau0_seconds=spec.tau0_seconds,
        frame_every=spec.frame_every,
    )


def run_statistics(outcome: RunOutcome, tau0_seconds: float) -> dict[str, Any]:
    """The summary's run statistics: final time (tau0 and s), steps, rejections, phases and
    the checkpoint the run resumed from."""
    state = outcome.state
    t = float(state.t)
    return {
        "t_final": t,
        "t_final_seconds": t * tau0_seconds,
        "steps": int(state.steps),
        "rejections": int(state.rejections),
        "phases": [r.to_dict() for r in outcome.records],
        "resumed_from": outcome.resumed_from,
    }


def write_summary(
    outcome: RunOutcome, summary: Mapping[str, Any], **figures: str
) -> dict[str, Any]:
    """``summary`` with its ``files`` (series, xdmf, ``figures``, checkpoints), written to
    ``summary.json`` of the run directory.

    Returns
    -------
    dict
        The summary written.
    """
    files = {"series": "series.h5", "xdmf": "series.xdmf", **figures}
    summary = dict(summary) | {"files": files | {"checkpoints": CHECKPOINT_DIR}}
    write_json(outcome.run_dir / SUMMARY_FILE, summary)
    return summary
