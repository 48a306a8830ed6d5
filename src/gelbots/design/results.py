"""The outputs of a design study: the evaluations table, the best design as a scenario file,
and the figures.

* ``evaluations.csv``, ``evaluations.parquet``: one row per trial: ``trial``, ``state``
  ("complete", "interrupted" for a trial killed while running, "running"), one column per
  variable, ``stride`` (Δ0/cycle), ``speed`` (µm/h), ``volume`` (Δ0³), ``slip`` (Δ0),
  ``stretch`` (the largest element stretch), ``plates_held``, ``converged``, ``feasible``,
  ``failure`` (the reason), ``wall_time`` (s), ``run_dir``, ``key`` (the content key of the
  resolved scenario; these are :data:`gelbots.design.evaluation.RESULT_FIELDS`), ``reused``
  and ``baseline``;
* ``best.toml``: the base scenario with the spec's and the best trial's overrides: ``gelbots
  run best.toml`` replays the best evaluation (the same scenario, so the same objective);
* ``history.png`` (the first objective against the evaluation, and the best so far),
  ``parallel.png`` (parallel coordinates of the feasible designs), ``pareto.png`` (stride
  against speed, with both objectives), ``gait.png`` (side views of a cycle of the best bot
  beside the base bot, when both ran) and ``walk.png`` (their centroids against time).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from gelbots import config
from gelbots.design.evaluation import RESULT_FIELDS
from gelbots.design.spec import OBJECTIVE_UNITS, Design
from gelbots.io.atomic import atomic_path, atomic_write_text

EVALUATIONS_CSV = "evaluations.csv"
EVALUATIONS_PARQUET = "evaluations.parquet"
BEST_FILE = "best.toml"


def evaluations_table(study, design: Design):
    """One row per trial of the study (see the module docstring), in trial order."""
    import pandas as pd

    rows = []
    for trial in study.get_trials(deepcopy=False):
        attrs = trial.user_attrs
        state = trial.state.name.lower()
        if state == "fail" and attrs.get("failure") == "interrupted":
            state = "interrupted"
        row = {"trial": trial.number, "state": state}
        row.update({name: trial.params.get(name) for name in design.names})
        row.update({name: attrs.get(name) for name in RESULT_FIELDS})
        row["failure"] = row["failure"] or ""
        row["reused"] = bool(attrs.get("reused", False))
        row["baseline"] = bool(attrs.get("baseline", False))
        rows.append(row)
    table = pd.DataFrame(rows)
    for name in ("stride", "speed", "volume", "slip", "stretch", "wall_time"):
        if name in table:
            table[name] = pd.to_numeric(table[name], errors="coerce")
    return table


def best_row(table, design: Design):
    """The finished feasible trial with the largest first objective (a row), or None."""
    if table.empty:
        return None
    done = table[(table["state"] == "complete") & (table["feasible"] == True)]  # noqa: E712
    if done.empty:
        return None
    return done.loc[done[design.spec.objectives()[0]].idxmax()]


def best_scenario(design: Design, row) -> dict:
    """The scenario data of a trial: the base (spec overrides applied) and its overrides."""
    data = copy.deepcopy(design.base)
    for text in design.overrides({name: _python(row[name]) for name in design.names}):
        config.apply_override(data, text)
    return data


def _python(value):
    return value.item() if isinstance(value, np.generic) else value


def write_best(design: Design, row) -> Path:
    """``best.toml``: the best trial's scenario, headed by a comment with its objectives."""
    objectives = ", ".join(f"{o} {row[o]:.6g} {OBJECTIVE_UNITS[o]}" for o in ("stride", "speed"))
    header = (
        f"# Best design of {design.source} (gelbots design): trial {int(row['trial'])}, "
        f"{objectives}.\n# `gelbots run` on this file replays that evaluation.\n"
    )
    path = design.out / BEST_FILE
    atomic_write_text(path, header + config.to_toml(best_scenario(design, row)))
    return path


def write_tables(design: Design, table) -> None:
    """``evaluations.csv`` and ``evaluations.parquet``, atomically."""
    with atomic_path(design.out / EVALUATIONS_CSV) as path:
        table.to_csv(path, index=False)
    parquet = table.copy()
    for column in ("plates_held", "converged", "feasible", "failure", "run_dir", "key"):
        parquet[column] = parquet[column].astype(
            "string" if column in ("failure", "run_dir", "key") else "boolean"
        )
    with atomic_path(design.out / EVALUATIONS_PARQUET) as path:
        parquet.to_parquet(path, index=False)


