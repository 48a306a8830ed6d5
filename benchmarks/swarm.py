"""Cost of a swarm step against the number of bots (the pruned gel-gel repulsion is O(G)), and
one swarm run end to end with where its time goes.

Step cost (the default): for each count of default-size bots (4x4x8 end blocks, a 12x4x4
middle block) in a row between the gelbot's plates, ``--gap`` Δ0 apart (default 0.3: every
neighbour inside the repulsion range r_c = 0.5, so every bot is in contact), one compiled
chunk of ``--steps`` explicit step attempts is timed after a warm-up (best of ``--repeats``;
fixed dt, so every count does the same steps). The issue's target: 16 bots cost at most 2.5x
per bot what 2 bots cost per bot.

End to end (``--run``): ``--bots`` default bots walk ``--cycles`` cycles of the walking gait
(steps until rest, the swarm examples' settings: friction 1e5, rest at 3e-5 Δ0/τ0 capped at
``--step-time`` τ0, the soft contact r_c = 1, ε_r = 2.5e-3), side by side in lanes
(``--layout lanes``, 10 Δ0 apart in y: a default bot is 7 Δ0 wide swollen, so out of each
other's range; at 6 Δ0 the swollen bots overlapped) or in a row along x
(``--layout row``, 3 Δ0 apart: the fast bot behind meets the next); timed in phases: build,
the run (compilation included; the first observation interval is reported apart), the
summary, the figures (and the GIF among them); each in wall and in CPU seconds (the
process's, all threads).

The machine may be shared: the 1-minute load average is printed with the table, and the CPU
times are the ones to compare on a busy machine.

Usage::

    python benchmarks/swarm.py --bots 1 2 4 8 16 --steps 100
    python benchmarks/swarm.py --run --bots 8 --cycles 2

Prints a table and, last, one JSON line with all results.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import jax
from _common import machine_info, print_table

from gelbots import engine, scenario_run
from gelbots.scenarios import registry

BOT_LENGTH = 20  # elements along x of a default bot


def swarm_config(bots: int, gap: float):
    """A swarm file of ``bots`` default bots in a row, ``gap`` apart at the start (Δ0)."""
    stretch = 1.1467  # the default bot's start stretch (free swelling at 30 °C)
    entries = [
        {"name": f"bot{i}", "position": [i * (BOT_LENGTH * stretch + gap), 0.0]}
        for i in range(bots)
    ]
    data = {
        "title": f"{bots} bots",
        "scenario": {"kind": "swarm", "bots": entries},
        "protocol": {"gait": "walking", "cycles": 1},
    }
    return registry.validate_data(data, "benchmark").resolved()


def measure(bots: int, gap: float, steps: int, repeats: int) -> dict:
    """Compile and time one chunk of ``steps`` attempts of a swarm of ``bots`` bots."""
    built = registry.build(swarm_config(bots, gap))
    numerics = engine.Numerics(dt=0.1, dt_max=0.1, chunk_steps=steps, grow_after=10**9)
    start = time.perf_counter()
    state = jax.block_until_ready(
        engine.init_state(built.world, numerics, positions=list(built.state.positions))
    )
    jax.block_until_ready(engine.explicit_chunk(built.world, state, 1e12, numerics))
    compile_s = time.perf_counter() - start
    wall = math.inf
    for _ in range(repeats):
        w = time.perf_counter()
        result = jax.block_until_ready(engine.explicit_chunk(built.world, state, 1e12, numerics))
        wall = min(wall, time.perf_counter() - w)
    if int(result.steps) != steps:
        raise RuntimeError(f"{bots} bots: {int(result.steps)} of {steps} steps accepted")
    energy = float(engine.total_free_energy(built.world, state))
    return {
        "bots": bots,
        "gap": gap,
        "steps": steps,
        "compile_s": compile_s,
        "ms_per_step": 1e3 * wall / steps,
        "ms_per_step_per_bot": 1e3 * wall / steps / bots,
        "free_energy": energy,
    }


def run_config(bots: int, cycles: int, step_time: float, layout: str):
    """A swarm file of ``bots`` default bots walking ``cycles`` cycles (the examples'
    settings), in lanes along y or in a row along x (module doc)."""
    stretch = 1.1467
    if layout == "lanes":
        positions = [[0.0, 10.0 * i] for i in range(bots)]
    else:
        positions = [[i * (BOT_LENGTH * stretch + 3.0), 0.0] for i in range(bots)]
    entries = [{"name": f"bot{i}", "position": p} for i, p in enumerate(positions)]
    data = {
        "title": f"{bots} bots, {layout}",
        "scenario": {"kind": "swarm", "bots": entries},
        "plates": {"gap": "rule", "friction": 1e5},
        "repulsion": {"cutoff": 1.0, "strength": 2.5e-3},
        "protocol": {
            "gait": "walking",
            "cycles": cycles,
            "step_time": step_time,
            "until_rest": True,
            "speed_tol": 3e-5,
        },
        "numerics": {"dt_max": 4.0, "safety": 2.0},
        "outputs": {"series_every": 500.0, "checkpoint_every": 10000.0, "figures": False},
    }
    return registry.validate_data(data, "benchmark")


def run_end_to_end(bots: int, cycles: int, step_time: float, layout: str) -> dict:
    """One swarm run in a temporary directory, timed in phases (seconds of wall time, and
    the process's CPU time over the whole): build (to the world and start state), run
    (build to the last observation interval; the first one, compilation mostly, also apart),
    summary (the final checkpoint, reading the series back, the summary), figures."""
    cfg = run_config(bots, cycles, step_time, layout)
    marks = {}

    def mark(name):
        marks[name] = (time.perf_counter(), time.process_time())

    def on_start(plan, built):
        mark("built")
        marks["world"] = built  # the built scenario, for the figures

    def sink(t, state, observables):
        if "first_interval" not in marks:
            mark("first_interval")
        mark("last_interval")

    mark("start")
    with tempfile.TemporaryDirectory() as tmp:
        result = scenario_run.run_scenario(cfg, Path(tmp) / "run", sinks=(sink,), on_start=on_start)
        mark("done")
        data = registry.run_data(result.outcome)
        registry.write_figures(cfg, marks["world"], data, result.summary)
        mark("figures")
    summary = result.summary
    phases = {
        "build": ("start", "built"),
        "first_interval": ("built", "first_interval"),
        "run": ("built", "last_interval"),
        "summary": ("last_interval", "done"),
        "figures": ("done", "figures"),
        "total": ("start", "figures"),
    }
    times = {}
    for phase, (begin, end) in phases.items():
        times[f"{phase}_s"] = marks[end][0] - marks[begin][0]
        times[f"{phase}_cpu_s"] = marks[end][1] - marks[begin][1]
    return {
        "bots": bots,
        "cycles": cycles,
        "layout": layout,
        **times,
        "simulated_tau0": float(data.times[-1]),
        "accepted_steps": summary.get("accepted_steps"),
        "frames": len(data.times),
        "status": summary["status"],
        "stride_mean": summary["stride_mean"],
        "min_gap": summary["min_gap"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bots", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--gap", type=float, default=0.3)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--run", action="store_true", help="time one swarm run end to end")
    parser.add_argument("--cycles", type=int, default=2)
    parser.add_argument("--step-time", type=float, default=20000.0)
    parser.add_argument("--layout", choices=("lanes", "row"), default="lanes")
    args = parser.parse_args()
    info = machine_info(jax.devices()[0])
    if args.run:
        rows = [run_end_to_end(n, args.cycles, args.step_time, args.layout) for n in args.bots]
        columns = ("build", "first_interval", "run", "summary", "figures", "total")
        print_table(
            [("bots", ">5"), ("clock", ">6")]
            + [(f"{c.replace('_', ' ')} s", ">15.1f") for c in columns]
            + [("steps", ">8")],
            [
                (r["bots"], clock, *(r[f"{c}{suffix}"] for c in columns), r["accepted_steps"])
                for r in rows
                for clock, suffix in (("wall", "_s"), ("cpu", "_cpu_s"))
            ],
        )
        print(json.dumps({"benchmark": "swarm_run", **info, "results": rows}))
        return
    rows = [measure(n, args.gap, args.steps, args.repeats) for n in args.bots]
    base = next((r for r in rows if r["bots"] == 2), rows[0])["ms_per_step_per_bot"]
    for r in rows:
        r["per_bot_vs_2"] = r["ms_per_step_per_bot"] / base
    print_table(
        [
            ("bots", ">5"),
            ("compile s", ">10.1f"),
            ("ms/step", ">9.2f"),
            ("ms/step/bot", ">12.3f"),
            ("vs 2 bots", ">10.2f"),
        ],
        [
            (
                r["bots"],
                r["compile_s"],
                r["ms_per_step"],
                r["ms_per_step_per_bot"],
                r["per_bot_vs_2"],
            )
            for r in rows
        ],
    )
    print(json.dumps({"benchmark": "swarm", **info, "results": rows}))


if __name__ == "__main__":
    main()
