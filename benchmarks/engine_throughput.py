"""Throughput of the full gLSM step: element-steps per second for free cubes.

One compiled chunk of ``--steps`` step attempts (kinematics, p_U, forces, drag, guards,
stability estimate, forward Euler, adaptive-dt bookkeeping) of a fixed dt (``--dt``, default
0.2 tau0, or the stability cap where that is shorter: the table's "dt tau0" is the mean step
taken; the 32^3 neo cube's explicit steps are capped at 0.78 tau0) is timed after a warm-up call (best of ``--repeats``, every model and size timed in
turn in each round, so that their ratios hold on a machine whose load changes); the compile
time is that of :func:`gelbots.engine.init_state` and the warm-up, which compile the chunk (and
build the p_U and zeta tables of :mod:`gelbots.tables` on first use). ``--integrator
implicit`` times backward-Euler steps instead (:mod:`gelbots.implicit`, default dt 4 tau0, the
examples' largest, every converged step accepted: ``error_tol = inf``).
Models: ``neo`` (neo-Hookean, phi0 = 0.1, c0 = 1e-3) and ``loops`` (FJC with loops, n = l = 4,
phi0 = 0.3, c0 = 5e-4, steady p_U, shared-end-to-end strands), 20 °C; ``<model>+light`` adds
the light stimulus (:mod:`gelbots.stimuli.light`: uniform full light from above with
Beer-Lambert attenuation through the current geometry, and the chromophore update), the cost
of light on an explicit step (docs/light.md); ``<model>+chemistry`` adds the chemistry
stimulus (:mod:`gelbots.stimuli.chemistry`: a solution box of ceil(1.5 size)^3 cells of
1 Delta0 centred on the cube, reagent held at 1 and the bath temperature on every face, a
reacting and heating catalyst in the gel; the box stepped every 1 tau0, its default interval:
every 5 steps at dt 0.2, every step at dt >= 1; two backward-Euler solves per box step,
docs/chemistry.md). The machine may be
shared: the 1-minute load average is printed with the table; compare runs made back to back.

``--settle T`` times the chunk T tau0 into the run (the cubes swollen on, the box near its
steady state) and ``--max-interval`` lets the box's interval grow up to it while its fields
change slowly (docs/chemistry.md).

Usage::

    python benchmarks/engine_throughput.py --sizes 8 16 32 64 --steps 200
    python benchmarks/engine_throughput.py --models neo neo+chemistry --sizes 32 --integrator implicit --steps 5

Prints a table and, last, one JSON line with all results.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time

import jax
import jax.numpy as jnp
from _common import machine_info, print_table

from gelbots import engine, integrators, lattice, solution
from gelbots.implicit import ImplicitOptions
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to
from gelbots.stimuli.chemistry import CHEMISTRY, chemistry_stimulus, face_conditions
from gelbots.stimuli.light import LIGHT, Uniform, light_stimulus

MODELS = {
    "neo": GelMaterial(phi0=0.1, c0=1e-3, n=math.inf),
    "loops": GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4),
}
LIT = "+light"
FUEL = "+chemistry"
CHOICES = (*MODELS, *(name + extra for name in MODELS for extra in (LIT, FUEL)))


def _solution_box(size: int) -> solution.SolutionBox:
    cells = math.ceil(1.5 * size)
    lower = 0.5 * (size - cells)
    return solution.SolutionBox(jnp.full(3, float(lower)), jnp.ones(3), (cells,) * 3)


def _material(model: str) -> str:
    """The material of a model name (``neo+chemistry`` -> ``neo``)."""
    return model.removesuffix(LIT).removesuffix(FUEL)


def make_world(model: str, size: int, max_interval: float | None = None):
    """The size^3 free cube of ``model`` (a material of MODELS, optionally ``+light`` or
    ``+chemistry``; with chemistry, the box's longest interval ``max_interval``, tau0, default
    a fixed interval of 1 tau0)."""
    material = MODELS[_material(model)]
    world = lattice.make_world(lattice.box((size, size, size), material), temperature=20.0)
    if model.endswith(LIT):
        world = world.with_stimulus(LIGHT, light_stimulus([("lamp", Uniform(), 1.0)]))
    if model.endswith(FUEL):
        fuel = chemistry_stimulus(
            _solution_box(size),
            world,
            reagent_faces=face_conditions([(1.0, 0.0)] * 6),
            heat_faces=face_conditions([(0.0, 0.0)] * 6),
            rate=0.05,
            heat_rise=1.0,
            max_interval=max_interval,
        )
        world = world.with_stimulus(CHEMISTRY, fuel)
    return world


def prepare(
    model: str,
    size: int,
    steps: int,
    integrator: str,
    dt: float,
    settle: float = 0.0,
    max_interval: float | None = None,
) -> dict:
    """Compile and warm up one chunk of ``steps`` attempts of ``dt`` (tau0) by ``integrator``
    on a size^3 cube of ``model``, started ``settle`` tau0 into its run (0: at its start)."""
    world = make_world(model, size, max_interval)
    numerics = engine.Numerics(
        dt=dt,
        dt_max=dt,
        chunk_steps=steps,
        grow_after=10**9,
        integrator=integrator,
        implicit=ImplicitOptions(error_tol=math.inf) if integrator == "implicit" else None,
    )
    start = time.perf_counter()
    state = jax.block_until_ready(engine.init_state(world, numerics))
    if settle > 0.0:
        state = jax.block_until_ready(advance_to(world, state, settle, numerics))
    chunk = functools.partial(integrators.run_chunk, world, state, 1e12, numerics)
    jax.block_until_ready(chunk())  # warm-up: the chunk compiled
    compile_s = time.perf_counter() - start
    return {
        "model": model,
        "size": size,
        "steps": steps,
        "compile_s": compile_s,
        "chunk": chunk,
        "t0": float(state.t),
        "steps0": int(state.steps),
    }


def time_chunk(case: dict) -> tuple[float, float]:
    """Wall and CPU seconds of one chunk of case of :func:`prepare` (and its mean step, tau0,
    in ``case["mean_dt"]``: ``--dt`` unless the stability cap holds the steps shorter)."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = jax.block_until_ready(case["chunk"]())
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    accepted = int(result.steps) - case["steps0"]
    if accepted != case["steps"]:
        raise RuntimeError(
            f"{case['model']} {case['size']}^3: {accepted} of {case['steps']} steps accepted"
        )
    case["mean_dt"] = (float(result.t) - case["t0"]) / case["steps"]
    return wall, cpu


