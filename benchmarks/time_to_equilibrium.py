"""Wall time to equilibrium of a free cube after a temperature jump, explicit vs implicit.

A neo-Hookean cube (phi0 = 0.1, c0 = 1e-3) of size^3 elements starts at its free-swelling
equilibrium at 30 °C (reference lattice scaled by lam(30 °C)) and is cooled to 15 °C. The run
stops when every element stretch V^(1/3) is within ``--tol`` (relative) of the free-swelling
root at 15 °C (:func:`gelbots.equilibrium.free_swelling_stretch`); the check runs after every
compiled chunk (``--explicit-chunk`` explicit attempts, by default the engine's 256, so the
explicit run may go up to 255 steps past the first time it is within; one implicit step).
Compilation is timed separately: ``compile_s`` is the wall time of a first chunk from a fresh
state (compile plus one chunk of work), and ``run_s`` the best of ``--repeat`` whole runs
afterwards (this machine's timings vary by 20-30 % from run to run).

The implicit runs use each ``--error-tol`` (the largest local error accepted per step, Δ0: how
closely the trajectory is followed; every run reaches the same equilibrium) and each
``--preconditioners`` entry (``multigrid`` or ``block-jacobi``). ``inf`` is the end-state mode
(no error control): its first step is ``--end-state-dt`` τ0, far beyond the cube's slowest
relaxation time (about 700 τ0 at 32^3), so backward Euler goes to the equilibrium in one or two
steps without following the path.

Usage::

    python benchmarks/time_to_equilibrium.py --sizes 16 32 [--error-tol 1e-2 1 inf] [--device cpu|gpu]

Prints a table and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import numpy as np
from _common import machine_info, select_device

from gelbots import engine, integrators, lattice
from gelbots.equilibrium import free_swelling_stretch
from gelbots.implicit import ImplicitOptions
from gelbots.physics.material import GelMaterial

MATERIAL = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
HOT, COLD = 30.0, 15.0


def numerics_for(integrator: str, args, error_tol: float, preconditioner: str) -> engine.Numerics:
    """Explicit: the engine defaults (adaptive, capped at the stability estimate); implicit:
    dt from 0.5 tau0 (``args.end_state_dt`` when error_tol is inf) up to 1e9 tau0 under the
    error controller, one step per chunk."""
    if integrator == "explicit":
        return engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=args.explicit_chunk)
    return engine.Numerics(
        dt=args.end_state_dt if math.isinf(error_tol) else 0.5,
        dt_max=1e9,
        chunk_steps=1,
        integrator="implicit",
        implicit=ImplicitOptions(error_tol=error_tol, preconditioner=preconditioner),
    )


def run_once(
    world, numerics, positions, root: float, tol: float, t_cap: float, max_chunks=None
) -> dict:
    """Advance chunk by chunk until max |V^(1/3)/root - 1| <= tol (or ``max_chunks``); wall
    time and counts."""
    started = time.perf_counter()
    state = engine.init_state(world, numerics, positions=positions)
    error = math.inf
    chunks = 0
    while float(state.t) < t_cap and (max_chunks is None or chunks < max_chunks):
        chunks += 1
        state = integrators.run_chunk(world, state, t_cap, numerics)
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


def measure(size: int, integrator: str, args, error_tol=None, preconditioner=None) -> dict:
    """First chunk (compiles), then the best of the timed runs, for one cube size and integrator."""
    world = lattice.make_world(lattice.box((size,) * 3, MATERIAL), temperature=COLD)
    hot = free_swelling_stretch(MATERIAL, HOT)
    root = free_swelling_stretch(MATERIAL, COLD)
    positions = [np.asarray(world.gels[0].reference_positions) * hot]
    numerics = numerics_for(integrator, args, error_tol, preconditioner)
    first = run_once(world, numerics, positions, root, args.tol, args.t_cap, max_chunks=1)
    runs = [
        run_once(world, numerics, positions, root, args.tol, args.t_cap)
        for _ in range(max(args.repeat, 1))
    ]
    second = min(runs, key=lambda run: run["wall_s"])
    return {
        "size": size,
        "elements": size**3,
        "integrator": integrator,
        "error_tol": error_tol,
        "preconditioner": preconditioner,
        "compile_s": first["wall_s"],
        "run_s": second["wall_s"],
        **{k: v for k, v in second.items() if k != "wall_s"},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 32])
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    parser.add_argument("--tol", type=float, default=1e-4, help="relative stretch tolerance")
    parser.add_argument(
        "--error-tol",
        type=float,
        nargs="+",
        default=[1e-2, 1.0, math.inf],
        help="implicit error_tol, Δ0 (inf: end state only)",
    )
    parser.add_argument(
        "--end-state-dt", type=float, default=1e7, help="first implicit step when error_tol = inf"
    )
    parser.add_argument("--preconditioners", nargs="+", default=["multigrid"])
    parser.add_argument("--explicit-chunk", type=int, default=256)
    parser.add_argument("--repeat", type=int, default=1, help="timed runs; the best is shown")
    parser.add_argument("--t-cap", type=float, default=1e9)
    parser.add_argument("--integrators", nargs="+", default=["explicit", "implicit"])
    args = parser.parse_args()
    device = select_device(args.device)
    with jax.default_device(device):
        rows = []
        for size in args.sizes:
            if "explicit" in args.integrators:
                rows.append(measure(size, "explicit", args))
            if "implicit" in args.integrators:
                rows += [
                    measure(size, "implicit", args, tol, name)
                    for tol in args.error_tol
                    for name in args.preconditioners
                ]
    header = (
        f"{'size':>6} {'integrator':<9} {'error_tol':>9} {'precond':<12} {'compile s':>9} "
        f"{'run s':>8} {'t τ0':>9} {'steps':>6} {'rejects':>7} {'error':>8} {'speed':>6}"
    )
    print(header)
    print("-" * len(header))
    explicit_s = {r["size"]: r["run_s"] for r in rows if r["integrator"] == "explicit"}
    for r in rows:
        r["speedup"] = explicit_s[r["size"]] / r["run_s"] if r["size"] in explicit_s else None
        tol = "" if r["error_tol"] is None else f"{r['error_tol']:g}"
        speed = "" if r["speedup"] is None else f"{r['speedup']:.2f}x"
        print(
            f"{r['size']:>4}^3 {r['integrator']:<9} {tol:>9} {r['preconditioner'] or '':<12} "
            f"{r['compile_s']:>9.2f} {r['run_s']:>8.2f} {r['t_tau0']:>9.4g} {r['steps']:>6} "
            f"{r['rejections']:>7} {r['error']:>8.1e} {speed:>6}"
        )
    for r in rows:  # strict JSON has no infinity
        if r["error_tol"] is not None and math.isinf(r["error_tol"]):
            r["error_tol"] = "inf"
    info = machine_info(device)
    print(
        json.dumps({"benchmark": "time_to_equilibrium", **info, "results": rows}, allow_nan=False)
    )


if __name__ == "__main__":
    main()
