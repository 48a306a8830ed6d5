"""The design study: Optuna ask/tell over dask evaluations, resumable after ``kill -9``.

The study lives in an Optuna RDB storage, by default the embedded SQLite file
``<out>/study.db`` (a URL in the spec's ``storage`` for a database server on a cluster).
Every evaluation is asked for (:meth:`optuna.Study.ask` with the spec's distributions), run as
a dask task (:func:`gelbots.design.evaluation.evaluate`, on the client of
:func:`gelbots.sweep.dask_client`) and told as soon as it ends, so the storage always holds
every finished evaluation. Running the same command again continues the study:

* finished trials are kept and count towards the budget (``budget.evaluations`` finished
  evaluations in all); none is run again;
* a trial that was running when the previous call was killed is marked failed
  ("interrupted") and its parameters are queued again, so it is re-run once and counted once;
* a trial whose resolved scenario equals that of a finished trial (the same content key,
  :func:`gelbots.sweep.scenario_key`: integer and binary variables repeat) takes that trial's
  result without running ("reused").

An infeasible design (:mod:`gelbots.design.evaluation`) is told the value :data:`PENALTY`
for every objective (the samplers rank trials, so it is simply the worst) and keeps its
reason; it never stops the study.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

from gelbots.design.evaluation import RESULT_FIELDS, Task, evaluate, gel_volume
from gelbots.design.spec import OBJECTIVE_UNITS, Design
from gelbots.design.variables import VARIABLES, trial_values
from gelbots.errors import GelbotsInputError
from gelbots.io import require_writable

STUDY_NAME = "design"
STORAGE_FILE = "study.db"
#: Directory of the evaluations' run directories, inside the study directory.
EVALUATIONS_DIR = "evaluations"
#: JAX persistent compilation cache of the workers, inside the study directory.
COMPILE_CACHE_DIR = "jax-cache"
#: Shortest compilation (s) that the workers' cache keeps.
CACHE_MIN_COMPILE_TIME = 0.5
#: Objective value told for an infeasible design (every objective is maximised).
PENALTY = -1e9


class CompilationCache(WorkerPlugin):
    """Dask worker plugin: a JAX persistent compilation cache in ``directory`` for the
    worker's process (unless its ``JAX_COMPILATION_CACHE_DIR`` names one), kept for
    compilations of at least :data:`CACHE_MIN_COMPILE_TIME` s. It acts on the workers only,
    local or on a cluster (a shared directory there), never on the calling process."""

    name = "gelbots-compilation-cache"

    def __init__(self, directory: str) -> None:
        self.directory = directory

    def setup(self, worker) -> None:
        """Set the cache of the worker's JAX (dask calls it when the plugin is registered)."""
        if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
            return
        import jax

        jax.config.update("jax_compilation_cache_dir", self.directory)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_TIME)


def storage_url(design: Design) -> str:
    """The spec's RDB URL, or the SQLite file ``<out>/study.db``."""
    if design.spec.storage is not None:
        return design.spec.storage
    return f"sqlite:///{(design.out / STORAGE_FILE).resolve()}"


def distributions(design: Design) -> dict:
    """Optuna distributions of the variables (int, float, {False, True}, or an option index)."""
    import optuna.distributions as dist

    result = {}
    for name, bounds in design.spec.variables.items():
        kind = VARIABLES[name].kind
        if kind == "binary":
            result[name] = dist.CategoricalDistribution([False, True])
        elif kind == "choice":
            result[name] = dist.CategoricalDistribution(list(range(VARIABLES[name].choices)))
        elif kind == "int":
            result[name] = dist.IntDistribution(bounds.low, bounds.high, log=design.log_scale(name))
        else:
            result[name] = dist.FloatDistribution(
                float(bounds.low), float(bounds.high), log=design.log_scale(name)
            )
    return result


def make_sampler(design: Design, seed: int):
    """The spec's sampler: TPE (multivariate, constant-liar for parallel asks) or CMA-ES."""
    import optuna

    if design.spec.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)


