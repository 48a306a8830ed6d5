"""Throughput of batched runs (jax.vmap over worlds): gels per second for several batch sizes.

Every member is a neo-Hookean free cube of ``--size``^3 elements (phi0 = 0.1) with its own
strand density c0 and temperature, run from the reference state to ``--t-end`` tau0 with the
explicit adaptive step (:func:`gelbots.batch.simulate_batch`). The first call of each batch
size compiles; the second is timed (best of ``--repeats``). For comparison, the members of
the smallest batch are also run one after another with :func:`gelbots.engine.simulate`.

Usage::

    python benchmarks/batch.py [--batches 1 8 64] [--size 4] [--device cpu|gpu]

Prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import jax
import numpy as np

from gelbots import batch, engine, lattice
from gelbots.physics.material import GelMaterial

NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=256)


def select_device(name: str):
    """The first JAX device of a platform ("cpu" or "gpu"); exits with a message if absent."""
    try:
        return jax.devices(name)[0]
    except RuntimeError:
        sys.exit(
            f"no {name} device: install jax with CUDA (pip install -e . 'jax[cuda12]') "
            f"or use --device cpu"
        )


def members(template, count: int) -> list:
    """``count`` members: c0 in [1e-3, 3e-3], temperature in [15, 25] °C."""
    rng = np.random.default_rng(0)
    return [
        batch.member(
            template,
            materials=[GelMaterial(phi0=0.1, c0=float(c), n=math.inf)],
            temperature=float(t),
        )
        for c, t in zip(rng.uniform(1e-3, 3e-3, count), rng.uniform(15, 25, count), strict=True)
    ]


def timed(function, repeats: int) -> float:
    """Best wall time of ``repeats`` calls after one warm-up (compiling) call, s."""
    function()
    best = math.inf
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--size", type=int, default=4)
    parser.add_argument("--t-end", type=float, default=100.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    args = parser.parse_args()
    device = select_device(args.device)
    rows = []
    with jax.default_device(device):
        template = lattice.make_world(lattice.box((args.size,) * 3, GelMaterial(n=math.inf)), 20.0)
        for count in args.batches:
            worlds = members(template, count)

            def run(worlds=worlds):
                result = batch.simulate_batch(template, worlds, args.t_end, NUMERICS)
                jax.block_until_ready(result.states)

            seconds = timed(run, args.repeats)
            rows.append({"batch": count, "run_s": seconds, "gels_per_s": count / seconds})
        worlds = members(template, min(args.batches))

        def one_by_one():
            for w in worlds:
                state = engine.simulate(w, engine.init_state(w, NUMERICS), args.t_end, NUMERICS)
                jax.block_until_ready(state)

        sequential = len(worlds) / timed(one_by_one, args.repeats)
    print(f"{args.size}^3-element gels to t = {args.t_end:g} τ0, explicit, {device}")
    print(f"{'batch':>6} {'run s':>8} {'gels/s':>8}")
    for r in rows:
        print(f"{r['batch']:>6} {r['run_s']:>8.3f} {r['gels_per_s']:>8.1f}")
    print(f"one by one (engine.simulate): {sequential:.1f} gels/s")
    info = {
        "device": str(device),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "jax": jax.__version__,
        "load_average_1min": os.getloadavg()[0],
    }
    print(
        json.dumps(
            {
                "benchmark": "batch",
                **info,
                "size": args.size,
                "t_end": args.t_end,
                "sequential_gels_per_s": sequential,
                "results": rows,
            }
        )
    )


if __name__ == "__main__":
    main()
