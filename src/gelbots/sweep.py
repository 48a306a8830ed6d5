"""Parameter sweeps of a scenario on dask.distributed: one run directory per point, one table.

A sweep file (TOML, validated like scenarios; unknown keys are errors)::

    base = "gelbot_loops.toml"        # scenario file, relative to the sweep file, or an
                                      # inline [base] table holding a whole scenario
    metric = "stride_mean"            # summary.json key; default: the scenario's headline
    set = ["outputs.figures=false"]   # overrides applied to every point

    [grid]                            # every combination (first key varies slowest)
    "scenario.loop_length" = [0, 4]
    "plates.friction" = [1e2, 1e3]

    [[points]]                        # and/or explicit points
    "scenario.loop_length" = 2
    "plates.friction" = 3e2

Every point is validated when the sweep file is loaded (a bad value is a sweep-file error).
The points run on a dask cluster (a ``LocalCluster`` of ``n_workers`` single-threaded
processes by default, or an existing scheduler), each into ``<out>/point_<k>``, in batches of
consecutive points (:func:`plan_batches`: at most ``batch_size`` points, and at least one batch
per worker): one task (:func:`run_points`) advances the runs of a batch together
(:func:`gelbots.run.lockstep.drive_together`), so that points which share a shape
(:func:`gelbots.batch.can_batch`) step as one vmapped batch; ``batch_size = 1`` runs every point
on its own. Every point gives a row: its parameters, ``metric``, ``status`` ("ok", "failed" or
"skipped"), ``error``, ``wall_time`` (s, from the start of its task to its end) and
``run_dir``; the values equal those of separate runs (to round-off, docs/batching.md). A
failing point is recorded with its error and stops neither its batch nor the sweep.

A point is identified by its content, not by its index or name: its key
(:func:`scenario_key`) is a SHA-256 hash of its resolved, validated scenario and of the
package version. A point whose run directory holds a complete ``summary.json`` of a run with
the same key is not run again ("skipped": the sweep is resumable); a point whose values, set
overrides or base scenario changed since (or that ran under another version) runs again into
its directory (:func:`stale_points` names them). ``sweep.json`` records the key of the base
scenario, so a changed base is reported. Results, written atomically: ``results.csv``,
``results.parquet`` and ``sweep.png`` (the metric against every axis).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import itertools
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError, model_validator

import gelbots
from gelbots import config
from gelbots.errors import GelbotsInputError
from gelbots.io import META_FILE, require_writable, write_json
from gelbots.io.atomic import atomic_path
from gelbots.scenarios import registry

#: Most points in one task (one vmapped batch where they share a shape); 1 = no batching.
DEFAULT_BATCH_SIZE = 16
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
PLOT_FILE = "sweep.png"
SWEEP_FILE = "sweep.json"


class SweepConfig(config.StrictModel):
    """A sweep file: a base scenario, fixed overrides, and grid axes and/or explicit points."""

    base: str | dict[str, Any] = Field(
        description="Scenario file (relative to the sweep file) or an inline scenario table."
    )
    metric: str | None = Field(None, description="summary.json key; unset = headline metric.")
    set: list[str] = Field([], description="key.path=value overrides for every point.")
    grid: dict[str, list[Any]] = Field({}, description="Axes: key path -> values (all combos).")
    points: list[dict[str, Any]] = Field([], description="Explicit points: key path -> value.")

    @model_validator(mode="after")
    def _has_points(self) -> SweepConfig:
        config.rule(bool(self.grid or self.points), "give [grid] axes or [[points]]")
        for key, values in self.grid.items():
            config.rule(bool(values), f"grid.{key}: give at least one value")
        return self

    def point_values(self) -> list[dict[str, Any]]:
        """Every point as {key path: value}: the grid combinations, then the points."""
        keys = list(self.grid)
        combos = itertools.product(*(self.grid[k] for k in keys))
        return [dict(zip(keys, combo, strict=True)) for combo in combos] + [
            dict(p) for p in self.points
        ]

    def axes(self) -> list[str]:
        """Key paths that vary (grid axes, then keys only the points set)."""
        return list(dict.fromkeys([*self.grid, *(k for p in self.points for k in p)]))


@dataclass(frozen=True)
class Point:
    """One sweep point: index, parameter values, overrides, run directory and content key
    (:func:`scenario_key` of its resolved scenario)."""

    index: int
    values: dict[str, Any]
    overrides: tuple[str, ...]
    run_dir: Path
    key: str


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep: the base scenario data and its key (:func:`content_key`), metric,
    points and output directory."""

    source: str
    base: dict[str, Any]
    metric: str
    axes: tuple[str, ...]
    points: tuple[Point, ...]
    out: Path
    base_key: str


