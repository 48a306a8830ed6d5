"""Peak memory of explicit runs of free cubes against the estimate of :mod:`gelbots.memory`.

Every size runs in a fresh process: build, evaluate the start state, a few compiled chunks and
one observation; the child reports its peak resident set size (``ru_maxrss``). Prints a table
and one JSON line.

Usage: ``python benchmarks/memory.py [SIZE ...]`` (default 8 24 40).
"""

from __future__ import annotations

import json
import subprocess
import sys

CHILD = """
import resource, sys
from gelbots import engine, integrators
from gelbots.run.loop import enter_world
from gelbots.scenarios import free_swelling
size = int(sys.argv[1])
setup = free_swelling.build(free_swelling.FreeSwellingSpec(size=size, t_end=10.0))
numerics = engine.Numerics(chunk_steps=8)
world = setup.phases[1].world
state = enter_world(world, setup.initial_state, numerics)
for _ in range(3):
    state = integrators.run_chunk(world, state, 1e9, numerics)
engine.observe(world, state)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
"""


def main(sizes: list[int]) -> None:
    from gelbots.memory import estimate_bytes, grid_counts

    rows = []
    for size in sizes:
        out = subprocess.run(
            [sys.executable, "-c", CHILD, str(size)], capture_output=True, text=True, check=True
        )
        elements, nodes = grid_counts((size,) * 3)
        peak = int(out.stdout.split()[-1])
        estimate = estimate_bytes([(size,) * 3])
        rows.append(
            {
                "size": size,
                "elements": elements,
                "nodes": nodes,
                "peak_mib": peak / 2**20,
                "estimate_mib": estimate / 2**20,
            }
        )
    print(f"{'size':>5} {'elements':>9} {'nodes':>8} {'peak MiB':>9} {'estimate MiB':>13}")
    for r in rows:
        print(
            f"{r['size']:>5} {r['elements']:>9} {r['nodes']:>8} {r['peak_mib']:>9.0f} "
            f"{r['estimate_mib']:>13.0f}"
        )
    print(json.dumps({"benchmark": "memory", "rows": rows}))


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [8, 24, 40])
