"""Automatic design of gel bots (``gelbots design``, docs/design.md): which bot walks best?

A design spec (:mod:`gelbots.design.spec`) names a base bot, the objective (stride per cycle
or speed), constraints, bounded design variables (:mod:`gelbots.design.variables`) and a
budget; :func:`run_design` runs an Optuna study of scenario runs on dask
(:mod:`gelbots.design.study`, :mod:`gelbots.design.evaluation`), resumable after any
interruption, and writes the evaluations, the best design as a scenario file and the figures
(:mod:`gelbots.design.results`); :mod:`gelbots.design.gradient` differentiates the stride
and the speed through the gait (forward mode), and :mod:`gelbots.design.refine` uses it to
refine the best design.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gelbots.design.spec import Design, DesignSpec, load_design


@dataclass(frozen=True)
class DesignResult:
    """What :func:`run_design` gives back.

    Attributes
    ----------
    design : Design
    table : pandas.DataFrame
        One row per trial (:func:`gelbots.design.results.evaluations_table`).
    best : pandas.Series or None
        The best feasible trial's row.
    best_file : pathlib.Path or None
        ``best.toml``.
    ran : int
        Evaluations run by this call.
    figures : list of pathlib.Path
    refinement : gelbots.design.refine.Refinement or None
        The gradient refinement of the best design (with ``refine`` steps).
    """

    design: Design
    table: Any
    best: Any
    best_file: Path | None
    ran: int
    figures: list
    refinement: Any = None


def run_design(
    spec: str | Path | Design,
    out: str | Path | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    budget: int | None = None,
    refine: int = 0,
) -> DesignResult:
    """Run (or continue) a design study and write its outputs.

    Parameters
    ----------
    spec : path-like or Design
        A design spec file, or one loaded by :func:`load_design`.
    out : path-like, optional
        Study directory for a spec file (default ``gelbots-out/<stem>``).
    scheduler : str, optional
        A running dask scheduler's address; default a local cluster.
    workers : int, optional
        Evaluations at once (default the spec's).
    budget : int, optional
        Finished evaluations in all (default the spec's ``budget.evaluations``).
    refine : int
        Projected gradient steps from the best design on the differentiable path
        (:func:`gelbots.design.refine.refine`; ``refined.toml``); 0 = none.

    Returns
    -------
    DesignResult
    """
    from gelbots.design.results import (
        best_row,
        evaluations_table,
        write_best,
        write_figures,
        write_tables,
    )
    from gelbots.design.study import run_study

    design = spec if isinstance(spec, Design) else load_design(spec, out)
    run = run_study(design, scheduler, workers, budget)
    table = evaluations_table(run.study, design)
    write_tables(design, table)
    best = best_row(table, design)
    best_file = None if best is None else write_best(design, best)
    figures = write_figures(design, table)
    refinement = None
    if refine > 0 and best is not None:
        from gelbots.design.refine import refine as refine_best

        refinement = refine_best(design, best, refine)
    return DesignResult(design, table, best, best_file, run.ran, figures, refinement)


__all__ = ["Design", "DesignResult", "DesignSpec", "load_design", "run_design"]
