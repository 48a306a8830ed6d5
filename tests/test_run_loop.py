"""The run program on protocols (gelbots.run.loop): one phase and one record per step, clock,
temperatures, ramps, rest after the settle time, resume at a step end, no recompiles."""

import numpy as np
import pytest

import gelbots  # noqa: F401  (float64)
from gelbots import engine, lattice
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.protocol import Protocol, ProtocolStep
from gelbots.run.loop import StepRecord, cap_warnings, enter_world, protocol_phases, run_phases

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


def run(world, protocol, observe_every=None, **kwargs):
    """run_phases of the protocol's phases from the initial state; returns (plan, state, records)."""
    plan = protocol_phases(world, protocol, observe_every, **kwargs.pop("phases", {}))
    state, records = run_phases(plan.phases, engine.init_state(world, NUMERICS), NUMERICS, **kwargs)
    return plan, state, records


@pytest.fixture(scope="module")
def world():
    return two_block_world()


@pytest.mark.slow
def test_records_follow_the_protocol_clock_and_temperatures(world):
    protocol = fixed_protocol()
    seen = []
    plan, state, records = run(
        world, protocol, on_step_end=lambda record, s: seen.append((record, float(s.t)))
    )
    steps = list(protocol.steps())
    assert len(records) == len(steps) == len(plan.phases) == 7
    t = 0.0
    for k, (record, placed) in enumerate(zip(records, steps, strict=True)):
        assert record.index == k
        assert (record.cycle, record.name) == (placed.cycle, placed.name)
        assert record.t_start == pytest.approx(t, abs=1e-12)
        assert record.duration == pytest.approx(placed.max_duration, abs=1e-12)
        assert dict(record.temperatures) == dict(zip(("A", "B"), placed.temperatures))
        assert record.at_rest is None and not record.reached_cap
        assert StepRecord.from_dict(record.to_dict()) == record
        t = record.t_end
    # the hook saw every step, with the state at its end
    assert [r for r, _ in seen] == records
    assert [s for _, s in seen] == [r.t_end for r in records]
    assert float(state.t) == pytest.approx(5.0 + 2 * 14.0, abs=1e-12)
    # the element temperatures at the end are the last step's targets
    temps = engine.observe(plan.phases[-1].world, state)["gels"][0]["temperature"]
    assert np.all(temps == 30.0)


