"""``gelbots walk``: the three-block gel bot that walks between two plates (report Figs. 6-8).

By default it runs the bot without loops and with loops (l = 4 in M) for 4 cycles of the
6-step gait (docs/model.md §8.2), one after the other, and writes into the output directory
(default ``gelbots-out/walk``; a non-empty one is refused unless ``--overwrite``):

* ``noloops/`` and ``loops/``: one run directory per run, run by the run program of
  :mod:`gelbots.run` (:func:`gelbots.scenarios.gelbot.run_gelbot`): ``series.h5/.xdmf``
  (ParaView series: positions, velocities; per element phi, p_u, temperature, region, ...; per
  node the plate load and contact flags), ``checkpoints/``, ``run.log``, ``meta.json`` and, once
  the run is complete, its ``summary.json`` entry;
* ``summary.json``: per run the stride per cycle, the mean stride (cycles 2.. when there are
  at least two: cycle 1 starts from the state after the initial steps; the cycles used are
  listed), per-step displacements, slip and anchoring (:mod:`gelbots.analysis`), time per
  cycle in τ0 and in seconds (τ0 = 11 s, docs/model.md §1), seconds per µm walked (1 Δ0 = 40 µm);
  the ratio of the mean strides loops / no loops; the designs and plate geometry;
* ``walk.png`` (centroid x vs time), ``strides.png`` (stride per cycle, report values dashed),
  ``gait.png`` (side views after every step of the first cycle, like report Figs. 7-8),
  ``walk.gif`` (or ``walk.mp4``: side-view animation of the loops run, or of the only run);
* ``meta.json`` (provenance and the walk's settings, the source of truth for ``--resume``).

SIGINT/SIGTERM stop the running run cleanly with a checkpoint (exit code 130/143);
``gelbots walk --resume --out DIR`` continues the unfinished runs (also after ``kill -9``, from
the newest checkpoint) and keeps the finished ones. It prints a table of the strides, their
means, the ratio and the wall times.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from gelbots.cli import app
from gelbots.cli._progress import guarded_run, in_option_words, progress_output
from gelbots.cli._types import (
    Animation,
    FrictionLaw,
    SeriesCompression,
    Size3,
    WalkRuns,
    blocks,
    gap_or_rule,
    positive,
    size3,
)
from gelbots.errors import GelbotsInputError

DEFAULT_OUT = Path("gelbots-out/walk")
RUN_LABELS = {"noloops": "no loops", "loops": "loops"}
RUN_CHOICES = {"both": ("noloops", "loops"), "noloops": ("noloops",), "loops": ("loops",)}
OBSERVE_EVERY = 2000.0  # τ0 between frames inside a step (frames also at every step end)
ANIMATION_FRAMES = 120


def _designs(options: dict) -> dict:
    """The GelBotDesign of every requested run (errors name the CLI option)."""
    from gelbots.scenarios.gelbot import GelBotDesign

    runs = RUN_CHOICES[options["runs"]]
    if "loops" in runs and options["loop_length"] <= 0:
        raise GelbotsInputError("--loop-length must be > 0 for the loops run (or --runs noloops)")
    try:
        base = GelBotDesign(
            end_size=options["end_size"],
            middle_size=options["middle_size"],
            loop_length=options["loop_length"],
            loop_blocks=options["loop_blocks"],
            cold=options["cold"],
            hot=options["hot"],
            plate_gap=options["plate_gap"],
            gap_fraction=options["gap_fraction"],
            friction=options["friction"],
            friction_law=options["friction_law"],
            bottom_plate=options["plates"],
            top_plate=options["plates"] and options["top_plate"],
        )
    except GelbotsInputError as error:
        raise in_option_words(
            error, GelBotDesign.model_fields, {"bottom_plate": "--plates"}
        ) from None
    return {name: base if name == "loops" else base.with_(loop_blocks=()) for name in runs}


def _enable_compile_cache() -> None:
    """Keep compiled programs on disk (JAX persistent cache) so a second walk skips most of the
    compile time; an already configured cache directory (JAX_COMPILATION_CACHE_DIR) is kept."""
    import jax

    if jax.config.jax_compilation_cache_dir:
        return
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    jax.config.update("jax_compilation_cache_dir", os.path.join(root, "gelbots", "jax"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


# ---------------------------------------------------------------------------------------------
# Output


def run_summary(name: str, result, wall_time: float) -> dict:
    """summary.json entry of one run (the mean stride: :func:`gelbots.analysis.mean_stride`)."""
    from gelbots.units import MICRONS_PER_UNIT, TAU0_SECONDS

    metrics = result.metrics(seconds_per_tau0=TAU0_SECONDS)
    strides = np.asarray(metrics.strides)
    mean = metrics.stride_mean
    cycle_mean_s = metrics.cycle_time_mean * TAU0_SECONDS
    per_um = cycle_mean_s / (mean * MICRONS_PER_UNIT) if mean and math.isfinite(mean) else None
    return {
        "label": RUN_LABELS[name],
        "stride_per_cycle": strides.tolist(),
        "stride_per_cycle_um": (strides * MICRONS_PER_UNIT).tolist(),
        "stride_mean": mean,
        "stride_mean_um": mean * MICRONS_PER_UNIT,
        "stride_mean_cycles": list(metrics.stride_mean_cycles),
        "stride_mean_note": "cycle 1 is excluded (start-up transient) when there are >= 2 cycles",
        "time_per_cycle_tau0": list(metrics.cycle_durations),
        "time_per_cycle_s": (np.asarray(metrics.cycle_durations) * TAU0_SECONDS).tolist(),
        "seconds_per_um": per_um,
        "wall_time_s": wall_time,
        "bot": result.info.to_dict(),
        "protocol_steps": [r.to_dict() for r in result.records],
        "converged": not any(r.reached_cap for r in result.records),
        "warnings": result.warnings(metrics),
        "metrics": metrics.to_dict(),
    }


def _write_figures(out: Path, results: dict, animation: str, reverse: bool, painters) -> list[Path]:
    """Write walk.png, strides.png, gait.png and the animation. The animation and gait.png,
    the two largest drawings, are made by ``painters`` (a pool of :data:`PAINTERS` processes)
    while this process draws walk.png and strides.png."""
    from gelbots.plotting.animation import animation_snapshots, write_animation
    from gelbots.plotting.walk import REPORT_STRIDES, WalkRun, plot_gait, plot_strides, plot_walk
    from gelbots.units import TAU0_SECONDS

    name = "loops" if "loops" in results else next(iter(results))
    result = results[name]
    frames = animation_snapshots(
        result.times,
        result.positions,
        result.info.layout,
        result.steps,
        bottom_z=result.info.bottom_z,
        top_z=result.info.top_z,
        shading=result.p_u if result.info.design.has_loops else None,
        max_frames=ANIMATION_FRAMES,
    )
    animated = painters.submit(
        write_animation, out / f"walk.{animation}", frames, seconds_per_tau0=TAU0_SECONDS
    )
    snapshots = {RUN_LABELS[name]: r.snapshots(cycle=0) for name, r in results.items()}
    gait = painters.submit(plot_gait, out / "gait.png", snapshots, shading_label="p_U")
    runs = [
        WalkRun(RUN_LABELS[name], r.times, r.centroid[:, 0], r.steps) for name, r in results.items()
    ]
    written = [plot_walk(out / "walk.png", runs, seconds_per_tau0=TAU0_SECONDS)]
    strides = {RUN_LABELS[name]: r.strides for name, r in results.items()}
    if any(s.size for s in strides.values()):
        sign = -1.0 if reverse else 1.0  # the mirrored gait walks towards -x
        references = {label: sign * value for label, value in REPORT_STRIDES.items()}
        written.append(plot_strides(out / "strides.png", strides, references=references))
    written += [gait.result(), animated.result()]
    return written


#: Worker processes that draw the animation and gait.png beside this one.
PAINTERS = 2


def _painters():
    """A pool of :data:`PAINTERS` worker processes for the figures (started on first use,
    with fresh interpreters: ``spawn``, as JAX's threads do not survive a fork)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    context = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=PAINTERS, mp_context=context)


def _load_plotting() -> None:
    """Import the plotting modules (and with them matplotlib and pillow): run in the
    painters while the slower run finishes, so that the drawing starts at once."""
    import gelbots.plotting.animation  # noqa: F401
    import gelbots.plotting.walk  # noqa: F401


def _print_table(console, summary: dict, wall_total: float) -> None:
    from rich.table import Table

    first = next(iter(summary["runs"].values()))
    used = ", ".join(str(c) for c in first["stride_mean_cycles"])
    table = Table(title=f"gel bot walk: stride per cycle (Δ0; 1 Δ0 = 40 µm); mean of cycles {used}")
    table.add_column("run")
    n = max(len(r["stride_per_cycle"]) for r in summary["runs"].values())
    for c in range(n):
        table.add_column(f"cycle {c + 1}", justify="right")
    table.add_column("mean", justify="right")
    table.add_column("µm", justify="right")
    table.add_column("h per cycle", justify="right")
    table.add_column("wall s", justify="right")
    for run in summary["runs"].values():
        strides = [f"{s:.2f}" for s in run["stride_per_cycle"]]
        hours = np.mean(run["time_per_cycle_s"]) / 3600 if run["time_per_cycle_s"] else math.nan
        table.add_row(
            run["label"],
            *strides,
            *([""] * (n - len(strides))),
            f"{run['stride_mean']:.2f}",
            f"{run['stride_mean_um']:.0f}",
            f"{hours:.1f}",
            f"{run['wall_time_s']:.1f}",
        )
    console.print(table)
    ratio = summary.get("ratio_loops_to_noloops")
    if ratio is not None:
        console.print(f"stride ratio loops / no loops: {ratio:.2f} (report: 7.0 / 3.2 = 2.2)")
    console.print(f"total wall time {wall_total:.1f} s", highlight=False)


# ---------------------------------------------------------------------------------------------
# The command

#: The walk's settings recorded in meta.json (besides the designs), read back by --resume.
SETTINGS = ("cycles", "speed_tol", "step_cap", "reverse", "checkpoint_every")


def recorded_walk(out: Path) -> tuple[dict, dict]:
    """The designs and settings of the walk in ``out`` (its ``meta.json``), for ``--resume``.

    Returns
    -------
    designs : dict of str to GelBotDesign
        By run name ("noloops", "loops").
    settings : dict
        The :data:`SETTINGS` values.

    Raises
    ------
    GelbotsInputError
        If ``out`` holds no readable meta.json of a ``gelbots walk``.
    """
    import json

    from gelbots.io import META_FILE
    from gelbots.scenarios.gelbot import GelBotDesign

    path = out / META_FILE
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise GelbotsInputError(f"--resume: {path} is missing or unreadable") from None
    if meta.get("command") != "gelbots walk" or not isinstance(meta.get("designs"), dict):
        raise GelbotsInputError(f"--resume: {out} is not a gelbots walk directory")
    missing = [key for key in SETTINGS if key not in meta]
    if missing or not set(meta["designs"]) <= set(RUN_LABELS):
        raise GelbotsInputError(f"--resume: {path} lacks {', '.join(missing) or 'run names'}")
    designs = {name: GelBotDesign().with_(**d) for name, d in meta["designs"].items()}
    return designs, {key: meta[key] for key in SETTINGS}


def _run_one(name, design, protocol, run_dir: Path, settings: dict, progress, stop, compression):
    """Run (or continue, or read back) one walking run in its run directory.

    Returns
    -------
    result : WalkResult
    entry : dict
        Its summary.json entry (:func:`run_summary`), stored in ``<run_dir>/summary.json``
        once the run is complete and reused when a later ``--resume`` finds it there.
    """
    import json

    from gelbots.io import META_FILE, latest_checkpoint, write_json
    from gelbots.run.directory import CHECKPOINT_DIR
    from gelbots.scenarios.gelbot import run_gelbot

    n_steps = sum(1 for _ in protocol.steps())
    label = RUN_LABELS[name]
    task = progress.add_task(f"{label}: starting", total=n_steps)

    def on_step(record, _state) -> None:
        where = "start" if record.cycle < 0 else f"cycle {record.cycle + 1}"
        progress.update(
            task,
            completed=record.index + 1,
            description=f"{label}: {where}, {record.name} (t = {record.t_end:.0f} τ0)",
        )

    done = run_dir / "summary.json"
    started = (run_dir / META_FILE).is_file()
    resume = started and latest_checkpoint(run_dir / CHECKPOINT_DIR) is not None
    result = run_gelbot(
        design,
        run_dir,
        protocol,
        stop=stop,
        resume=resume,
        overwrite=started,  # a run stopped before its first checkpoint starts again
        observe_every=OBSERVE_EVERY,
        checkpoint_every=settings["checkpoint_every"],
        on_step_end=on_step,
        compression=compression,
    )
    progress.update(task, completed=n_steps, description=f"{label}: complete")
    if done.is_file():
        return result, json.loads(done.read_text(encoding="utf-8"))
    entry = run_summary(name, result, result.wall_time)
    write_json(done, entry)
    return result, entry


def _run_all(
    designs, protocols, out: Path, settings: dict, progress, stop, series_filter, painters
):
    """Run every run of the walk at once, one thread each (:func:`_run_one`).

    The runs do not share a compiled program (the loops run has the loop physics), so they
    run side by side: the compiled chunks release the GIL, and on a machine with two or more
    cores the runs (and their compilations) overlap. Each run sees exactly the states it
    would see alone. When the first run ends, the plotting modules are imported (here and in
    the ``painters`` processes) while the other one finishes.

    Returns
    -------
    dict of str to (WalkResult, dict) or (exception, None)
        By run name, in the order of ``designs``: the result and summary entry, or the
        :class:`~gelbots.run.signals.RunInterrupted` / :class:`~gelbots.engine.StepFailure`
        the run ended with (a Ctrl-C stops every run with a checkpoint).
    """
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    from gelbots import engine
    from gelbots.run.signals import RunInterrupted

    compression = None if series_filter == "none" else series_filter
    with ThreadPoolExecutor(max_workers=len(designs), thread_name_prefix="walk") as pool:
        futures = {
            name: pool.submit(
                _run_one,
                name,
                d,
                protocols[name],
                out / name,
                settings,
                progress,
                stop,
                compression,
            )
            for name, d in designs.items()
        }
        _, running = wait(futures.values(), return_when=FIRST_COMPLETED)
        if running:  # while the slower run steps, load what the figures need (≈1 s each)
            # one task per painter: the pool starts a process for a task that finds none
            # idle (an import takes about 1 s), so each is loaded in all but a race
            for _ in range(PAINTERS):
                painters.submit(_load_plotting)
            _load_plotting()
        outcomes = {}
        for name, future in futures.items():
            try:
                outcomes[name] = future.result()
            except (RunInterrupted, engine.StepFailure) as ended:
                outcomes[name] = (ended, None)
    return outcomes


@app.command(short_help="The main job: the gel bot walks, without and with loops.")
def walk(
    cycles: Annotated[int, typer.Option(min=1, help="Gait cycles (report steps 2-6).")] = 4,
    loop_length: Annotated[
        float,
        typer.Option(min=0, help="Kuhn segments l of a loop in the loop blocks (loops run)."),
    ] = 4.0,
    loop_blocks: Annotated[
        tuple,
        typer.Option(
            parser=blocks,
            metavar="BLOCKS",
            help="Blocks with loops in the loops run: M, L,M,R, ...",
        ),
    ] = "M",
    cold: Annotated[float, typer.Option(help="Swelling temperature T_cold, °C.")] = 15.0,
    hot: Annotated[float, typer.Option(help="Collapse temperature T_hot, °C.")] = 30.0,
    friction: Annotated[
        float, typer.Option(min=0, help="Plate friction: ξ_f (τ0/Δ0) for drag, μ for coulomb.")
    ] = 1e5,
    friction_law: Annotated[FrictionLaw, typer.Option(help="Plate friction law.")] = "drag",
    plate_gap: Annotated[
        float | None,
        typer.Option(
            parser=gap_or_rule,
            metavar="GAP|rule",
            help="Plate gap H in Δ0, or 'rule': H = h [λ_hot + f (λ_cold - λ_hot)] with the "
            "bot's thickness h and f = --gap-fraction.",
        ),
    ] = "rule",
    gap_fraction: Annotated[float, typer.Option(help="f of the gap rule.")] = 0.5,
    end_size: Annotated[
        Size3, typer.Option(parser=size3, metavar="NXxNYxNZ", help="L and R blocks, elements.")
    ] = "4x4x8",
    middle_size: Annotated[
        Size3, typer.Option(parser=size3, metavar="NXxNYxNZ", help="M block, elements.")
    ] = "12x4x4",
    speed_tol: Annotated[
        float,
        typer.Option(
            parser=positive,
            metavar="FLOAT>0",
            help="Rest criterion of every step, max node speed in Δ0/τ0.",
        ),
    ] = "3e-5",
    step_cap: Annotated[
        float, typer.Option(parser=positive, metavar="FLOAT>0", help="Longest step, τ0.")
    ] = "20000",
    reverse: Annotated[bool, typer.Option(help="Mirrored gait: walk towards -x.")] = False,
    plates: Annotated[bool, typer.Option(help="Keep or remove both plates.")] = True,
    top_plate: Annotated[bool, typer.Option(help="Keep or remove the top plate.")] = True,
    runs: Annotated[WalkRuns, typer.Option(help="Which runs: both, loops or noloops.")] = "both",
    checkpoint_every: Annotated[
        float,
        typer.Option(
            parser=positive,
            metavar="FLOAT>0",
            help="Simulated time between checkpoints, τ0 (about one gait cycle by default).",
        ),
    ] = "50000",
    animation: Annotated[Animation, typer.Option(help="Animation file format.")] = "gif",
    compression: Annotated[
        SeriesCompression,
        typer.Option(
            help="HDF5 filter of the series: gzip (every reader, ParaView included), lzf "
            "(h5py-based readers only) or none."
        ),
    ] = "gzip",
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = DEFAULT_OUT,
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace a previous walk there."),
    resume: bool = typer.Option(
        False,
        "--resume",
        help="Continue the walk in --out (settings from its meta.json; the run options are "
        "ignored): unfinished runs go on from their newest checkpoint, finished ones are kept.",
    ),
    quiet: bool = typer.Option(False, "--quiet", help="No progress bars and no table."),
    compile_cache: bool = typer.Option(
        True,
        "--compile-cache/--no-compile-cache",
        help="Keep compiled programs in ~/.cache/gelbots/jax (faster later runs).",
    ),
) -> None:
    """Walk the three-block gel bot between two plates, without and with loops (Figs. 6-8).

    Writes summary.json, walk.png, strides.png, gait.png, walk.gif (or .mp4) and meta.json
    into --out, and one run directory per run (noloops/, loops/: the ParaView series
    series.h5/.xdmf, checkpoints/, run.log). SIGINT/SIGTERM stop cleanly with a checkpoint;
    --resume continues.
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from gelbots.io import create_run_dir, remove_stale_temporaries_in, write_json, write_meta
    from gelbots.scenarios.gelbot import default_protocol
    from gelbots.units import MICRONS_PER_UNIT, TAU0_SECONDS

    started = time.perf_counter()
    if resume:
        if overwrite:
            raise GelbotsInputError("--resume and --overwrite exclude each other")
        designs, settings = recorded_walk(out)
    else:
        options = {
            "runs": WalkRuns(runs).value,
            "end_size": tuple(end_size),
            "middle_size": tuple(middle_size),
            "loop_length": loop_length,
            "loop_blocks": loop_blocks,
            "cold": cold,
            "hot": hot,
            "plate_gap": plate_gap,
            "gap_fraction": gap_fraction,
            "friction": friction,
            "friction_law": FrictionLaw(friction_law).value,
            "plates": plates,
            "top_plate": top_plate,
        }
        settings = {
            "cycles": cycles,
            "speed_tol": speed_tol,
            "step_cap": step_cap,
            "reverse": reverse,
            "checkpoint_every": checkpoint_every,
        }
        designs = _designs(options)
    protocols = {
        name: default_protocol(
            d,
            cycles=settings["cycles"],
            speed_tol=settings["speed_tol"],
            step_cap=settings["step_cap"],
            reverse=settings["reverse"],
        )
        for name, d in designs.items()
    }
    if compile_cache:
        _enable_compile_cache()
    if resume:
        remove_stale_temporaries_in(out)
    else:
        create_run_dir(out, overwrite=overwrite)
        designs_meta = {name: d.to_dict() for name, d in designs.items()}
        write_meta(out, {"command": "gelbots walk", "designs": designs_meta, **settings})

    console = Console(quiet=quiet)
    results, summary_runs = {}, {}
    hint = f"gelbots walk --resume --out {out} (finished runs are kept)"
    with _painters() as painters:  # the animation and gait.png are drawn beside the figures
        with progress_output(quiet) as bar, guarded_run(hint) as stop:
            progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total} steps"),
                TimeElapsedColumn(),
                console=console,
                disable=not bar,
            )
            with progress:
                outcomes = _run_all(
                    designs,
                    protocols,
                    out,
                    settings,
                    progress,
                    stop,
                    SeriesCompression(compression).value,
                    painters,
                )
            for name, (result, entry) in outcomes.items():
                if isinstance(result, Exception):
                    raise result  # a stop or a failure: one line (guarded_run)
                results[name], summary_runs[name] = result, entry
        summary = {
            "length_unit_um": MICRONS_PER_UNIT,
            "seconds_per_tau0": TAU0_SECONDS,
            "tau0_note": "τ0 = 11 s: L = 40 µm, D' = 0.14, D = 2e-7 cm²/s (docs/model.md §1)",
            "cycles": settings["cycles"],
            "reverse": settings["reverse"],
            "report_strides": {"noloops": 3.2, "loops": 7.0},
            "runs": summary_runs,
            "ratio_loops_to_noloops": None,
        }
        if "loops" in summary_runs and "noloops" in summary_runs:
            base = summary_runs["noloops"]["stride_mean"]
            if base and math.isfinite(base):
                summary["ratio_loops_to_noloops"] = summary_runs["loops"]["stride_mean"] / base
        written = _write_figures(
            out, results, Animation(animation).value, settings["reverse"], painters
        )
    write_json(out / "summary.json", summary)  # last: its presence marks a complete walk
    wall_total = time.perf_counter() - started
    _print_table(console, summary, wall_total)
    for run in summary_runs.values():
        for warning in run["warnings"]:
            typer.echo(f"warning: {run['label']}: {warning}", err=True)
    for path in [out / "summary.json", *written]:
        console.print(f"wrote {path}", soft_wrap=True, highlight=False)
