"""Protocol driver (gelbots.driver): step order, clock, temperatures, rest, resume, no recompiles."""

import numpy as np
import pytest

import gelbots  # noqa: F401  (float64)
from gelbots import engine, lattice
from gelbots.driver import drive_protocol, step_schedule
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.protocol import Protocol, ProtocolStep

MATERIAL = GelMaterial(n=float("inf"))  # docs/model.md §3: phi0 = 0.1, c0 v0 = 1e-3, neo-Hookean
NUMERICS = engine.Numerics(dt=0.5, dt_max=2.0)


def two_block_world():
    gel = lattice.blocks(
        [
            lattice.Block((2, 2, 2), (0, 0, 0), MATERIAL, "A"),
            lattice.Block((2, 2, 2), (2, 0, 0), MATERIAL, "B"),
        ]
    )
    return lattice.make_world(gel, temperature=30.0)


def fixed_protocol(cycles=2):
    return Protocol(
        regions=("A", "B"),
        initial=(ProtocolStep("start", {"A": 30.0, "B": 30.0}, duration=5.0),),
        cycle=(
            ProtocolStep("cool A", {"A": 15.0}, duration=7.0),
            ProtocolStep("cool B", {"B": 20.0}, duration=3.0, ramp=2.0),
            ProtocolStep("heat both", {"A": 30.0, "B": 30.0}, duration=4.0),
        ),
        cycles=cycles,
    )


@pytest.fixture(scope="module")
def world():
    return two_block_world()


def test_records_follow_the_protocol_clock_and_temperatures(world):
    protocol = fixed_protocol()
    seen = []
    run = drive_protocol(
        world,
        engine.init_state(world, NUMERICS),
        protocol,
        NUMERICS,
        on_step_end=lambda record, state: seen.append((record, float(state.t))),
    )
    plans = list(protocol.step_plans())
    assert len(run.records) == len(plans) == 7
    t = 0.0
    for k, (record, plan) in enumerate(zip(run.records, plans, strict=True)):
        assert record.index == k
        assert (record.cycle, record.step_in_cycle, record.name) == (
            plan.cycle,
            plan.index,
            plan.name,
        )
        assert record.t_start == pytest.approx(t, abs=1e-12)
        assert record.duration == pytest.approx(plan.max_duration, abs=1e-12)
        assert dict(record.temperatures) == dict(zip(("A", "B"), plan.temperatures))
        assert record.at_rest is None
        t = record.t_end
    # the hook saw every step, with the state at its end
    assert [r for r, _ in seen] == list(run.records)
    assert [s for _, s in seen] == [r.t_end for r in run.records]
    assert float(run.state.t) == pytest.approx(5.0 + 2 * 14.0, abs=1e-12)
    # the element temperatures at the end are the last step's targets
    temps = engine.observe(run.world, run.state)["gels"][0]["temperature"]
    assert np.all(temps == 30.0)


def test_ramp_goes_linearly_from_the_previous_temperature(world):
    protocol = fixed_protocol(cycles=1)
    frames = []
    drive_protocol(
        world,
        engine.init_state(world, NUMERICS),
        protocol,
        NUMERICS,
        sinks=lambda t, state, obs: frames.append((t, obs["gels"][0]["temperature"])),
        observe_every=1.0,
    )
    region = np.asarray(world.region_index[0])
    b = region == world.region_names.index("B")
    # "cool B" starts at t = 12 and ramps 30 -> 20 °C over 2 τ0: 25 °C at t = 13
    at = {round(t, 9): temp for t, temp in frames}
    assert at[13.0][b] == pytest.approx(25.0, abs=1e-9)
    assert at[14.0][b] == pytest.approx(20.0, abs=1e-9)
    assert at[13.0][~b] == pytest.approx(15.0, abs=1e-12)  # A stays at its cold value


def test_switching_temperatures_does_not_recompile(world):
    numerics = engine.Numerics(dt=0.5, dt_max=2.0, chunk_steps=64)  # a fresh static config
    state = engine.init_state(world, numerics)
    protocol = fixed_protocol(cycles=2)
    first = Protocol(regions=protocol.regions, initial=protocol.initial[:1], cycles=0)
    drive_protocol(world, state, first, numerics)
    compiled = engine._run_chunk._cache_size()
    drive_protocol(world, state, protocol, numerics)
    assert engine._run_chunk._cache_size() == compiled


def test_until_rest_steps_stop_at_rest_after_the_settle_time(world):
    tol = 1e-4
    protocol = Protocol(
        regions=("A", "B"),
        initial=(
            ProtocolStep(
                "start", {"A": 30.0, "B": 30.0}, until_rest=True, speed_tol=tol, t_cap=400
            ),
            ProtocolStep("cool A", {"A": 15.0}, until_rest=True, speed_tol=tol, t_cap=400),
            ProtocolStep("cap", {"B": 15.0}, until_rest=True, speed_tol=1e-12, t_cap=3.0),
        ),
    )
    run = drive_protocol(
        world, engine.init_state(world, NUMERICS), protocol, NUMERICS, settle_time=2.0
    )
    start, cool, cap = run.records
    assert start.at_rest and cool.at_rest and not cap.at_rest
    # swelling a 2-element block takes tens of τ0 (docs/model.md §8.2: τ1 ≈ 4h²/(π² D)), far
    # more than the settle time, and ends before the cap
    assert 10.0 < cool.duration < 400.0
    assert cap.duration == pytest.approx(3.0, abs=1e-12)
    assert engine.max_node_speed(run.state) > 1e-12


def test_resuming_from_a_step_end_gives_the_same_run(world):
    protocol = fixed_protocol()
    states = []
    full = drive_protocol(
        world,
        engine.init_state(world, NUMERICS),
        protocol,
        NUMERICS,
        on_step_end=lambda record, state: states.append(state),
    )
    resumed = drive_protocol(world, states[2], protocol, NUMERICS, start_step=3)
    assert [r.index for r in resumed.records] == [3, 4, 5, 6]
    assert resumed.records == full.records[3:]
    np.testing.assert_array_equal(
        np.asarray(resumed.state.positions[0]), np.asarray(full.state.positions[0])
    )


def test_step_schedule_has_fixed_shapes():
    protocol = fixed_protocol()
    shapes = {
        (np.shape(s.times), np.shape(s.values), np.shape(s.ramp))
        for s in (step_schedule(plan, 10.0 * k) for k, plan in enumerate(protocol.step_plans()))
    }
    assert shapes == {((2,), (2, 2), ())}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start_step": 8}, "start_step"),
        ({"start_step": -1}, "start_step"),
        ({"start_step": 1.0}, "start_step"),
        ({"settle_time": 0.0}, "settle_time"),
    ],
)
def test_bad_arguments_are_rejected(world, kwargs, match):
    with pytest.raises(GelbotsInputError, match=match):
        drive_protocol(world, engine.init_state(world, NUMERICS), fixed_protocol(), **kwargs)


def test_protocol_regions_must_match_the_world(world):
    protocol = Protocol(
        regions=("A",), initial=(ProtocolStep("only A", {"A": 20.0}, duration=1.0),)
    )
    with pytest.raises(GelbotsInputError, match="regions"):
        drive_protocol(world, engine.init_state(world, NUMERICS), protocol)