@pytest.mark.slow
def test_ramp_goes_linearly_from_the_previous_temperature(world):
    frames = []
    run(
        world,
        fixed_protocol(cycles=1),
        observe_every=1.0,
        sinks=[lambda t, state, obs: frames.append((t, obs["gels"][0]["temperature"]))],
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
    protocol = fixed_protocol(cycles=2)
    first = Protocol(regions=protocol.regions, initial=protocol.initial[:1], cycles=0)
    state = engine.init_state(world, numerics)
    run_phases(protocol_phases(world, first, None).phases, state, numerics)
    compiled = engine._run_chunk._cache_size()
    run_phases(protocol_phases(world, protocol, None).phases, state, numerics)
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
    plan, state, records = run(world, protocol, phases={"settle_time": 2.0})
    assert [p.settle for p in plan.phases] == [2.0, 2.0, 2.0]
    start, cool, cap = records
    assert start.at_rest and cool.at_rest and not cap.at_rest
    assert cap.reached_cap and not cool.reached_cap
    # the rest check starts after the settle time, even for a gel at rest at the switch
    assert start.duration >= 2.0
    # swelling a 2-element block takes tens of τ0 (docs/model.md §8.2: τ1 ≈ 4h²/(π² D)), far
    # more than the settle time, and ends before the cap
    assert 10.0 < cool.duration < 400.0
    assert cap.duration == pytest.approx(3.0, abs=1e-12)
    assert engine.max_node_speed(state) > 1e-12


def test_rest_checks_on_their_own_grid_do_not_follow_the_frames(world):
    """With rest_check_every the step ends at the first check time (settle end or a multiple
    of 10 τ0 from the step start) at rest, for frames every 3 τ0 or none; the states differ
    only by the landing of time steps on the frame times."""
    tol = 1e-4
    protocol = Protocol(
        regions=("A", "B"),
        initial=(
            ProtocolStep(
                "cool A", {"A": 15.0, "B": 30.0}, until_rest=True, speed_tol=tol, t_cap=400
            ),
            ProtocolStep("cap", {"B": 15.0}, until_rest=True, speed_tol=1e-12, t_cap=25.0),
        ),
    )
    ends, states = [], []
    for observe_every in (None, 3.0):
        phases = {"settle_time": 2.0, "rest_check_every": 10.0}
        _, state, records = run(world, protocol, observe_every, phases=phases)
        cool, cap = records
        assert cool.at_rest and cool.duration % 10.0 == pytest.approx(0.0, abs=1e-9)
        assert cap.reached_cap and cap.duration == pytest.approx(25.0)  # the cap is checked
        assert cap_warnings(records) == [
            "step 'cap' stopped at its cap (25 τ0), not at rest (max node speed up to "
            f"{cap.end_speed:.2g} >= tol 1e-12 Δ0/τ0): not converged"
        ]
        assert cap.end_speed > cap.rest_speed == 1e-12
        ends.append([r.t_end for r in records])
        states.append(np.asarray(state.positions[0]))
    assert ends[0] == pytest.approx(ends[1], abs=1e-9)
    # the landing of forward-Euler steps (dt up to 2 τ0) on the frames moves the still
    # swelling gel of the capped step by about 2e-5 Δ0
    np.testing.assert_allclose(states[0], states[1], atol=1e-4)
    # without the grid the check follows the frames: the step ends at another time
    _, _, records = run(world, protocol, 3.0, phases={"settle_time": 2.0})
    assert records[0].t_end != pytest.approx(ends[0][0], abs=1e-6)


def test_a_record_reads_back_without_the_newer_fields():
    record = StepRecord(0, "s", -1, {"A": 15.0}, 0.0, 5.0, False, 1e-5, 2e-5)
    assert StepRecord.from_dict(record.to_dict()) == record
    old = {k: v for k, v in record.to_dict().items() if k not in ("rest_speed", "end_speed")}
    assert StepRecord.from_dict(old).end_speed is None


def test_resuming_from_a_step_end_gives_the_same_run(world):
    protocol = fixed_protocol()
    states = []
    plan, full, records = run(
        world, protocol, on_step_end=lambda record, state: states.append(state)
    )
    entered = enter_world(plan.phases[3].world, states[2], NUMERICS)
    progress = {
        "phase": 3,
        "phase_start": records[2].t_end,
        "finished": [r.to_dict() for r in records[:3]],
    }
    resumed, again = run_phases(plan.phases, entered, NUMERICS, progress=progress)
    assert [r.index for r in again] == list(range(7))
    assert again == records
    np.testing.assert_array_equal(np.asarray(resumed.positions[0]), np.asarray(full.positions[0]))


def test_bad_settle_time_is_rejected(world):
    with pytest.raises(GelbotsInputError, match="settle_time"):
        protocol_phases(world, fixed_protocol(), None, settle_time=0.0)


def test_protocol_regions_must_match_the_world(world):
    protocol = Protocol(
        regions=("A",), initial=(ProtocolStep("only A", {"A": 20.0}, duration=1.0),)
    )
    with pytest.raises(GelbotsInputError, match="regions"):
        protocol_phases(world, protocol, None)


def test_a_ramp_after_an_until_rest_step_is_rejected(world):
    protocol = Protocol(
        regions=("A", "B"),
        initial=(
            ProtocolStep("start", {"A": 30.0, "B": 30.0}, until_rest=True, t_cap=10.0),
            ProtocolStep("ramp", {"A": 20.0}, duration=5.0, ramp=2.0),
        ),
    )
    with pytest.raises(GelbotsInputError, match="ramp cannot follow an until_rest step"):
        protocol_phases(world, protocol, None)