def pareto_front(stride, speed) -> np.ndarray:
    """Whether each design is on the Pareto front of (stride, speed), both maximised."""
    points = np.column_stack([stride, speed])
    return np.array(
        [not np.any(np.all(points >= p, axis=1) & np.any(points > p, axis=1)) for p in points],
        dtype=bool,
    )


def _run_views(run_dir: Path, label: str):
    """(WalkRun, gait snapshots of cycle 1) of a finished evaluation's run directory."""
    from gelbots import analysis
    from gelbots.io import read_frames
    from gelbots.plotting.walk import WalkRun, gait_snapshots
    from gelbots.run.loop import StepRecord
    from gelbots.scenario_run import SUMMARY_FILE, load_run_config
    from gelbots.scenarios.gelbot import bot_gel, build_gelbot

    cfg = load_run_config(run_dir).resolved()
    bot = cfg.scenario.design(cfg.resolved_protocol(), cfg.plates, cfg.model.strand, cfg.light)
    gel = bot_gel(bot)
    layout = analysis.GelLayout(
        np.asarray(gel.element_mask), np.asarray(gel.region_id), gel.region_names
    )
    frames = list(read_frames(run_dir / "series.h5", ("p_u",)))
    times = np.array([f.time for f in frames])
    positions = np.nan_to_num(np.stack([f.gels[0].positions for f in frames]))
    summary = json.loads((run_dir / SUMMARY_FILE).read_text(encoding="utf-8"))
    steps = [StepRecord.from_dict(s).interval() for s in summary["protocol_steps"]]
    x = analysis.bot_centroid(positions, layout)[:, 0]
    _, _, info = build_gelbot(bot)
    shading = np.stack([f.gels[0].element_fields["p_u"] for f in frames]) if bot.has_loops else None
    snaps = gait_snapshots(
        times, positions, layout, steps, bottom_z=info.bottom_z, top_z=info.top_z, shading=shading
    )
    return WalkRun(label, times, x, tuple(steps)), snaps


def write_figures(design: Design, table) -> list[Path]:
    """history.png, parallel.png, pareto.png (both objectives) and the gait figures of the
    best and the base bot (when both ran with a series); the written paths."""
    from gelbots.plotting.design import (
        history_figure,
        parallel_figure,
        pareto_figure,
        plot_figure,
    )
    from gelbots.plotting.walk import plot_gait, plot_walk

    out, written = design.out, []
    done = table[table["state"] == "complete"]
    if done.empty:
        return written
    objective = design.spec.objectives()[0]
    label = f"{objective} ({OBJECTIVE_UNITS[objective]})"
    feasible = done["feasible"].fillna(False).astype(bool).to_numpy()
    values = done[objective].to_numpy(dtype=float)
    fig = history_figure(
        done["trial"].to_numpy(), np.where(feasible, values, np.nan), feasible, label
    )
    written.append(plot_figure(out / "history.png", fig))
    good = done[feasible]
    if len(good) >= 2:
        columns = {n: good[n].astype(float).to_numpy() for n in design.names}
        written.append(
            plot_figure(out / "parallel.png", parallel_figure(columns, good[objective], label))
        )
        if len(design.spec.objectives()) == 2:
            front = pareto_front(good["stride"].to_numpy(), good["speed"].to_numpy())
            fig = pareto_figure(good["stride"], good["speed"], front)
            written.append(plot_figure(out / "pareto.png", fig))
    best = best_row(table, design)
    base = done[done["baseline"]]
    if best is not None and not base.empty and not bool(best["baseline"]):
        try:
            best_walk, best_snaps = _run_views(
                Path(best["run_dir"]), f"best (trial {int(best['trial'])})"
            )
            base_walk, base_snaps = _run_views(Path(base.iloc[0]["run_dir"]), "base bot")
        except (OSError, KeyError, ValueError):
            return written  # a run directory without its series (removed, or reused elsewhere)
        written.append(plot_walk(out / "walk.png", [base_walk, best_walk]))
        written.append(
            plot_gait(out / "gait.png", {"base bot": base_snaps, best_walk.label: best_snaps})
        )
    return written


__all__ = [
    "BEST_FILE",
    "EVALUATIONS_CSV",
    "EVALUATIONS_PARQUET",
    "best_row",
    "best_scenario",
    "evaluations_table",
    "pareto_front",
    "write_best",
    "write_figures",
    "write_tables",
]
