"""The walking gel bot (gelbots.scenarios.gelbot) on a small fast bot: 2x2x4 end blocks, a
6x2x2 middle block, no loops, the default gel (phi0 = 0.2, c0 v0 = 1e-3, FJC n = 4)."""

import math
import signal

import numpy as np
import pytest

import gelbots  # noqa: F401  (float64)
from gelbots import engine
from gelbots.equilibrium import free_swelling_stretch
from gelbots.errors import GelbotsInputError
from gelbots.implicit import ImplicitOptions
from gelbots.physics.material import GelMaterial
from gelbots.protocol import walking_gait
from gelbots.run.signals import InterruptFlag, RunInterrupted
from gelbots.scenarios.gelbot import (
    GelBotDesign,
    bot_gel,
    build_gelbot,
    default_protocol,
    max_element_stretch,
    run_gelbot,
)

SMALL = GelBotDesign(end_size=(2, 2, 4), middle_size=(6, 2, 2), loop_blocks=())
PLAIN = GelMaterial(phi0=0.2, c0=1e-3, n=4)
# Sanity estimate of docs/model.md §8.1: stride ≈ l_M [lam(T_cold) - lam(T_hot)] - slip
ESTIMATE = 6 * (free_swelling_stretch(PLAIN, 15.0) - free_swelling_stretch(PLAIN, 30.0))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A fresh run directory for every call of :func:`run_gelbot`."""
    return lambda: tmp_path_factory.mktemp("walk")


def walk(runs, design, cycles=2, reverse=False):
    return run_gelbot(
        design,
        runs(),
        default_protocol(design, cycles=cycles, reverse=reverse),
        observe_every=200.0,
    )


@pytest.fixture(scope="module")
def forward(runs):
    return walk(runs, SMALL)


@pytest.fixture(scope="module")
def backward(runs):
    return walk(runs, SMALL, reverse=True)


@pytest.mark.slow
def test_the_bot_walks_forward_every_cycle(forward):
    strides = forward.strides
    assert strides.shape == (2,)
    # one stride per cycle, of the size of the middle block's swelling (docs/model.md §8.1)
    assert np.all(strides > 0.5 * ESTIMATE)
    assert np.all(strides < 1.5 * ESTIMATE)
    # the gait is periodic: the second cycle repeats the first
    assert strides[1] == pytest.approx(strides[0], rel=0.1)


@pytest.mark.slow
def test_the_mirrored_gait_walks_backwards_by_the_same_stride(forward, backward):
    # the bot is mirror-symmetric (L = R, M centred), so L <-> R reverses the motion
    np.testing.assert_allclose(backward.strides, -forward.strides, rtol=0.1)


@pytest.mark.slow
def test_without_friction_or_plates_the_bot_barely_moves(runs, forward):
    # nothing anchors the bot; what is left is the small net drift of a shape cycle through
    # the solvent (phi-dependent drag), far below the anchored stride
    for design in (SMALL.with_(friction=0.0), SMALL.with_(bottom_plate=False, top_plate=False)):
        strides = walk(runs, design, cycles=1).strides
        assert abs(strides[0]) < 0.2 * forward.strides[0]


@pytest.mark.slow
def test_swollen_end_blocks_anchor_and_shrunken_ones_let_go(forward):
    bottom, top = forward.block_contacts()
    for k, record in enumerate(forward.records):
        if record.name == "equilibrate":
            continue
        for b, block in enumerate(("L", "M", "R")):
            cold = record.temperatures[block] == SMALL.cold
            if block == "M":
                assert not (bottom[k, b] or top[k, b])  # M never reaches a plate
            elif cold:
                assert bottom[k, b] and top[k, b], (record.name, block)
            else:
                assert not (bottom[k, b] and top[k, b]), (record.name, block)


@pytest.mark.slow
def test_no_node_leaves_the_gap(forward):
    z = forward.positions[:, 2]
    assert z.min() >= forward.info.bottom_z - 1e-12
    assert z.max() <= forward.info.top_z + 1e-12


@pytest.mark.slow
def test_the_protocol_clock_and_temperatures(forward):
    plans = list(default_protocol(SMALL, cycles=2).steps())
    records = forward.records
    assert [r.name for r in records] == [p.name for p in plans]
    assert records[0].t_start == 0.0
    for previous, record in zip(records, records[1:]):
        assert record.t_start == previous.t_end
    region = np.asarray(forward.info.gel.region_id)
    mask = np.asarray(forward.info.gel.element_mask)
    for record, plan, frame in zip(records, plans, forward.step_end_frames, strict=True):
        assert forward.times[frame] == pytest.approx(record.t_end, abs=1e-9)
        assert 0 < record.duration <= plan.max_duration + 1e-9
        for block, value in zip(plan.regions, plan.temperatures, strict=True):
            assert record.temperatures[block] == value
            in_block = mask & (region == forward.info.gel.region_names.index(block))
            assert np.all(forward.temperature[frame][in_block] == value)


@pytest.mark.slow
def test_walk_metrics(forward):
    metrics = forward.metrics(seconds_per_tau0=11.0)
    summary = metrics.to_dict()
    np.testing.assert_allclose(summary["stride_per_cycle"], forward.strides)
    cycle_times = [sum(r.duration for r in forward.records if r.cycle == c) for c in range(2)]
    np.testing.assert_allclose(summary["cycle_time_tau0"], cycle_times)
    np.testing.assert_allclose(summary["cycle_time_s"], 11.0 * np.array(cycle_times))
    cool_m = [s for s in metrics.steps if s.label == "cool M" and s.cycle == 0][0]
    # the swelling middle block pushes R forward while the anchored L barely slips
    assert cool_m.contact["L"] == "anchored" and cool_m.contact["R"] != "anchored"
    assert abs(cool_m.slip["L"]) < 0.1 * forward.strides[0]
    assert cool_m.block_dx["R"] > 0.5 * ESTIMATE


@pytest.mark.slow
def test_an_interrupted_walk_resumes_to_the_same_result(runs, forward):
    """The stop flag ends the run with a checkpoint; resume=True then gives the frames, the
    records and the final state of the uninterrupted run (the earlier frames from the series)."""
    flag, calls = InterruptFlag(), []

    def interrupter(t, state, observables):
        calls.append(t)
        if len(calls) == 12:
            flag.set(signal.SIGINT)

    run_dir = runs()
    protocol = default_protocol(SMALL, cycles=2)
    with pytest.raises(RunInterrupted) as stopped:
        run_gelbot(SMALL, run_dir, protocol, observe_every=200.0, sinks=[interrupter], stop=flag)
    assert 0.0 < float(stopped.value.state.t) < forward.times[-1]
    resumed = run_gelbot(SMALL, run_dir, protocol, observe_every=200.0, resume=True)
    assert resumed.records == forward.records
    np.testing.assert_array_equal(resumed.strides, forward.strides)
    for name in ("times", "positions", "on_bottom", "on_top", "normal_force", "phi", "p_u"):
        np.testing.assert_array_equal(getattr(resumed, name), getattr(forward, name), name)
    np.testing.assert_array_equal(
        np.asarray(resumed.state.positions[0]), np.asarray(forward.state.positions[0])
    )


def test_gap_rule_and_initial_placement_of_the_default_bot():
    world, plates, info = build_gelbot(GelBotDesign())
    # docs/model.md §8.1 with lam(30 °C) = 1.147, lam(15 °C) = 1.435 (no loops, phi0 = 0.2)
    assert info.plate_gap == pytest.approx(8 * (1.147 + 0.5 * (1.435 - 1.147)), abs=0.01)
    assert (plates.bottom_z, plates.top_z) == (0.0, info.plate_gap)
    assert plates.friction == 1e5 and plates.law == "drag"
    z = info.initial_positions[2][np.asarray(info.gel.node_mask)]
    assert 0.5 * (z.min() + z.max()) == pytest.approx(0.5 * info.plate_gap, abs=1e-12)
    hot, cold = info.heights("L")
    assert hot < info.plate_gap < cold  # squeezed when swollen, free when shrunken
    assert info.heights("M")[1] < info.plate_gap  # M never touches
    assert world.region_names == ("L", "M", "R")
    # loops only in M; heating the looped M to 30 °C reaches the collapsed branch
    assert info.stretch_cold["M"] > 1.7 and info.stretch_hot["M"] < 1.2
    assert info.stretch_cold["L"] == pytest.approx(1.435, abs=1e-3)


def test_shared_nodes_at_mid_height():
    _, _, info = build_gelbot(SMALL)
    gel = info.gel
    assert gel.shape == (10, 2, 4)
    region = np.asarray(gel.region_id)
    mask = np.asarray(gel.element_mask)
    m = gel.region_names.index("M")
    assert np.array_equal(np.unique(np.nonzero(mask & (region == m))[2]), [1, 2])
    assert mask.sum() == 2 * 16 + 24


def test_no_top_plate_rests_the_bot_on_the_bottom_plate():
    _, plates, info = build_gelbot(SMALL.with_(top_plate=False))
    assert plates.top_z is None and info.top_z is None
    assert info.initial_positions[2].min() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"end_size": (2, 2)}, "end_size"),
        ({"middle_size": (6, 3, 2)}, "middle_size"),
        ({"middle_size": (6, 2, 6)}, "middle_size"),
        ({"phi0": 1.2}, "phi0"),
        ({"loop_blocks": ("X",)}, "loop_blocks"),
        ({"cold": 35.0}, "cold"),
        ({"plate_gap": -1.0}, "plate_gap"),
        ({"gap_fraction": 1.0}, "gap_fraction"),
        ({"friction": -1.0}, "friction"),
        ({"friction_law": "glue"}, "friction_law"),
        ({"kappa": math.inf}, "kappa"),
        ({"colour": 1}, "colour"),
    ],
)
def test_bad_designs_name_the_field(changes, field):
    with pytest.raises(GelbotsInputError, match=field):
        SMALL.with_(**changes)


def test_default_protocol_is_the_until_rest_gait():
    protocol = default_protocol(SMALL, cycles=3)
    assert [p.temperatures for p in protocol.steps()] == [
        p.temperatures for p in walking_gait(15.0, 30.0, cycles=3).steps()
    ]
    assert all(placed.until_rest for placed in protocol.steps())


@pytest.mark.slow
def test_implicit_integrator_walks_the_same_stride_without_rejection_cycles(runs, forward):
    """Default implicit options (multigrid, newton_tol 1e-6). The pressed nodes keep their
    height exactly; before, the Newton error walked them out of the contact band and nearly
    every step was rejected (7329 steps, 7331 rejections in one cycle)."""
    numerics = engine.Numerics(
        dt=0.5, dt_max=1e4, chunk_steps=1, integrator="implicit", implicit=ImplicitOptions()
    )
    run = run_gelbot(SMALL, runs(), default_protocol(SMALL, cycles=1), numerics, observe_every=None)
    assert run.strides[0] == pytest.approx(forward.strides[0], rel=0.02)
    assert int(run.state.rejections) < 0.5 * int(run.state.steps)


def test_max_element_stretch_is_the_largest_principal_stretch_of_an_active_element():
    gel = build_gelbot(SMALL)[0].gels[0]
    reference = np.asarray(gel.reference_positions)
    stretched = reference * np.array([1.5, 1.0, 0.8])[:, None, None, None]
    sheared = reference.copy()
    sheared[0] += 0.75 * reference[2]  # simple shear 0.75: λ_max = (0.75 + sqrt(4.5625)) / 2
    frames = np.stack([reference, stretched, sheared])
    assert max_element_stretch(frames, gel.element_mask) == pytest.approx(1.5, rel=1e-12)
    assert max_element_stretch(frames[[0, 2]], gel.element_mask) == pytest.approx(
        (0.75 + math.sqrt(0.75**2 + 4)) / 2, rel=1e-12
    )
    wild = frames[[0]].copy()
    wild[0][:, ~np.asarray(gel.node_mask)] = 0.0  # inactive nodes do not count
    assert max_element_stretch(wild, gel.element_mask) == pytest.approx(1.0, rel=1e-12)


def test_loop_slabs_give_each_slab_its_block_material_with_or_without_loops():
    from gelbots.forces import elastic_model

    every = dict(end_size=(2, 2, 4), middle_size=(6, 2, 2), loop_blocks=("L", "M", "R"))
    slabs = {"M": [True, False, True], "L": [False, True]}
    gel = bot_gel(GelBotDesign(**every, loop_slabs=slabs))
    mask, loops = np.asarray(gel.element_mask), np.asarray(gel.fields.l)
    # columns along x: L 0-1, M 2-7 (slabs 2-3, 4-5, 6-7), R 8-9; loops l = 4 where looped
    looped_columns = [1, 2, 3, 6, 7, 8, 9]
    for x in range(10):
        expected = 4.0 if x in looped_columns else 0.0
        assert np.all(loops[x][mask[x]] == expected), x
    assert gel.region_names == ("L", "M", "R")  # the temperature regions stay the blocks
    whole = bot_gel(GelBotDesign(**every))
    same = bot_gel(GelBotDesign(**every, loop_slabs={"M": [True, True]}))
    for field in ("l", "c0", "phi0"):
        assert np.array_equal(np.asarray(getattr(same.fields, field)), getattr(whole.fields, field))
    world = build_gelbot(GelBotDesign(**every, loop_slabs=slabs))[0]
    assert {m.l for m in world.materials} == {0.0, 4.0} and elastic_model(world).has_loops
    with pytest.raises(GelbotsInputError, match="loop_slabs.M: 7 slabs"):
        GelBotDesign(**every, loop_slabs={"M": [True] * 7})
