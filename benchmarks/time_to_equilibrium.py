"""Wall time to equilibrium of a free cube after a temperature jump, explicit vs implicit.

A neo-Hookean cube (phi0 = 0.1, c0 = 1e-3) of size^3 elements starts at its free-swelling
equilibrium at 30 °C (reference lattice scaled by lam(30 °C)) and is cooled to 15 °C. The run
stops when every element stretch V^(1/3) is within ``--tol`` (relative) of the free-swelling
root at 15 °C (:func:`gelbots.equilibrium.free_swelling_stretch`); the check runs after every
compiled chunk (``--explicit-chunk`` explicit attempts, one implicit step). Compilation is
timed separately (a first, identical run), so ``run_s`` is the wall time of a second run.

Usage::

    python benchmarks/time_to_equilibrium.py --sizes 16 32 [--device cpu|gpu]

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

from gelbots import engine, lattice
from gelbots.equilibrium import free_swelling_stretch
from gelbots.implicit import ImplicitOptions
from gelbots.physics.material import GelMaterial

MATERIAL = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
HOT, COLD = 30.0, 15.0


def select_device(name: str):
    """The first JAX device of a platform ("cpu" or "gpu"); exits with a message if absent."""
    try:
        return jax.devices(name)[0]
    except RuntimeError:
        sys.exit(
            f"no {name} device: install jax with CUDA (pip install -e . 'jax[cuda12]') "
            f"or use --device cpu"
        )


def numerics_for(integrator: str, explicit_chunk: int, error_tol: float) -> engine.Numerics:
    """Explicit: the engine defaults (adaptive, capped at the stability estimate); implicit:
    dt up to 1e6 tau0 under the error controller, one step per chunk."""
    if integrator == "explicit":
        return engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=explicit_chunk)
    return engine.Numerics(
        dt=0.5,
        dt_max=1e6,
        chunk_steps=1,
        integrator="implicit",
        implicit=ImplicitOptions(error_tol=error_tol),
    )


def run_once(world, numerics, positions, root: float, tol: float, t_cap: float) -> dict:
    """Advance chunk by chunk until max |V^(1/3)/root - 1| <= tol; wall time and counts."""
    started = time.perf_counter()
    state = engine.init_state(world, numerics, positions=positions)
    error = math.inf
    while float(state.t) < t_cap:
        state = engine.run_chunk(world, state, t_cap, numerics)
        if int(state.status) != 0:
            raise RuntimeError(f"step failure at t = {float(state.t)}")
        volume = engine.observe(world, state)["gels"][0]["volume"]
        error = float(np.max(np.abs(np.cbrt(volume) / root - 1.0)))
        if error <= tol:
            break
    return {
        "wall_s": time.perf_counter() - started,
        "t_tau0": float(state.t),
        "steps": int(state.steps),
        "rejections": int(state.rejections),
        "error": error,
    }


def measure(size: int, integrator: str, args) -> dict:
    """Compile run, then the timed run, for one cube size and integrator."""
    world = lattice.make_world(lattice.box((size,) * 3, MATERIAL), temperature=COLD)
    hot = free_swelling_stretch(MATERIAL, HOT)
    root = free_swelling_stretch(MATERIAL, COLD)
    positions = [np.asarray(world.gels[0].reference_positions) * hot]
    numerics = numerics_for(integrator, args.explicit_chunk, args.error_tol)
    first = run_once(world, numerics, positions, root, args.tol, args.t_cap)
    second = run_once(world, numerics, positions, root, args.tol, args.t_cap)
    return {
        "size": size,
        "elements": size**3,
        "integrator": integrator,
        "compile_s": max(first["wall_s"] - second["wall_s"], 0.0),
        "run_s": second["wall_s"],
        **{k: v for k, v in second.items() if k != "wall_s"},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 32])
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    parser.add_argument("--tol", type=float, default=1e-4, help="relative stretch tolerance")
    parser.add_argument("--error-tol", type=float, default=1e-2, help="implicit error_tol, Δ0")
    parser.add_argument("--explicit-chunk", type=int, default=32)
    parser.add_argument("--t-cap", type=float, default=1e6)
    parser.add_argument("--integrators", nargs="+", default=["explicit", "implicit"])
    args = parser.parse_args()
    device = select_device(args.device)
    with jax.default_device(device):
        rows = [measure(s, i, args) for s in args.sizes for i in args.integrators]
    header = (
        f"{'size':>6} {'integrator':<9} {'compile s':>9} {'run s':>8} {'t τ0':>9} "
        f"{'steps':>6} {'rejects':>7} {'error':>8}"
    )
    print(header)
    print("-" * len(header))
    for r in rows:
        print(
            f"{r['size']:>4}^3 {r['integrator']:<9} {r['compile_s']:>9.2f} {r['run_s']:>8.2f} "
            f"{r['t_tau0']:>9.4g} {r['steps']:>6} {r['rejections']:>7} {r['error']:>8.1e}"
        )
    speedups = {}
    for s in args.sizes:
        by = {r["integrator"]: r for r in rows if r["size"] == s}
        if {"explicit", "implicit"} <= set(by):
            speedups[str(s)] = by["explicit"]["run_s"] / by["implicit"]["run_s"]
            print(f"{s}^3: implicit is {speedups[str(s)]:.2f}x the speed of explicit")
    info = {
        "device": str(device),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "jax": jax.__version__,
        "load_average_1min": os.getloadavg()[0],
    }
    print(
        json.dumps(
            {"benchmark": "time_to_equilibrium", **info, "speedup": speedups, "results": rows}
        )
    )


if __name__ == "__main__":
    main()