def content_key(data: Any, version: str = gelbots.__version__) -> str:
    """SHA-256 (hex) of JSON data and a package version: the same data gives the same key
    whatever the order of its tables, any change of a value another one."""
    text = json.dumps({"data": data, "gelbots_version": version}, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def scenario_key(cfg: registry.ScenarioConfig) -> str:
    """The content key of a resolved scenario: :func:`content_key` of the configuration a run
    records in its ``meta.json`` (:func:`gelbots.scenarios.registry.config_dict`)."""
    return content_key(json.loads(json.dumps(registry.config_dict(cfg))))


def recorded_key(run_dir: Path) -> str | None:
    """The content key of the run recorded in ``<run_dir>/meta.json`` (its configuration and
    the package version it ran under), or None without a readable one."""
    try:
        meta = json.loads((run_dir / META_FILE).read_text(encoding="utf-8"))
        return content_key(meta["parameters"], meta["gelbots_version"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _override(key: str, value: Any) -> str:
    return f"{key}={config.toml_value(value)}"


def base_data(spec: SweepConfig, path: Path) -> tuple[dict, str]:
    """The base scenario data of a sweep (or design) file whose ``base`` is a scenario file
    (relative to ``path``) or an inline table, and its source name for error lines."""
    if isinstance(spec.base, dict):
        return spec.base, f"{path} [base]"
    base_path = (path.parent / spec.base).resolve()
    return config.read_toml(base_path), str(base_path)


def resolved_scenario(base: dict, overrides: Sequence[str], source: str) -> registry.ScenarioConfig:
    """The base scenario with ``key.path=value`` overrides applied, validated and resolved."""
    data = copy.deepcopy(base)
    for text in overrides:
        config.apply_override(data, text)
    return registry.validate_data(data, source).resolved()


def load_sweep(path: str | Path, out: str | Path | None = None) -> Sweep:
    """Read and validate a sweep file and every point's scenario.

    Parameters
    ----------
    path : path-like
        The sweep TOML file.
    out : path-like, optional
        Sweep directory (default ``gelbots-out/<stem>``).

    Returns
    -------
    Sweep

    Raises
    ------
    GelbotsInputError
        One line naming the file (and point) and the problem.
    """
    path = Path(path)
    data = config.read_toml(path)
    try:
        spec = SweepConfig.model_validate(data)
    except ValidationError as error:
        raise GelbotsInputError(f"{path}: {config.validation_message(error)}") from None
    base, source = base_data(spec, path)
    out = Path(out) if out is not None else Path("gelbots-out") / path.stem
    points, metric = [], spec.metric
    for k, values in enumerate(spec.point_values()):
        overrides = (*spec.set, *(_override(key, v) for key, v in values.items()))
        try:
            cfg = resolved_scenario(base, overrides, source)
        except GelbotsInputError as error:
            raise GelbotsInputError(f"{path}: point {k} {values}: {error}") from None
        if metric is None:
            metric = registry.plugin(cfg.scenario.kind).headline_of(cfg)
        points.append(Point(k, values, overrides, out / f"point_{k:03d}", scenario_key(cfg)))
    axes = tuple(spec.axes())
    return Sweep(str(path), base, metric, axes, tuple(points), out, content_key(base))


# ---------------------------------------------------------------------------------------------
# Tasks


def _row(
    point: Point, metric: str, status: str, value, error: str, wall: float, summary=None
) -> dict:
    """One results row; ``converged`` is False when a step of the run ran to its cap
    (summary.json status "not converged"), None without a summary."""
    return {
        "point": point.index,
        **point.values,
        "metric": metric,
        "value": value,
        "status": status,
        "converged": None if summary is None else summary.get("status") == registry.COMPLETE,
        "error": error,
        "wall_time": wall,
        "run_dir": str(point.run_dir),
    }


def _metric_value(summary: dict, metric: str):
    if metric not in summary:
        raise GelbotsInputError(
            f"metric {metric!r} is not in summary.json; keys are {', '.join(summary)}"
        )
    return summary[metric]


def _point_program(base: dict, source: str, point: Point):
    """The run program of a point (:func:`gelbots.scenario_run.scenario_program`)."""
    from gelbots.scenario_run import scenario_program

    cfg = resolved_scenario(base, point.overrides, source)
    return (yield from scenario_program(cfg, point.run_dir, overwrite=True))


def _outcome_row(point: Point, metric: str, outcome) -> dict:
    """The row of a finished run (status "ok" with the metric, or "failed" with the error)."""
    error = outcome.error
    if error is None:
        try:
            summary = outcome.value.summary
            value = _metric_value(summary, metric)
            return _row(point, metric, "ok", value, "", outcome.seconds, summary)
        except GelbotsInputError as missing:
            error = missing
    message = " ".join(f"{type(error).__name__}: {error}".split())
    return _row(point, metric, "failed", math.nan, message, outcome.seconds)


def run_points(base: dict, source: str, points: Sequence[Point], metric: str) -> list[dict]:
    """Run a batch of sweep points together, each into its run directory (a dask task).

    The runs advance in lockstep (:func:`gelbots.run.lockstep.drive_together`): the chunks of
    points that share a shape run as one vmapped batch, the others on their own. Never
    raises: a point that fails gets a "failed" row, the others go on.

    Returns
    -------
    list of dict
        The result rows, in the order of ``points``.
    """
    from gelbots.run.lockstep import drive_together

    outcomes = drive_together([_point_program(base, source, p) for p in points])
    return [_outcome_row(p, metric, o) for p, o in zip(points, outcomes, strict=True)]


def run_point(base: dict, source: str, point: Point, metric: str) -> dict:
    """Run one sweep point on its own (:func:`run_points` of one point); never raises."""
    return run_points(base, source, [point], metric)[0]


def finished_row(point: Point, metric: str) -> dict | None:
    """The row of a point whose run directory holds a finished run of the point's scenario
    (same content key), else None."""
    from gelbots.scenario_run import SUMMARY_FILE, is_finished

    if not is_finished(point.run_dir) or recorded_key(point.run_dir) != point.key:
        return None
    summary = json.loads((point.run_dir / SUMMARY_FILE).read_text(encoding="utf-8"))
    return _row(point, metric, "skipped", summary.get(metric, math.nan), "", 0.0, summary)


def stale_points(sweep: Sweep) -> list[Point]:
    """The points whose run directory holds a complete run of another scenario (their
    values, overrides or base changed, or another package version ran them): they run again."""
    from gelbots.scenario_run import is_finished

    return [p for p in sweep.points if is_finished(p.run_dir) and recorded_key(p.run_dir) != p.key]


def base_changed(sweep: Sweep) -> bool:
    """Whether ``<out>/sweep.json`` records another base scenario (or package version) than
    ``sweep``'s; False for a new sweep directory."""
    try:
        recorded = json.loads((sweep.out / SWEEP_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return not isinstance(recorded, dict) or recorded.get("base_key") != sweep.base_key


def _prepare_out(sweep: Sweep) -> None:
    """Create the sweep directory (writable, before anything runs) and record the base key."""
    try:
        sweep.out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = (error.strerror or str(error)).lower()
        raise GelbotsInputError(
            f"sweep directory {sweep.out} cannot be created: {reason}"
        ) from None
    require_writable(sweep.out)
    write_json(
        sweep.out / SWEEP_FILE,
        {
            "source": sweep.source,
            "base_key": sweep.base_key,
            "gelbots_version": gelbots.__version__,
        },
    )


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int):
    """A dask client of the scheduler at ``scheduler``, or of a new ``LocalCluster`` of
    ``workers`` single-threaded worker processes (closed on exit); used by the sweeps and by
    :mod:`gelbots.design`.

    Yields
    ------
    dask.distributed.Client
    """
    from dask.distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    client = Client(cluster if cluster is not None else scheduler)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def plan_batches(points: Sequence[Point], batch_size: int, slots: int) -> list[list[Point]]:
    """Split points into batches of consecutive points, one task each.

    Parameters
    ----------
    points : sequence of Point
    batch_size : int
        Most points per batch (>= 1).
    slots : int
        Tasks the cluster runs at once (worker threads): there are at least this many
        batches while there are points for them, so that no worker idles.

    Returns
    -------
    list of list of Point
        Sizes differ by at most one; in point order.
    """
    if not points:
        return []
    count = max(math.ceil(len(points) / batch_size), min(len(points), slots))
    size, extra = divmod(len(points), count)
    bounds = [k * size + min(k, extra) for k in range(count + 1)]
    return [list(points[a:b]) for a, b in itertools.pairwise(bounds)]


def _collect(futures, rows: dict, todo: int, skipped: int) -> None:
    """Put the rows of every finished task into ``rows``, logging a progress line per task
    (points done of ``todo``, how many failed, elapsed, ETA) on ``gelbots.progress`` at INFO."""
    import time

    from dask.distributed import as_completed

    from gelbots.run.progress import PROGRESS_LOGGER, format_duration

    logger = logging.getLogger(PROGRESS_LOGGER)
    logger.info(
        "sweep: %d points to run in %d tasks (%d already done)", todo, len(futures), skipped
    )
    started, done, failed = time.monotonic(), 0, 0
    for future in as_completed(futures):
        for row in future.result():
            rows[row["point"]] = row
            done += 1
            failed += row["status"] == "failed"
        elapsed = time.monotonic() - started
        logger.info(
            "sweep: %d/%d points done (%d failed), %s elapsed, ETA %s",
            done,
            todo,
            failed,
            format_duration(elapsed),
            format_duration(elapsed * (todo - done) / done),
        )


def run_sweep(
    sweep: Sweep,
    scheduler: str | None = None,
    workers: int = 2,
    batch_size: int = DEFAULT_BATCH_SIZE,
):
    """Run every point without a complete run of its scenario on dask and write the result
    files (and ``sweep.json``, the base scenario's key).

    Parameters
    ----------
    sweep : Sweep
        From :func:`load_sweep`.
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); default: a LocalCluster.
    workers : int
        Worker processes of the LocalCluster (>= 1).
    batch_size : int
        Most points per task (>= 1; :func:`plan_batches`); 1 runs every point on its own.

    Returns
    -------
    pandas.DataFrame
        One row per point, in point order.

    Notes
    -----
    A progress line per finished task (points done, ETA) goes to the logger
    ``gelbots.progress`` at INFO (:mod:`gelbots.run.progress`).
    """
    if workers < 1:
        raise GelbotsInputError(f"--workers = {workers} must be >= 1")
    if batch_size < 1:
        raise GelbotsInputError(f"--batch-size = {batch_size} must be >= 1")
    _prepare_out(sweep)
    rows = {p.index: finished_row(p, sweep.metric) for p in sweep.points}
    todo = [p for p in sweep.points if rows[p.index] is None]
    if todo:
        with dask_client(scheduler, workers) as client:
            slots = max(1, sum(client.nthreads().values()))
            batches = plan_batches(todo, batch_size, slots)
            futures = client.map(
                run_points,
                [sweep.base] * len(batches),
                [sweep.source] * len(batches),
                batches,
                [sweep.metric] * len(batches),
                pure=False,
            )
            _collect(futures, rows, len(todo), len(sweep.points) - len(todo))
    return write_results(sweep, [rows[p.index] for p in sweep.points])


def write_results(sweep: Sweep, rows: list[dict]):
    """Write ``results.csv``, ``results.parquet`` and ``sweep.png`` atomically; the DataFrame."""
    import pandas as pd

    table = pd.DataFrame(rows)
    with atomic_path(sweep.out / RESULTS_CSV) as path:
        table.to_csv(path, index=False)
    parquet = table.copy()
    for axis in sweep.axes:  # parquet columns need one type: mixed axes are written as text
        if parquet[axis].dropna().map(type).nunique() > 1:
            parquet[axis] = parquet[axis].astype(str)
    with atomic_path(sweep.out / RESULTS_PARQUET) as path:
        parquet.to_parquet(path, index=False)
    plot_sweep(sweep, table)
    return table


def plot_sweep(sweep: Sweep, table) -> Path:
    """``sweep.png``: the metric against every axis (:func:`gelbots.plotting.sweep.sweep_figure`;
    finished points only)."""
    from gelbots.plotting.sweep import plot_sweep_figure

    done = table[table["status"] != "failed"]
    rows = done.to_dict("records")
    title = f"{sweep.metric} over {len(rows)} points of {Path(sweep.source).name}"
    return plot_sweep_figure(
        sweep.out / PLOT_FILE, rows, list(sweep.axes), sweep.metric, title=title
    )


__all__ = [
    "DEFAULT_BATCH_SIZE",
    "PLOT_FILE",
    "RESULTS_CSV",
    "RESULTS_PARQUET",
    "SWEEP_FILE",
    "Point",
    "Sweep",
    "SweepConfig",
    "base_changed",
    "base_data",
    "content_key",
    "dask_client",
    "finished_row",
    "load_sweep",
    "plan_batches",
    "plot_sweep",
    "recorded_key",
    "resolved_scenario",
    "run_point",
    "run_points",
    "run_sweep",
    "scenario_key",
    "stale_points",
    "write_results",
]
