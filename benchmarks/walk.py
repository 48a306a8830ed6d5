"""Benchmark of the walking gel bot (``gelbots walk``) on this machine.

Measures, for the default bot without and with loops (l = 4 in M):

* ``compile_s``: time of the first evaluation of the world (init_state + observe: the jitted
  step chunk and the observation are compiled) minus the time of a second, identical one;
* ``cycle_s``: wall time of one gait cycle (report steps 2-6, until rest) after compilation,
  and the engine steps it took (``steps_per_cycle``, ``ms_per_step``);
* ``main_job_cold_s``, ``main_job_warm_s``: the whole default main job ``gelbots walk`` (both
  runs, 4 cycles, figures, animation, series) in a fresh process, first with an empty JAX
  compilation cache, then with the cache it filled (skip both with ``--no-main``).

Targets: main job < 120 s, one cycle < 10 s after compilation. Prints a table and one JSON line.

Usage: ``python benchmarks/walk.py [--no-main] [--cycles N]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import gelbots  # noqa: F401  (float64)
from gelbots import engine
from gelbots.driver import drive_protocol
from gelbots.protocol import Protocol
from gelbots.scenarios.gelbot import (
    GelBotDesign,
    build_gelbot,
    default_numerics,
    default_protocol,
)

TARGET_MAIN_S = 120.0
TARGET_CYCLE_S = 10.0


def main_job(cycles: int) -> tuple[float, float]:
    """Wall times of ``gelbots walk`` with default options in a fresh process, s: with an
    empty compilation cache, and again with the cache the first run filled."""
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
    return times[0], times[1]


def one_design(design: GelBotDesign) -> dict:
    """Compile time and the wall time of one cycle after compilation for one design."""
    numerics = default_numerics()
    world, _, info = build_gelbot(design)

    def evaluate():
        started = time.perf_counter()
        state = engine.init_state(world, numerics, positions=[info.initial_positions])
        engine.observe(world, state)
        return state, time.perf_counter() - started

    _, first = evaluate()
    state, second = evaluate()
    protocol = default_protocol(design, cycles=1)
    n_initial = len(protocol.initial)
    start = drive_protocol(world, state, Protocol(protocol.regions, protocol.initial), numerics)
    steps_before = int(start.state.steps)
    started = time.perf_counter()
    run = drive_protocol(
        start.world, start.state, protocol, numerics, sinks=(), start_step=n_initial
    )
    cycle = time.perf_counter() - started
    steps = int(run.state.steps) - steps_before
    return {
        "compile_s": first - second,
        "cycle_s": cycle,
        "cycle_tau0": run.records[-1].t_end - run.records[0].t_start,
        "steps_per_cycle": steps,
        "ms_per_step": 1e3 * cycle / max(steps, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-main", action="store_true", help="skip the full main job")
    parser.add_argument("--cycles", type=int, default=4, help="cycles of the main job")
    args = parser.parse_args()
    result = {"cpu_count": os.cpu_count()}
    if not args.no_main:
        result["main_job_cold_s"], result["main_job_warm_s"] = main_job(args.cycles)
    base = GelBotDesign()
    for name, design in (("noloops", base.with_(loop_blocks=())), ("loops", base)):
        result[name] = one_design(design)

    from rich.console import Console
    from rich.table import Table

    table = Table(title="gelbots walk benchmark (default bot, this machine)")
    for column in ("run", "compile s", "cycle s", "cycle τ0", "steps", "ms/step"):
        table.add_column(column, justify="right")
    for name in ("noloops", "loops"):
        r = result[name]
        table.add_row(
            name,
            f"{r['compile_s']:.1f}",
            f"{r['cycle_s']:.1f}",
            f"{r['cycle_tau0']:.0f}",
            str(r["steps_per_cycle"]),
            f"{r['ms_per_step']:.3f}",
        )
    console = Console()
    console.print(table)
    if "main_job_s" in result:
        console.print(
            f"main job (gelbots walk, {args.cycles} cycles): {result['main_job_s']:.1f} s"
        )
    console.print(f"targets: main job < {TARGET_MAIN_S:g} s, one cycle < {TARGET_CYCLE_S:g} s")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