def measure_all(cases: list[dict], repeats: int) -> list[dict]:
    """The best of ``repeats`` chunks of every case, the cases timed in turn in each round
    (so that a change of the machine's load falls on all of them alike: their ratios are
    steadier than their times)."""
    best = [(math.inf, math.inf) for _ in cases]
    for _ in range(repeats):
        for i, case in enumerate(cases):
            wall, cpu = time_chunk(case)
            best[i] = (min(best[i][0], wall), min(best[i][1], cpu))
    rows = []
    plain = {
        (case["model"], case["size"]): wall
        for case, (wall, _) in zip(cases, best, strict=True)
        if case["model"] in MODELS
    }
    for case, (wall, cpu) in zip(cases, best, strict=True):
        size, steps = case["size"], case["steps"]
        base = (_material(case["model"]), size)
        element_steps = size**3 * steps
        rows.append(
            {
                "model": case["model"],
                "size": size,
                "elements": size**3,
                "steps": steps,
                "compile_s": case["compile_s"],
                "run_s": wall,
                "cpu_s": cpu,
                "ms_per_step": 1e3 * wall / steps,
                "mean_dt": case["mean_dt"],
                "element_steps_per_s": element_steps / wall,
                "element_steps_per_cpu_s": element_steps / cpu,
                # against the same material alone (None: not measured in this run)
                "ratio_to_plain": wall / plain[base] if base in plain else None,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 32, 64])
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument(
        "--models", nargs="+", choices=CHOICES, default=["neo", "loops", "neo" + LIT]
    )
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--integrator", choices=("explicit", "implicit"), default="explicit")
    parser.add_argument("--dt", type=float, help="tau0 (default 0.2 explicit, 4 implicit)")
    parser.add_argument(
        "--settle", type=float, default=0.0, help="time the chunk this many tau0 into the run"
    )
    parser.add_argument(
        "--max-interval",
        type=float,
        help="the box's longest interval, tau0 (default: a fixed interval of 1 tau0)",
    )
    args = parser.parse_args()
    dt = args.dt or (4.0 if args.integrator == "implicit" else 0.2)
    cases = [
        prepare(m, s, args.steps, args.integrator, dt, args.settle, args.max_interval)
        for m in args.models
        for s in args.sizes
    ]
    rows = measure_all(cases, args.repeats)
    print_table(
        [
            ("model", "<14"),
            ("elements", ">9"),
            ("compile s", ">9.2f"),
            ("dt tau0", ">8.3f"),
            ("ms/step", ">9.3f"),
            ("el-steps/s", ">11.3g"),
            ("el-steps/cpu-s", ">14.3g"),
            ("x alone", ">8"),
        ],
        [
            (
                r["model"],
                f"{r['size']}^3",
                r["compile_s"],
                r["mean_dt"],
                r["ms_per_step"],
                r["element_steps_per_s"],
                r["element_steps_per_cpu_s"],
                "-" if r["ratio_to_plain"] is None else f"{r['ratio_to_plain']:.2f}",
            )
            for r in rows
        ],
    )
    info = machine_info(jax.devices()[0])
    settings = {
        "integrator": args.integrator,
        "dt": dt,
        "settle": args.settle,
        "max_interval": args.max_interval,
    }
    print(json.dumps({"benchmark": "engine_throughput", **info, **settings, "results": rows}))


if __name__ == "__main__":
    main()
