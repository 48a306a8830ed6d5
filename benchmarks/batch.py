"""Throughput of batched runs (jax.vmap over members): gels or gel bots per second.

Two kinds of member (``--mode``), each run batched and one by one:

* ``cube``: a neo-Hookean free cube of ``--size``^3 elements (phi0 = 0.1) with its own strand
  density c0 ∈ [1e-3, 3e-3] and temperature T ∈ [15, 25] °C, from the reference state to
  ``--t-end`` τ0 with the explicit adaptive step: :func:`gelbots.batch.simulate_batch`
  against :func:`gelbots.run.loop.advance_to` per member;
* ``bot``: the small three-block gel bot of tests/test_gelbot.py (2x2x4 | 6x2x2 | 2x2x4
  elements, no loops) between two plates (one fixed gap, friction 1e5), one cycle of the
  walking gait with fixed 60 τ0 steps (8 steps, 480 τ0; an observation per step and a phase
  change between steps); members differ in T_cold ∈ [14, 16] °C and T_hot ∈ [29, 31] °C:
  :func:`gelbots.run.lockstep.drive_together` of :func:`gelbots.run.loop.phases_program`
  against :func:`gelbots.run.loop.run_phases` per member.

The first call of every batch compiles; then the best of ``--repeats`` calls is timed. The
one-by-one runs use the members of the same batch (cubes: at most ``--sequential-max`` of
them, since every cube with its own c0 compiles its own step).

Usage::

    python benchmarks/batch.py [--mode cube bot] [--batches 1 8 64] [--device cpu|gpu]

Prints a table per mode and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import jax
import numpy as np
from _common import machine_info, select_device

from gelbots import batch, engine, lattice
from gelbots.physics.material import GelMaterial
from gelbots.protocol import walking_gait
from gelbots.run import lockstep
from gelbots.run.loop import advance_to, phases_program, protocol_phases, run_phases
from gelbots.scenarios.gelbot import GelBotDesign, build_gelbot, default_numerics

CUBE_NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=256)
BOT = GelBotDesign(end_size=(2, 2, 4), middle_size=(6, 2, 2), loop_blocks=())
BOT_STEP_TIME = 60.0


def timed(function, repeats: int) -> float:
    """Best wall time of ``repeats`` calls after one warm-up (compiling) call, s."""
    function()
    best = math.inf
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        best = min(best, time.perf_counter() - started)
    return best


class Cubes:
    """Free cubes: :func:`gelbots.batch.simulate_batch` against :func:`gelbots.run.loop.advance_to`."""

    unit = "gels"

    def __init__(self, size: int, t_end: float) -> None:
        self.t_end = t_end
        self.template = lattice.make_world(lattice.box((size,) * 3, GelMaterial(n=math.inf)), 20.0)
        self.title = f"{size}^3-element free cubes to t = {t_end:g} τ0, explicit"

    def members(self, count: int) -> list:
        """``count`` members: c0 in [1e-3, 3e-3], temperature in [15, 25] °C."""
        rng = np.random.default_rng(0)
        return [
            batch.member(
                self.template, materials=[GelMaterial(phi0=0.1, c0=float(c), n=math.inf)]
            ).with_schedule(float(t))
            for c, t in zip(rng.uniform(1e-3, 3e-3, count), rng.uniform(15, 25, count), strict=True)
        ]

    def batched(self, members) -> None:
        result = batch.simulate_batch(self.template, members, self.t_end, CUBE_NUMERICS)
        jax.block_until_ready(result.states)

    def one_by_one(self, members) -> None:
        for world in members:
            start = engine.init_state(world, CUBE_NUMERICS)
            jax.block_until_ready(advance_to(world, start, self.t_end, CUBE_NUMERICS))


class Bots:
    """Gel bots walking one gait cycle: lockstep programs against run_phases per member."""

    unit = "bots"

    def __init__(self) -> None:
        self.numerics = default_numerics()
        self.gap = build_gelbot(BOT)[2].plate_gap  # one gap for all: plates shared
        self.title = (
            "small gel bots (2x2x4 | 6x2x2 | 2x2x4), one gait cycle of 8 x 60 τ0 steps, explicit"
        )

    def members(self, count: int) -> list:
        """``count`` (phases, initial state): T_cold in [14, 16] °C, T_hot in [29, 31] °C."""
        rng = np.random.default_rng(0)
        runs = []
        for cold, hot in zip(rng.uniform(14, 16, count), rng.uniform(29, 31, count), strict=True):
            design = BOT.with_(cold=float(cold), hot=float(hot), plate_gap=self.gap)
            world, _, info = build_gelbot(design)
            gait = walking_gait(design.cold, design.hot, cycles=1, step_time=BOT_STEP_TIME)
            phases = protocol_phases(world, gait, BOT_STEP_TIME, 1.0).phases
            state = engine.init_state(world, self.numerics, positions=[info.initial_positions])
            runs.append((phases, state))
        return runs

    def batched(self, members) -> None:
        programs = [phases_program(p, s, self.numerics) for p, s in members]
        outcomes = lockstep.drive_together(programs)
        failed = [o.error for o in outcomes if o.error is not None]
        if failed:
            raise failed[0]
        jax.block_until_ready([o.value[0] for o in outcomes])

    def one_by_one(self, members) -> None:
        for phases, state in members:
            jax.block_until_ready(run_phases(phases, state, self.numerics)[0])


def measure(kind, batches, repeats: int, sequential_max: int) -> list[dict]:
    """Rows: batch size, batched and one-by-one seconds and members per second."""
    rows = []
    for count in batches:
        members = kind.members(count)
        batched = timed(lambda m=members: kind.batched(m), repeats)
        alone = members[: min(count, sequential_max)]
        sequential = timed(lambda m=alone: kind.one_by_one(m), repeats)
        rows.append(
            {
                "batch": count,
                "batched_s": batched,
                "per_s": count / batched,
                "one_by_one_members": len(alone),
                "one_by_one_s": sequential,
                "one_by_one_per_s": len(alone) / sequential,
            }
        )
    return rows


def print_table(kind, rows, device) -> None:
    unit = kind.unit
    print(f"{kind.title}; {device}")
    print(f"{'batch':>6} {'batched s':>10} {unit + '/s':>8}   {'one by one':>16} {unit + '/s':>8}")
    for r in rows:
        alone = f"{r['one_by_one_s']:.3f} s ({r['one_by_one_members']})"
        print(
            f"{r['batch']:>6} {r['batched_s']:>10.3f} {r['per_s']:>8.1f}   "
            f"{alone:>16} {r['one_by_one_per_s']:>8.1f}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("cube", "bot"), nargs="+", default=["cube", "bot"])
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--size", type=int, default=4, help="cube edge, elements")
    parser.add_argument("--t-end", type=float, default=100.0, help="cube run time, τ0")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--sequential-max", type=int, default=8, help="cubes run one by one")
    parser.add_argument("--device", choices=("cpu", "gpu"), default="cpu")
    args = parser.parse_args()
    device = select_device(args.device)
    results = {}
    with jax.default_device(device):
        for mode in args.mode:
            kind = Cubes(args.size, args.t_end) if mode == "cube" else Bots()
            limit = args.sequential_max if mode == "cube" else max(args.batches)
            rows = measure(kind, args.batches, args.repeats, limit)
            print_table(kind, rows, device)
            results[mode] = rows
    info = machine_info(device)
    print(
        json.dumps(
            {
                "benchmark": "batch",
                **info,
                "cube": {"size": args.size, "t_end": args.t_end},
                "bot_step_time": BOT_STEP_TIME,
                "results": results,
            }
        )
    )


if __name__ == "__main__":
    main()
