"""One evaluation of a design: its scenario run, objectives and constraints (a dask task).

An evaluation runs the trial's scenario like a sweep point (:func:`gelbots.sweep.run_point`,
into ``<out>/evaluations/trial_<k>``) and reads its ``summary.json``: the stride per cycle
(``stride_mean``, Δ0, cycles 2..) and the speed (``speed_um_per_s`` × 3600, µm per hour of
simulated time). It never raises: a design that cannot be built or run (a scenario the
builders reject, inverted elements, a bot that does not fit between the plates, a collapsing
time step) or that breaks a constraint is returned infeasible with the reason.

Constraints (:class:`gelbots.design.spec.Constraints`):

* total gel volume: the reference volume of the bot, 2 |L| + |M| elements of 1 Δ0³ each
  (as prepared; every block swells alike with the temperature), within ±tolerance of the base
  bot's;
* slip: the largest |x-displacement| during a step of an end block that is anchored in it
  (cold through the step and not a block the step switches), Δ0;
* stretch: the largest principal stretch of any element against the as-prepared lattice, at
  the run's series frames (summary.json ``max_stretch``);
* plates held: the bot touches both plates in every series frame from the first gait cycle
  on (summary.json ``plates_held``);
* converged: every until-rest step came to rest (summary.json ``status``).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gelbots.errors import GelbotsInputError
from gelbots.protocol import step_events
from gelbots.scenarios import registry

#: Summary key of the run's stride metric (the gelbot headline).
STRIDE_KEY = "stride_mean"
SECONDS_PER_HOUR = 3600.0
#: The fields of an evaluation's result besides ``number`` (:func:`evaluate`): kept as the
#: trial's user attributes by the study and the columns of the evaluations table.
RESULT_FIELDS = (
    "stride",
    "speed",
    "volume",
    "slip",
    "stretch",
    "plates_held",
    "converged",
    "feasible",
    "failure",
    "wall_time",
    "run_dir",
    "key",
)


@dataclass(frozen=True)
class Task:
    """What a worker needs to evaluate one trial.

    Attributes
    ----------
    number : int
        The trial number.
    base : dict
        The base scenario data (spec overrides applied).
    source : str
        Name of the base for error lines.
    overrides : tuple of str
        The trial's ``key.path=value`` overrides.
    run_dir : pathlib.Path
        Run directory of the evaluation.
    key : str
        Content key of the resolved scenario (:func:`gelbots.sweep.scenario_key`).
    base_volume : float
        Gel volume of the base bot, Δ0³.
    volume_tolerance, max_slip, max_stretch : float or None
        The constraints (None: not checked).
    plates_held : bool
        Whether the bot must touch both plates in every frame from the first cycle on.
    converged : bool
        Whether every until-rest step must come to rest.
    """

    number: int
    base: dict
    source: str
    overrides: tuple[str, ...]
    run_dir: Path
    key: str
    base_volume: float
    volume_tolerance: float | None
    max_slip: float | None
    max_stretch: float | None
    plates_held: bool
    converged: bool


def gel_volume(cfg: registry.ScenarioConfig) -> float:
    """Reference (as-prepared) volume of a gel bot: 2 |L| + |M| elements, Δ0³."""
    table = cfg.scenario
    return float(2 * math.prod(table.end_size) + math.prod(table.middle_size))


def anchor_slip(summary: dict, cold: float) -> float:
    """Largest |x-displacement| of an anchored end block during a step, Δ0 (module docstring);
    0 without steps."""
    slips = [0.0]
    for step in summary.get("steps", []):
        switched = {event.split()[-1] for event in step_events(step["label"])}
        for block in ("L", "R"):
            if block not in switched and step["temperatures"].get(block) == cold:
                slips.append(abs(step["block_dx"][block]))
    return max(slips)


def _outcome(task: Task, started: float, **fields: Any) -> dict:
    row = {
        "number": task.number,
        "stride": math.nan,
        "speed": math.nan,
        "volume": math.nan,
        "slip": math.nan,
        "stretch": math.nan,
        "plates_held": None,
        "converged": None,
        "feasible": False,
        "failure": "",
        "wall_time": time.perf_counter() - started,
        "run_dir": str(task.run_dir),
        "key": task.key,
    }
    return row | fields


def evaluate(task: Task) -> dict:
    """Run and score one design (a dask task); never raises.

    Returns
    -------
    dict
        ``number``, ``stride`` (Δ0/cycle), ``speed`` (µm/h), ``volume`` (Δ0³), ``slip`` (Δ0),
        ``stretch`` (largest element stretch), ``plates_held``, ``converged``, ``feasible``,
        ``failure`` (the reason, "" when feasible), ``wall_time`` (s), ``run_dir`` and
        ``key``: ``number`` and :data:`RESULT_FIELDS`.
    """
    from gelbots.sweep import Point, resolved_scenario, run_point

    started = time.perf_counter()
    try:
        cfg = resolved_scenario(task.base, task.overrides, task.source)
    except GelbotsInputError as error:
        return _outcome(task, started, failure=f"invalid scenario: {error}")
    volume = gel_volume(cfg)
    if task.volume_tolerance is not None:
        low, high = (task.base_volume * (1 + s * task.volume_tolerance) for s in (-1, 1))
        if not low <= volume <= high:
            return _outcome(
                task,
                started,
                volume=volume,
                failure=f"gel volume {volume:g} Δ0³ outside [{low:g}, {high:g}]",
            )
    point = Point(task.number, {}, task.overrides, task.run_dir, task.key)
    row = run_point(task.base, task.source, point, STRIDE_KEY)
    if row["status"] == "failed":
        return _outcome(task, started, volume=volume, failure=f"run failed: {row['error']}")
    summary = json.loads((task.run_dir / "summary.json").read_text(encoding="utf-8"))
    stride = float(summary[STRIDE_KEY]) if summary[STRIDE_KEY] is not None else math.nan
    speed_si = summary.get("speed_um_per_s")
    speed = math.nan if speed_si is None else float(speed_si) * SECONDS_PER_HOUR
    slip = anchor_slip(summary, cfg.protocol.cold)
    stretch = float(summary["max_stretch"])
    held = summary["plates_held"]
    converged = summary.get("status") == registry.COMPLETE
    failures = []
    if not (math.isfinite(stride) and math.isfinite(speed)):
        failures.append("no stride measured")
    if task.max_slip is not None and slip > task.max_slip:
        failures.append(f"anchor slip {slip:.3g} Δ0 > {task.max_slip:g}")
    if task.max_stretch is not None and stretch > task.max_stretch:
        failures.append(f"element stretch {stretch:.3g} > {task.max_stretch:g}")
    if task.plates_held and not held:
        failures.append("the bot let go of a plate")
    if task.converged and not converged:
        failures.append("a step ran to its cap, not at rest")
    return _outcome(
        task,
        started,
        stride=stride,
        speed=speed,
        volume=volume,
        slip=slip,
        stretch=stretch,
        plates_held=held,
        converged=converged,
        feasible=not failures,
        failure="; ".join(failures),
    )


__all__ = ["RESULT_FIELDS", "STRIDE_KEY", "Task", "anchor_slip", "evaluate", "gel_volume"]
