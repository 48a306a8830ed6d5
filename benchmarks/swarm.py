"""Cost of a swarm step against the number of bots: the pruned gel-gel repulsion is O(G).

For each count of default-size bots (4x4x8 end blocks, a 12x4x4 middle block) in a row between
the gelbot's plates, ``--gap`` Δ0 apart (default 0.3: every neighbour inside the repulsion
range r_c = 0.5, so every bot is in contact), one compiled chunk of ``--steps`` explicit step
attempts is timed after a warm-up (best of ``--repeats``; fixed dt, so every count does the
same steps). The issue's target: 16 bots cost at most 2.5x per bot what 2 bots cost per bot.
The machine may be shared: the 1-minute load average is printed with the table.

Usage::

    python benchmarks/swarm.py --bots 1 2 4 8 16 --steps 100

Prints a table (bots, compile s, ms per step, ms per step per bot, ratio of the per-bot cost
to that of 2 bots) and, last, one JSON line with all results.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
from _common import machine_info, print_table

from gelbots import engine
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bots", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--gap", type=float, default=0.3)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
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
    info = machine_info(jax.devices()[0])
    print(json.dumps({"benchmark": "swarm", **info, "results": rows}))


if __name__ == "__main__":
    main()
