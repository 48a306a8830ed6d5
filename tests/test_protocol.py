"""Stimulus protocols and the walking gait (gelbots.protocol)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gelbots  # noqa: F401  (float64)
from gelbots.errors import GelbotsInputError
from gelbots.protocol import (
    INITIAL,
    WALKING_STEP_NAMES,
    Protocol,
    ProtocolStep,
    check_sequence,
    joined_sequence,
    sequence_parts,
    step_schedule,
    temperature_schedule,
    walking_gait,
    walking_orders,
)

# docs/model.md §8.2: (T_L, T_M, T_R) after steps 0, 1 and the cycle 2, 3, 4, 5a, 5b, 6
GAIT_START = [(30, 30, 30), (15, 30, 30)]
GAIT_CYCLE = [(15, 15, 30), (15, 15, 15), (30, 15, 15), (30, 30, 15), (15, 30, 15), (15, 30, 30)]


def targets(protocol):
    return [placed.temperatures for placed in protocol.steps()]


def region_temperatures_at(t, schedule):
    return schedule.region_temperatures(t)


def test_gait_follows_the_report_table_and_repeats():
    gait = walking_gait(cycles=3)
    assert gait.regions == ("L", "M", "R")
    assert targets(gait) == GAIT_START + 3 * GAIT_CYCLE
    assert GAIT_CYCLE[-1] == GAIT_START[-1]  # the state after step 6 equals that after step 1
    names = [placed.name for placed in gait.steps()]
    assert names[:8] == [
        "equilibrate",
        "cool L",
        "cool M",
        "cool R",
        "heat L",
        "heat M",
        "cool L",
        "heat R",
    ]
    labels = [(placed.cycle, placed.index) for placed in gait.steps()]
    assert labels == [(INITIAL, 0), (INITIAL, 1)] + [(c, i) for c in range(3) for i in range(6)]


def test_gait_steps_name_only_the_switched_block():
    gait = walking_gait()
    assert dict(gait.initial[0].temperatures) == {"L": 30.0, "M": 30.0, "R": 30.0}
    assert [dict(s.temperatures) for s in gait.cycle] == [
        {"M": 15.0},
        {"R": 15.0},
        {"L": 30.0},
        {"M": 30.0},
        {"L": 15.0},
        {"R": 30.0},
    ]


def test_scheduled_steps_carry_start_temperatures_and_durations():
    gait = walking_gait(cycles=1, step_time=50.0, equilibrate_time=200.0, ramp=2.0)
    plans = list(gait.steps())
    assert plans[0].max_duration == 200.0 and plans[0].ramp == 0.0
    assert all(p.max_duration == 50.0 and p.ramp == 2.0 for p in plans[1:])
    for previous, plan in zip(plans, plans[1:], strict=False):
        assert plan.start_temperatures == previous.temperatures
    assert plans[0].start_temperatures == plans[0].temperatures
    assert not any(p.until_rest for p in plans) and all(p.speed_tol is None for p in plans)


def test_other_temperatures_and_zero_cycles():
    gait = walking_gait(cold=20.0, hot=35.0, cycles=0)
    assert targets(gait) == [(35.0, 35.0, 35.0), (20.0, 35.0, 35.0)]


def test_mirrored_gait_swaps_left_and_right():
    gait = walking_gait(cycles=2)
    mirror = gait.mirrored()
    assert targets(mirror) == [(r, m, left) for left, m, r in targets(gait)]
    assert [s.name for s in mirror.steps()][:4] == [
        "equilibrate",
        "cool R",
        "cool M",
        "cool L",
    ]
    twice = mirror.mirrored()
    assert targets(twice) == targets(gait)
    assert [s.name for s in twice.steps()] == [s.name for s in gait.steps()]


def test_mirrored_rejects_bad_swaps():
    gait = walking_gait()
    with pytest.raises(GelbotsInputError, match="unknown region.*X"):
        gait.mirrored({"L": "X", "X": "L"})
    with pytest.raises(GelbotsInputError, match="permutation"):
        gait.mirrored({"L": "R"})


def test_table_times_and_temperatures_inside_each_step():
    gait = walking_gait(cycles=2, step_time=10.0)
    table = temperature_schedule(gait)
    rows = GAIT_START + 2 * GAIT_CYCLE
    np.testing.assert_allclose(np.asarray(table.times), 10.0 * np.arange(len(rows)))
    assert sum(p.max_duration for p in gait.steps()) == 10.0 * len(rows)
    assert table.region_names == ("L", "M", "R")
    for k, row in enumerate(rows):
        for t in (10.0 * k, 10.0 * k + 3.0, 10.0 * k + 9.99):
            np.testing.assert_allclose(np.asarray(region_temperatures_at(t, table)), row)
    np.testing.assert_allclose(np.asarray(region_temperatures_at(-5.0, table)), rows[0])
    np.testing.assert_allclose(np.asarray(region_temperatures_at(1e4, table)), rows[-1])


def test_ramps_are_linear_and_jit_vmap_agree():
    gait = walking_gait(cycles=1, step_time=10.0, ramp=4.0)
    table = temperature_schedule(gait)
    at = jax.jit(region_temperatures_at)
    # step 1 (cool L) starts at t = 10: L goes 30 -> 15 over 4 tau0, M and R stay 30
    for dt, t_l in ((0.0, 30.0), (1.0, 26.25), (2.0, 22.5), (4.0, 15.0), (7.0, 15.0)):
        np.testing.assert_allclose(np.asarray(at(10.0 + dt, table)), [t_l, 30.0, 30.0])
    # step 2 (cool M) starts at t = 20: M ramps, L holds its new value
    np.testing.assert_allclose(np.asarray(at(23.0, table)), [15.0, 18.75, 30.0])
    times = jnp.linspace(-1.0, 90.0, 400)
    batched = jax.jit(jax.vmap(region_temperatures_at, in_axes=(0, None)))(times, table)
    eager = np.stack([np.asarray(region_temperatures_at(t, table)) for t in times[::40]])
    np.testing.assert_allclose(np.asarray(batched[::40]), eager)
    assert float(jnp.abs(jnp.diff(batched, axis=0)).max()) < 15.0 * (91.0 / 399) / 4.0 + 1e-9


def test_until_rest_steps_give_scheduled_steps_and_one_step_tables():
    gait = walking_gait(cycles=1, step_time=80.0, until_rest=True, speed_tol=1e-5, ramp=2.0)
    with pytest.raises(GelbotsInputError, match=r"initial step 0 \('equilibrate'\).*until rest"):
        temperature_schedule(gait)
    plans = list(gait.steps())
    assert all(p.until_rest and p.speed_tol == 1e-5 and p.max_duration == 80.0 for p in plans)
    traces = []

    @jax.jit
    def temperature(t, table):
        traces.append(1)
        return region_temperatures_at(t, table)

    cool_m = plans[2]  # L cold already; M 30 -> 15 over 2 tau0 from t = 100
    table = step_schedule(cool_m, 100.0)
    assert 100.0 + cool_m.max_duration == 180.0
    np.testing.assert_allclose(np.asarray(temperature(99.0, table)), [15.0, 30.0, 30.0])
    np.testing.assert_allclose(np.asarray(temperature(101.0, table)), [15.0, 22.5, 30.0])
    np.testing.assert_allclose(np.asarray(temperature(150.0, table)), [15.0, 15.0, 30.0])
    np.testing.assert_allclose(
        np.asarray(temperature(7.0, step_schedule(plans[3], 6.0))), [15.0, 15.0, 22.5]
    )
    assert len(traces) == 1  # every step's table has the same structure: one compilation


def test_unnamed_regions_keep_their_temperature():
    protocol = Protocol(
        regions=("a", "b", "c"),
        initial=[ProtocolStep("start", {"a": 20, "b": 21, "c": 22}, duration=1.0)],
        cycle=[
            ProtocolStep("a hot", {"a": 40}, duration=1.0),
            ProtocolStep("c cold", {"c": 5}, duration=2.0),
        ],
        cycles=2,
    )
    assert targets(protocol) == [(20, 21, 22), (40, 21, 22), (40, 21, 5), (40, 21, 5), (40, 21, 5)]
    table = temperature_schedule(protocol)
    np.testing.assert_allclose(np.asarray(table.times), [0.0, 1.0, 2.0, 4.0, 5.0])


def test_one_schedule_needs_one_ramp_time():
    protocol = Protocol(
        regions=("a",),
        initial=[ProtocolStep("start", {"a": 20}, duration=5.0)],
        cycle=[
            ProtocolStep("up", {"a": 30}, duration=5.0, ramp=1.0),
            ProtocolStep("down", {"a": 20}, duration=5.0, ramp=2.0),
        ],
    )
    with pytest.raises(GelbotsInputError, match="one ramp time"):
        temperature_schedule(protocol)


def test_cycle_only_protocol():
    protocol = Protocol(regions=("x",), cycle=[ProtocolStep("on", {"x": 10}, duration=1)], cycles=3)
    assert [(s.cycle, s.index) for s in protocol.steps()] == [(0, 0), (1, 0), (2, 0)]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, r"step 'cool': duration = -1.0 must be > 0"),
        ({"duration": 0.0}, "duration"),
        ({}, "duration = None"),
        ({"duration": 5.0, "ramp": 6.0}, r"ramp = 6.0 must be in \[0, 5.0\]"),
        ({"duration": 5.0, "ramp": -1.0}, "ramp"),
        ({"duration": 5.0, "temperatures": {"L": 120.0}}, r"temperatures\['L'\] = 120.0"),
        ({"duration": 5.0, "temperatures": {"L": -1.0}}, r"temperatures\['L'\]"),
        ({"duration": 5.0, "temperatures": {"L": float("nan")}}, r"temperatures\['L'\]"),
        ({"until_rest": True}, "t_cap = None must be > 0 when until_rest"),
        ({"until_rest": True, "t_cap": 9.0, "duration": 5.0}, "duration = 5.0 must be None"),
        ({"until_rest": True, "t_cap": 9.0, "speed_tol": 0.0}, "speed_tol"),
        ({"until_rest": True, "t_cap": 9.0, "ramp": 10.0}, "ramp"),
        ({"duration": 5.0, "t_cap": 9.0}, "t_cap = 9.0 needs until_rest"),
        ({"duration": 5.0, "name": ""}, "step name"),
    ],
)
def test_step_validation_names_step_and_key(kwargs, match):
    arguments = {"name": "cool", "temperatures": {"L": 15.0}} | kwargs
    with pytest.raises(GelbotsInputError, match=match):
        ProtocolStep(**arguments)


def step(name, temperatures, **kwargs):
    return ProtocolStep(name, temperatures, **({"duration": 1.0} | kwargs))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"initial": [], "cycle": []}, "no steps"),
        ({"initial": [], "cycles": 0}, "no steps"),
        ({"cycle": [step("warm X", {"X": 30})]}, r"cycle step 0 \('warm X'\).*unknown region.*'X'"),
        ({"initial": [step("start", {"L": 30, "M": 30})]}, r"initial step 0.*missing R"),
        (
            {"initial": [step("start", {"L": 30, "M": 30, "R": 30}, ramp=0.5)]},
            r"ramp = 0.5 must be 0 in the first step",
        ),
        ({"cycles": -1}, "cycles = -1"),
        ({"cycles": 1.5}, "cycles = 1.5"),
        ({"regions": ()}, "regions is empty"),
        ({"regions": ("L", "L", "M", "R")}, "duplicate"),
    ],
)
def test_protocol_validation(kwargs, match):
    arguments = {
        "regions": ("L", "M", "R"),
        "initial": [step("start", {"L": 30, "M": 30, "R": 30})],
        "cycle": [step("cool L", {"L": 15})],
        "cycles": 2,
    } | kwargs
    with pytest.raises(GelbotsInputError, match=match):
        Protocol(**arguments)


def test_gait_rejects_inverted_temperatures_and_bad_times():
    with pytest.raises(GelbotsInputError, match="cold = 30.0 must be < hot = 15.0"):
        walking_gait(cold=30.0, hot=15.0)
    with pytest.raises(GelbotsInputError, match="duration = -1.0"):
        walking_gait(step_time=-1.0)
    with pytest.raises(GelbotsInputError, match=r"temperatures\['L'\] = 150.0"):
        walking_gait(hot=150.0)
    with pytest.raises(GelbotsInputError, match="ramp = 20.0"):
        walking_gait(step_time=10.0, ramp=20.0)


def test_step_schedule_has_fixed_shapes():
    protocol = walking_gait(cycles=2, step_time=10.0, ramp=2.0)
    shapes = {
        (np.shape(s.times), np.shape(s.values), np.shape(s.ramp))
        for s in (step_schedule(placed, 10.0 * k) for k, placed in enumerate(protocol.steps()))
    }
    assert shapes == {((2,), (2, 3), ())}


def test_walking_gait_step_times_set_the_named_steps_and_refuse_unknown_names():
    gait = walking_gait(cycles=1, step_time=100.0, step_times={"cool M": 7.0, "cool L": 3.0})
    durations = {(s.cycle, s.step.name): s.step.duration for s in gait.steps()}
    assert durations[(0, "cool M")] == 7.0 and durations[(-1, "cool L")] == 3.0
    assert durations[(0, "cool L")] == 3.0 and durations[(0, "heat M")] == 100.0
    assert durations[(-1, "equilibrate")] == 100.0
    capped = walking_gait(cycles=1, step_time=100.0, until_rest=True, step_times={"heat R": 9.0})
    assert {s.step.name: s.step.t_cap for s in capped.steps()}["heat R"] == 9.0
    with pytest.raises(GelbotsInputError, match="cool X"):
        walking_gait(step_times={"cool X": 1.0})
    with pytest.raises(GelbotsInputError, match="> 0"):
        walking_gait(step_times={"cool M": 0.0})


#: The two-step gait: each end block switches at the same moment as the middle block.
TWO_STEPS = ["cool L + heat R + cool M", "cool R + heat L + heat M"]


def test_a_sequence_does_events_together_for_the_longest_of_their_times():
    times = {"cool M": 5000.0, "heat R": 300.0, "cool R": 200.0}
    gait = walking_gait(cycles=2, step_time=100.0, step_times=times, sequence=TWO_STEPS)
    assert [s.name for s in gait.cycle] == TWO_STEPS
    assert [dict(s.temperatures) for s in gait.cycle] == [
        {"L": 15.0, "R": 30.0, "M": 15.0},
        {"R": 15.0, "L": 30.0, "M": 30.0},
    ]
    assert [s.duration for s in gait.cycle] == [5000.0, 200.0]  # max(cool L 100, ...)
    # (T_L, T_M, T_R): the report's states after steps 2 and 5a, without the ones between
    assert targets(gait)[2:] == 2 * [(15, 15, 30), (30, 30, 15)]
    mirrored = [s.name for s in gait.mirrored().cycle]
    assert mirrored == ["cool R + heat L + cool M", "cool L + heat R + heat M"]


@pytest.mark.parametrize(
    "sequence, words",
    [
        (["cool M", "cool R", "heat L", "heat M", "cool L"], ["every event once", "heat R"]),
        (["cool M", "cool R", "heat L", "heat M", "cool L", "heat R", "cool M"], ["cool M"]),
        (["cool M", "cool R", "heat L", "heat M", "cool L", "heat Q"], ["'heat Q'"]),
        (["cool M + heat M", "cool R", "heat L", "cool L", "heat R"], ["block twice"]),
        (["cool M", "heat L", "cool R", "heat M", "cool L", "heat R"], ["'heat L'", "hot"]),
        ([], ["non-empty"]),
    ],
)
def test_a_bad_sequence_is_named(sequence, words):
    with pytest.raises(GelbotsInputError) as error:
        walking_gait(sequence=sequence)
    assert all(word in str(error.value) for word in words), str(error.value)


def _holds_the_plates(order) -> bool:
    """An independent check: replay two cycles from the gait's start (L cold, M and R hot);
    from the second on, some end block is cold after every event."""
    cold = {"L": True, "M": False, "R": False}
    held = []
    for event in 2 * list(order):
        action, block = event.split()
        cold[block] = action == "cool"
        held.append(cold["L"] or cold["R"])
    return all(held[len(order) :])


def test_walking_orders_are_the_orders_that_hold_the_plates():
    from itertools import permutations

    orders = walking_orders()
    assert orders[0] == WALKING_STEP_NAMES and len(set(orders)) == len(orders)
    every = [("cool M", *rest) for rest in permutations(WALKING_STEP_NAMES[1:])]
    assert set(orders) == {o for o in every if _holds_the_plates(o)}
    assert 0 < len(orders) < len(every)


def test_joined_sequence_and_its_parts_are_inverse():
    from itertools import combinations

    for order in walking_orders()[:4]:
        for k in range(len(order)):
            for joined in combinations(order, k):
                steps = joined_sequence(order, set(joined))
                assert sorted(e for s in steps for e in s.split(" + ")) == sorted(order)
                for event in joined:  # in the step of the event before it (cyclically)
                    before = order[order.index(event) - 1]
                    assert any(event in s and before in s for s in steps)
                try:
                    check_sequence(steps)
                except GelbotsInputError:
                    continue  # e.g. a block switched twice in one step
                assert sequence_parts(steps) == (order, frozenset(joined))
                assert joined_sequence(*sequence_parts(steps)) == steps


def test_a_scenario_file_with_a_bad_sequence_is_refused_in_one_line(tmp_path, capsys):
    from tests.test_config import assert_file_refused, write

    path = write(
        tmp_path,
        '[scenario]\nkind = "gelbot"\n[protocol]\ngait = "walking"\n'
        'sequence = ["cool M + heat L", "cool R", "heat M", "cool L", "heat R"]\n',
    )
    words = ["protocol.sequence", "'cool M + heat L'", "both end blocks are hot"]
    assert_file_refused("validate", path, tmp_path, capsys, words)


@pytest.mark.parametrize("driver", ["light", "fuel"])
def test_light_and_fuel_gaits_switch_the_blocks_the_temperature_gait_heats(driver):
    """A light- or fuel-driven gait holds one temperature and switches every block on exactly
    where the temperature gait heats it: lit at the intensity, or fed at its own rate."""
    rates = {"L": 1.25, "M": 0.8, "R": 1.5}
    switched = walking_gait(
        cycles=2, driver=driver, temperature=18.0, intensity=0.7, feed_rate=rates
    )
    on = dict.fromkeys("LMR", 0.7) if driver == "light" else rates
    words = ("light", "darken") if driver == "light" else ("feed", "starve")
    by_heat = walking_gait(cycles=2)
    for placed, heated in zip(switched.steps(), by_heat.steps(), strict=True):
        values = placed.light if driver == "light" else placed.feed
        hot = dict(zip("LMR", heated.temperatures, strict=True))
        assert dict(values) == {b: on[b] if hot[b] == 30.0 else 0.0 for b in "LMR"}
        assert set(placed.temperatures) == {18.0}
        assert placed.name == heated.name.replace("heat", words[0]).replace("cool", words[1])
    # mirrored: the initial "cool L" switches R off instead
    mirrored_first = switched.mirrored().initial[1]
    assert dict(mirrored_first.light if driver == "light" else mirrored_first.feed) == {"R": 0.0}


def test_fuel_gait_rejects_bad_feed_rates():
    with pytest.raises(GelbotsInputError, match="must name L, M and R"):
        walking_gait(driver="fuel", feed_rate={"L": 1.0, "M": 1.0})
    with pytest.raises(GelbotsInputError, match=r"feed_rate\['M'\] = -1.0 must be > 0"):
        walking_gait(driver="fuel", feed_rate={"L": 1.0, "M": -1.0, "R": 1.0})
    with pytest.raises(GelbotsInputError, match="not one of temperature, light, fuel"):
        walking_gait(driver="steam")
    with pytest.raises(GelbotsInputError, match=r"feed\['L'\]"):
        ProtocolStep("feed", {}, 1.0, feed={"L": -0.5})