def open_study(design: Design):
    """Create or load the study of a design directory and recover it from a killed call.

    Trials left running are marked failed ("interrupted") and their parameters queued again.
    On a new study the base bot is queued first when ``baseline`` is set and its values lie
    within the bounds. The sampler is seeded with the spec's seed plus the number of trials
    so far, so a continued study does not propose its first points again.
    """
    import optuna
    from optuna.trial import TrialState

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        design.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = (error.strerror or str(error)).lower()
        raise GelbotsInputError(
            f"design directory {design.out} cannot be created: {reason}"
        ) from None
    require_writable(design.out)
    directions = ["maximize"] * len(design.spec.objectives())
    study = optuna.create_study(
        storage=storage_url(design),
        study_name=STUDY_NAME,
        directions=directions,
        load_if_exists=True,
    )
    if [d.name.lower() for d in study.directions] != directions:
        raise GelbotsInputError(
            f"{design.out}: the study there has other objectives; use another --out"
        )
    for frozen in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        optuna.Trial(study, frozen._trial_id).set_user_attr("failure", "interrupted")
        study.tell(frozen.number, state=TrialState.FAIL)
        study.enqueue_trial(frozen.params, user_attrs={"requeued_from": frozen.number})
    if not study.trials and design.spec.baseline:
        values = trial_values(design.names, design.resolved)
        if all(_within(design, n, v) for n, v in values.items()):
            study.enqueue_trial(values, user_attrs={"baseline": True})
    study.sampler = make_sampler(design, design.spec.seed + len(study.trials))
    return study


def _within(design: Design, name: str, value: Any) -> bool:
    """Whether a value lies inside a variable's bounds (any value of a binary or choice one;
    None, a base value that is no option, lies outside)."""
    bounds = design.spec.variables[name]
    return value is not None and (bounds.low is None or bounds.low <= value <= bounds.high)


def finished(study) -> list:
    """The finished (complete) trials of a study."""
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))


