"""Benchmark of the walking gel bot (``gelbots walk``) on this machine, explicit vs implicit.

Measures, for the bot without and with loops (l = 4 in M) and for every integrator of
``--integrators`` (forward Euler, :mod:`gelbots.engine`; backward Euler, :mod:`gelbots.implicit`):

* ``compile_s``: time of a first evaluation of the world (init_state, a 1 τ0 run with the
  integrator, observe: the integrator's jitted step chunk and the observation are compiled)
  minus the time of a second, identical one;
* ``cycle_s``: wall time of one gait cycle (report steps 2-6, until rest) after compilation,
  from the state after the initial steps (equilibrate, cool L) run with the same integrator;
  the engine steps it took (``steps_per_cycle``, ``ms_per_step``) and the rejected step
  attempts (``rejections_per_cycle``); ``capped_steps``: steps that hit the step cap before
  the rest criterion;
* ``stride``: x-displacement of the bot centroid over the cycle, Δ0
  (:func:`gelbots.analysis.stride_per_cycle`); every non-explicit run also gets
  ``stride_explicit`` and ``stride_rel_diff`` = stride / stride_explicit - 1 when the explicit
  integrator ran too;
* ``main_job_cold_s``, ``main_job_warm_s``: the whole default main job ``gelbots walk`` (both
  runs, ``--cycles`` cycles, figures, animation, series; explicit, its default) in a fresh
  process, first with an empty JAX compilation cache, then with the cache it filled (skip both
  with ``--no-main``); ``main_job_strides`` (per run and cycle, Δ0) and ``main_job_series_mb``
  of the warm job.

Implicit settings (``--dt-max``, ``--error-tol``, ``--newton-tol``, ``--preconditioner``); the
defaults keep the stride within 0.5 % of the explicit one on the default bot:

* ``dt_max`` 1e4 τ0 does not bind (the error controller keeps dt below about 1e3 τ0 at
  ``error_tol`` 1e-3, 2.5e3 τ0 at 1e-2);
* ``error_tol`` 1e-3 Δ0: strides within 0.5 % of explicit; 3e-3 within 0.7 % and 1e-2 (2.8x
  fewer steps than 1e-3, a 1.6-2x faster cycle) within 1.6 %;
* ``preconditioner`` "block-jacobi": on grids this small it is a little cheaper than the
  default "multigrid", which gives the same steps, rejections and strides (measured after
  the implicit step began holding pressed plate nodes at their height: before that, the
  Newton error of the multigrid solve walked them out of the contact band and nearly every
  step was rejected).

Targets: main job < 120 s, one cycle < 10 s after compilation. Prints a table (with the load
averages before and after) and, last, one JSON line: the explicit run of a design under its
name ("noloops", "loops"), other integrators under "<design>_<integrator>"; every run has an
``integrator`` field.

Usage: ``python benchmarks/walk.py [--no-main | --main-only] [--cycles N] [--integrators
explicit implicit] [--bot default|small] [--error-tol E] [--dt-max T] [--newton-tol N]
[--preconditioner P]``. The main job runs the ``gelbots`` of the interpreter's ``PYTHONPATH``,
so ``PYTHONPATH=<old checkout>/src python benchmarks/walk.py --main-only`` measures an older
version in the same session (its strides and series size are printed too).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import gelbots  # noqa: F401  (float64)
from gelbots import analysis, engine
from gelbots.implicit import PRECONDITIONERS, ImplicitOptions
from gelbots.run.loop import advance_to, enter_world, protocol_phases, run_phases
from gelbots.scenarios.gelbot import (
    GelBotDesign,
    build_gelbot,
    default_numerics,
    default_protocol,
)

TARGET_MAIN_S = 120.0
TARGET_CYCLE_S = 10.0
INTEGRATORS = ("explicit", "implicit")
#: The bots of ``--bot``: the default one, and the small one of tests/test_gelbot.py.
BOTS = {
    "default": GelBotDesign(),
    "small": GelBotDesign(end_size=(2, 2, 4), middle_size=(6, 2, 2)),
}
#: Implicit step attempts per compiled chunk: the rest criterion of a gait step is checked
#: after every chunk, so one attempt (often 1e2-1e3 τ0) keeps the check about as fine in time
#: as the explicit one (256 attempts of up to 4 τ0).
IMPLICIT_CHUNK_STEPS = 1


def main_job(cycles: int) -> dict:
    """Wall times of ``gelbots walk`` with default options in a fresh process.

    Parameters
    ----------
    cycles : int
        Gait cycles of the job.

    Returns
    -------
    dict
        ``main_job_cold_s``, ``main_job_warm_s``: seconds with an empty JAX compilation
        cache, and again with the cache the first run filled; ``main_job_strides``: the
        stride per cycle of both runs of the warm job (its summary.json), Δ0;
        ``main_job_series_mb``: the size of its two series.h5 files, MB.
    """
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        env = os.environ | {"XDG_CACHE_HOME": f"{tmp}/cache"}
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        for k in range(2):
            command = [sys.executable, "-c", "from gelbots.cli import main; main()", "walk"]
            command += ["--quiet", "--out", f"{tmp}/walk{k}", "--cycles", str(cycles)]
            started = time.perf_counter()
            subprocess.run(command, check=True, env=env)
            times.append(time.perf_counter() - started)
        with open(f"{tmp}/walk1/summary.json", encoding="utf-8") as file:
            runs = json.load(file)["runs"]
        series = sum(os.path.getsize(f"{tmp}/walk1/{name}/series.h5") for name in runs)
    return {
        "main_job_cold_s": times[0],
        "main_job_warm_s": times[1],
        "main_job_strides": {name: run["stride_per_cycle"] for name, run in runs.items()},
        "main_job_series_mb": series / 1e6,
    }


def integrator_numerics(
    integrator: str, options: ImplicitOptions, dt_max: float
) -> engine.Numerics:
    """Time stepping of one integrator.

    Parameters
    ----------
    integrator : {"explicit", "implicit"}
    options : ImplicitOptions
        Settings of the implicit integrator (unused by the explicit one).
    dt_max : float
        Largest implicit step, τ0.

    Returns
    -------
    Numerics
        Explicit: :func:`~gelbots.scenarios.gelbot.default_numerics` (what ``gelbots walk``
        runs). Implicit: the same initial dt, ``dt_max``, :data:`IMPLICIT_CHUNK_STEPS` attempts
        per chunk, backward Euler with ``options``.
    """
    numerics = default_numerics()
    if integrator == "explicit":
        return numerics
    return dataclasses.replace(
        numerics,
        dt_max=dt_max,
        chunk_steps=IMPLICIT_CHUNK_STEPS,
        integrator="implicit",
        implicit=options,
    )


def compile_time(world, numerics: engine.Numerics, positions) -> float:
    """Compile time of a world's step chunk and observation for one integrator.

    Parameters
    ----------
    world : World
    numerics : Numerics
    positions : sequence of arrays (3, Nx+1, Ny+1, Nz+1)
        Start positions, Δ0.

    Returns
    -------
    float
        Wall time of a first init_state, 1 τ0 run and observe minus that of a second, s.
    """

    def evaluate() -> float:
        started = time.perf_counter()
        state = engine.init_state(world, numerics, positions=positions)
        state = advance_to(world, state, 1.0, numerics)
        engine.observe(world, state)
        return time.perf_counter() - started

    first = evaluate()
    return first - evaluate()


def one_run(design: GelBotDesign, numerics: engine.Numerics) -> dict:
    """Compile time, one cycle after compilation, and its stride, for one design and integrator.

    Parameters
    ----------
    design : GelBotDesign
    numerics : Numerics
        Integrator and time stepping (:func:`integrator_numerics`).

    Returns
    -------
    dict
        ``integrator``, ``compile_s``, ``cycle_s``, ``cycle_tau0``, ``steps_per_cycle``,
        ``rejections_per_cycle``, ``ms_per_step``, ``capped_steps``, ``stride`` (Δ0); on a
        :class:`~gelbots.engine.StepFailure` instead ``failure`` (the message) and
        ``failed_at_t`` (τ0).
    """
    world, _, info = build_gelbot(design)
    positions = [info.initial_positions]
    result = {"integrator": numerics.integrator}
    try:
        result["compile_s"] = compile_time(world, numerics, positions)
        state = engine.init_state(world, numerics, positions=positions)
        protocol = default_protocol(design, cycles=1)
        n_initial = len(protocol.initial)
        phases = protocol_phases(world, protocol, None).phases
        state, initial = run_phases(phases[:n_initial], state, numerics)
        start = enter_world(phases[n_initial].world, state, numerics)
        frames = [(float(start.t), np.asarray(start.positions[0]))]

        def keep_frame(record, step_state) -> None:
            frames.append((record.t_end, np.asarray(step_state.positions[0])))

        progress = {
            "phase": n_initial,
            "phase_start": float(start.t),
            "finished": [r.to_dict() for r in initial],
        }
        started = time.perf_counter()
        final, records = run_phases(
            phases, start, numerics, progress=progress, on_step_end=keep_frame
        )
        cycle = time.perf_counter() - started
        records = records[n_initial:]
    except engine.StepFailure as failure:
        return result | {"failure": str(failure), "failed_at_t": float(failure.state.t)}
    times = np.array([t for t, _ in frames])
    centroid_x = analysis.bot_centroid(np.stack([x for _, x in frames]), info.layout)[:, 0]
    stride = analysis.stride_per_cycle(times, centroid_x, [r.interval() for r in records])
    steps = int(final.steps) - int(start.steps)
    return result | {
        "cycle_s": cycle,
        "cycle_tau0": records[-1].t_end - records[0].t_start,
        "steps_per_cycle": steps,
        "rejections_per_cycle": int(final.rejections) - int(start.rejections),
        "ms_per_step": 1e3 * cycle / max(steps, 1),
        "capped_steps": sum(r.reached_cap for r in records),
        "stride": float(stride[0]),
    }


def run_key(design_name: str, integrator: str) -> str:
    """JSON key of a run: the design name for explicit runs, "<design>_<integrator>" else."""
    return design_name if integrator == "explicit" else f"{design_name}_{integrator}"


def load_average() -> list[float]:
    """1, 5 and 15 minute load averages of this machine."""
    return [round(x, 2) for x in os.getloadavg()]


def print_table(result: dict, designs, integrators, bot: str, cycles: int) -> None:
    """The measured runs as a table, the main job times and the targets."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"gelbots walk benchmark ({bot} bot, this machine)")
    columns = ("run", "integrator", "compile s", "cycle s", "cycle τ0", "steps", "rejected")
    columns += ("ms/step", "stride Δ0", "vs explicit")
    for column in columns:
        table.add_column(column, justify="right")
    for name in designs:
        for integrator in integrators:
            r = result[run_key(name, integrator)]
            if "failure" in r:
                compile_s = r.get("compile_s")
                table.add_row(
                    name, integrator, "" if compile_s is None else f"{compile_s:.1f}", "failed"
                )
                continue
            relative = r.get("stride_rel_diff")
            table.add_row(
                name,
                integrator,
                f"{r['compile_s']:.1f}",
                f"{r['cycle_s']:.1f}",
                f"{r['cycle_tau0']:.0f}",
                str(r["steps_per_cycle"]),
                str(r["rejections_per_cycle"]),
                f"{r['ms_per_step']:.3f}",
                f"{r['stride']:.4f}",
                "" if relative is None else f"{100 * relative:+.2f} %",
            )
    console = Console(width=max(Console().width, 120))
    console.print(table)
    for name in designs:
        for integrator in integrators:
            r = result[run_key(name, integrator)]
            if "failure" in r:
                console.print(f"{name}, {integrator}: {r['failure']}")
    if "implicit" in integrators:
        console.print(f"implicit options: {result['implicit_options']}")
    if "main_job_cold_s" in result:
        console.print(
            f"main job (gelbots walk, {cycles} cycles): {result['main_job_cold_s']:.1f} s cold "
            f"cache, {result['main_job_warm_s']:.1f} s warm cache; series "
            f"{result['main_job_series_mb']:.1f} MB"
        )
        for name, strides in result["main_job_strides"].items():
            console.print(f"  {name}: strides {', '.join(f'{s:.4f}' for s in strides)} Δ0")
    console.print(
        f"load average (1, 5, 15 min): {result['load_before']} before, {result['load_after']} after"
    )
    console.print(f"targets: main job < {TARGET_MAIN_S:g} s, one cycle < {TARGET_CYCLE_S:g} s")


