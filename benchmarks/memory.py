"""Memory of the explicit gLSM step per element, and a 10^6-element gel (100^3) in practice.

Builds a neo-Hookean free cube of ``--size``^3 elements, compiles one explicit step attempt
(:func:`gelbots.engine.step`) and reads XLA's ``memory_analysis()`` of the compiled program
(arguments: world + state; outputs: the new state; temporaries), then runs ``--steps`` steps
through the engine's compiled chunk and reports the wall time. The sizes of the live arrays
(world and state) are also summed directly. Everything is also given per element.

Usage::

    python benchmarks/memory.py [--size 100] [--steps 3] [--device cpu|gpu]

Prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import time

import jax
import jax.numpy as jnp
from _common import select_device

from gelbots import engine, lattice
from gelbots.physics.material import GelMaterial

MATERIAL = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
BUDGET_GIB = 24.0


def tree_bytes(tree) -> int:
    """Sum of the sizes of the array leaves of a pytree, bytes."""
    return sum(int(jnp.asarray(a).nbytes) for a in jax.tree_util.tree_leaves(tree))


def measure(size: int, steps: int) -> dict:
    """Memory figures and step time of a size^3 free cube (explicit step)."""
    elements = size**3
    world = lattice.make_world(lattice.box((size,) * 3, MATERIAL), temperature=15.0)
    numerics = engine.Numerics(dt=0.2, dt_max=0.2, chunk_steps=steps)
    started = time.perf_counter()
    state = jax.block_until_ready(engine.init_state(world, numerics))
    init_s = time.perf_counter() - started
    compiled = jax.jit(engine.step, static_argnums=1).lower(world, numerics, state, 1e12).compile()
    analysis = compiled.memory_analysis()
    started = time.perf_counter()
    result = jax.block_until_ready(engine.explicit_chunk(world, state, 1e12, numerics))
    run_s = time.perf_counter() - started
    if int(result.steps) != steps:
        raise RuntimeError(f"{int(result.steps)} of {steps} steps accepted")
    figures = {
        "world_bytes": tree_bytes(world),
        "state_bytes": tree_bytes(state),
    }
    if analysis is not None:
        figures |= {
            "xla_argument_bytes": analysis.argument_size_in_bytes,
            "xla_output_bytes": analysis.output_size_in_bytes,
            "xla_temp_bytes": analysis.temp_size_in_bytes,
        }
        figures["xla_total_bytes"] = (
            analysis.argument_size_in_bytes
            + analysis.output_size_in_bytes
            + analysis.temp_size_in_bytes
            - analysis.alias_size_in_bytes
        )
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
    return {
        "size": size,
        "elements": elements,
        **figures,
        "per_element": {k: v / elements for k, v in figures.items()},
        "process_peak_rss_bytes": peak_rss,
        "init_s": init_s,
        "steps": steps,
        "s_per_step": run_s / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=100)
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    args = parser.parse_args()
    device = select_device(args.device)
    with jax.default_device(device):
        r = measure(args.size, args.steps)
    gib = 2.0**30
    print(f"explicit step, {args.size}^3 = {r['elements']:.3g} elements, {device}")
    print(f"{'quantity':<22} {'MiB':>10} {'bytes/element':>14}")
    for key, value in r["per_element"].items():
        print(f"{key:<22} {r[key] / 2**20:>10.1f} {value:>14.0f}")
    print(
        f"process peak RSS: {r['process_peak_rss_bytes'] / gib:.2f} GiB (budget {BUDGET_GIB} GiB)"
    )
    print(f"init (compile + evaluate) {r['init_s']:.1f} s; {r['s_per_step']:.2f} s per step")
    total = r.get("xla_total_bytes", r["world_bytes"] + 2 * r["state_bytes"])
    r["fits_budget"] = total < BUDGET_GIB * gib
    print(f"fits {BUDGET_GIB} GiB: {r['fits_budget']} ({total / gib:.2f} GiB)")
    print(json.dumps({"benchmark": "memory", "device": str(device), **r}))


if __name__ == "__main__":
    main()