def _json(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def tell(study, design: Design, trial, result: dict, reused: bool = False) -> None:
    """Record a result as the trial's user attributes and tell its objective values
    (:data:`PENALTY` when infeasible)."""
    for name in RESULT_FIELDS:
        trial.set_user_attr(name, _json(result[name]))
    trial.set_user_attr("reused", reused)
    objectives = design.spec.objectives()
    values = [result[o] if result["feasible"] else PENALTY for o in objectives]
    study.tell(trial, values)


def _task(design: Design, number: int, values: dict, base_volume: float) -> Task:
    from gelbots.sweep import scenario_key

    constraints = design.spec.constraints
    overrides = tuple(design.overrides(values))
    try:
        key = scenario_key(design.scenario(values))
    except GelbotsInputError:
        key = ""  # evaluate() records the invalid scenario
    return Task(
        number=number,
        base=design.base,
        source=design.source,
        overrides=overrides,
        run_dir=design.out / EVALUATIONS_DIR / f"trial_{number:04d}",
        key=key,
        base_volume=base_volume,
        volume_tolerance=constraints.volume_tolerance,
        max_slip=constraints.max_slip,
        max_stretch=constraints.max_stretch,
        plates_held=constraints.plates_held,
        converged=constraints.converged,
    )


def _progress(
    logger,
    design: Design,
    trial_number: int,
    result: dict,
    done: int,
    budget: int,
    best: float,
    started: float,
) -> None:
    objective = design.spec.objectives()[0]
    unit = OBJECTIVE_UNITS[objective]
    if result["feasible"]:
        what = f"{objective} {result[objective]:.4g} {unit}"
    else:
        what = f"infeasible ({result['failure']})"
    logger.info(
        "design: %d/%d evaluations, trial %d: %s; best %s %.4g %s; %.0f s, %.0f s elapsed",
        done,
        budget,
        trial_number,
        what,
        objective,
        best,
        unit,
        result["wall_time"],
        time.monotonic() - started,
    )


def _best_value(study, objective_index: int) -> float:
    values = [t.values[objective_index] for t in finished(study) if t.user_attrs.get("feasible")]
    return max(values) if values else math.nan


@dataclass(frozen=True)
class StudyRun:
    """What :func:`run_study` did: the study, and the evaluations run by this call."""

    study: Any
    ran: int


def run_study(
    design: Design,
    scheduler: str | None = None,
    workers: int | None = None,
    budget: int | None = None,
) -> StudyRun:
    """Run evaluations until the study holds ``budget`` finished ones (or the wall time of
    ``budget.wall_time`` is spent), ``workers`` at a time.

    Parameters
    ----------
    design : Design
        From :func:`gelbots.design.spec.load_design`.
    scheduler : str, optional
        Address of a running dask scheduler; default: a LocalCluster of ``workers``.
    workers : int, optional
        Evaluations at once; default the spec's ``workers``.
    budget : int, optional
        Finished evaluations in all; default the spec's ``budget.evaluations``.

    Returns
    -------
    StudyRun

    Notes
    -----
    One progress line per finished evaluation goes to the logger ``gelbots.progress`` at
    INFO. The workers get a JAX persistent compilation cache in ``<out>/jax-cache``
    (:class:`CompilationCache`), so each bot shape is compiled once per study; the calling
    process's environment and JAX settings are left alone.
    """
    from dask.distributed import as_completed

    from gelbots.run.progress import PROGRESS_LOGGER
    from gelbots.sweep import dask_client

    workers = design.spec.workers if workers is None else workers
    budget = design.spec.budget.evaluations if budget is None else budget
    if workers < 1:
        raise GelbotsInputError(f"--workers = {workers} must be >= 1")
    if budget < 1:
        raise GelbotsInputError(f"--budget = {budget} must be >= 1")
    study = open_study(design)
    logger = logging.getLogger(PROGRESS_LOGGER)
    done = len(finished(study))
    if done >= budget:
        return StudyRun(study, 0)
    base_volume = gel_volume(design.scenario({}))
    space = distributions(design)
    wall_time = design.spec.budget.wall_time
    started = time.monotonic()
    logger.info("design: %d of %d evaluations done, %d to run", done, budget, budget - done)
    known = {t.user_attrs["key"]: t for t in finished(study) if t.user_attrs.get("key")}
    ran = 0
    with dask_client(scheduler, workers) as client:
        client.register_plugin(CompilationCache(str((design.out / COMPILE_CACHE_DIR).resolve())))
        slots = max(1, sum(client.nthreads().values()))
        pending: dict = {}
        queue = as_completed()

        def in_time() -> bool:
            return wall_time is None or time.monotonic() - started < wall_time

        while True:
            while len(pending) < slots and done + len(pending) < budget and in_time():
                trial = study.ask(space)
                task = _task(design, trial.number, trial.params, base_volume)
                if task.key in known:  # the same scenario ran already: its result, not a rerun
                    previous = known[task.key].user_attrs
                    tell(study, design, trial, {**previous, "wall_time": 0.0}, reused=True)
                    done += 1
                    continue
                future = client.submit(evaluate, task, pure=False)
                pending[future] = trial
                queue.add(future)
            if not pending:
                break
            future = next(queue)
            trial = pending.pop(future)
            result = future.result()
            tell(study, design, trial, result)
            if result["key"]:
                known.setdefault(result["key"], study.trials[trial.number])
            done += 1
            ran += 1
            _progress(
                logger, design, trial.number, result, done, budget, _best_value(study, 0), started
            )
    return StudyRun(study, ran)


__all__ = [
    "CACHE_MIN_COMPILE_TIME",
    "COMPILE_CACHE_DIR",
    "CompilationCache",
    "EVALUATIONS_DIR",
    "PENALTY",
    "STORAGE_FILE",
    "STUDY_NAME",
    "StudyRun",
    "distributions",
    "finished",
    "make_sampler",
    "open_study",
    "run_study",
    "storage_url",
    "tell",
]