def main() -> None:
    """Parse the options, run the measurements, print the table and the JSON line."""
    defaults = ImplicitOptions()
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-main", action="store_true", help="skip the full main job")
    parser.add_argument(
        "--main-only", action="store_true", help="only the main job (no per-cycle runs)"
    )
    parser.add_argument("--cycles", type=int, default=4, help="cycles of the main job")
    parser.add_argument(
        "--integrators",
        nargs="+",
        choices=INTEGRATORS,
        default=list(INTEGRATORS),
        help="integrators of the per-cycle runs (default: both)",
    )
    parser.add_argument(
        "--bot", choices=tuple(BOTS), default="default", help="bot of the per-cycle runs"
    )
    parser.add_argument("--dt-max", type=float, default=1e4, help="implicit dt_max, τ0")
    parser.add_argument("--error-tol", type=float, default=1e-3, help="implicit error_tol, Δ0")
    parser.add_argument(
        "--newton-tol", type=float, default=defaults.newton_tol, help="implicit newton_tol, Δ0"
    )
    parser.add_argument(
        "--preconditioner",
        choices=PRECONDITIONERS,
        default="block-jacobi",
        help=f"implicit preconditioner (ImplicitOptions default: {defaults.preconditioner})",
    )
    args = parser.parse_args()
    integrators = list(dict.fromkeys(args.integrators))
    options = ImplicitOptions(
        error_tol=args.error_tol,
        newton_tol=args.newton_tol,
        preconditioner=args.preconditioner,
    )
    result = {"cpu_count": os.cpu_count(), "bot": args.bot, "load_before": load_average()}
    if "implicit" in integrators:
        result["implicit_options"] = {"dt_max": args.dt_max} | dataclasses.asdict(options)
    if not args.no_main:
        result |= main_job(args.cycles)
    base = BOTS[args.bot]
    designs = {"noloops": base.with_(loop_blocks=()), "loops": base.with_(loop_blocks=("M",))}
    if args.main_only:
        designs, integrators = {}, []
    for name, design in designs.items():
        for integrator in integrators:
            numerics = integrator_numerics(integrator, options, args.dt_max)
            result[run_key(name, integrator)] = one_run(design, numerics)
        explicit = result.get(run_key(name, "explicit"), {})
        for integrator in integrators:
            r = result[run_key(name, integrator)]
            if integrator != "explicit" and "stride" in r and "stride" in explicit:
                r["stride_explicit"] = explicit["stride"]
                r["stride_rel_diff"] = r["stride"] / explicit["stride"] - 1.0
    result["load_after"] = load_average()
    print_table(result, designs, integrators, args.bot, args.cycles)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
