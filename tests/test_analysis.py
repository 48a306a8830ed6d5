"""Tests of gelbots.analysis on synthetic series whose answers are known by construction."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gelbots.analysis import (
    GelLayout,
    StepInterval,
    anchor_slip_warning,
    anchor_state,
    as_step_intervals,
    bot_centroid,
    contact_slip,
    cycle_durations,
    cycles,
    element_centres,
    equilibrium_reached,
    frame_index_at,
    heating_behaviour,
    mean_stride,
    mean_stride_cycles,
    plate_contacts,
    plates_held,
    region_centroids,
    step_displacements,
    step_frames,
    stride_per_cycle,
    swelling_ratio,
    walk_metrics,
)
from gelbots.errors import GelbotsInputError

HOT, COLD = 30.0, 15.0
GAIT = ("cool M", "cool R", "heat L", "heat M", "cool L", "heat R")


def three_blocks() -> GelLayout:
    """L (2x2x4) | M (6x2x2, mid-height) | R (2x2x4) along x: 10 x 2 x 4 elements."""
    mask = np.zeros((10, 2, 4), dtype=bool)
    ids = np.zeros((10, 2, 4), dtype=int)
    mask[0:2] = True
    mask[8:10] = True
    mask[2:8, :, 1:3] = True
    ids[2:8] = 1
    ids[8:10] = 2
    return GelLayout(mask, ids, ("L", "M", "R"))


def reference_positions(layout: GelLayout) -> np.ndarray:
    """Undeformed node positions (3, X, Y, Z): node (i, j, k) at (i, j, k)."""
    return np.stack(np.meshgrid(*(np.arange(n) for n in layout.node_shape), indexing="ij")).astype(
        float
    )


def protocol(n_cycles: int, t_step: float = 10.0) -> list[StepInterval]:
    """Initial steps "equilibrate", "cool L", then ``n_cycles`` repetitions of the gait."""
    names = [("equilibrate", -1), ("cool L", -1)] + [(n, c) for c in range(n_cycles) for n in GAIT]
    temps = {"L": HOT, "M": HOT, "R": HOT}
    return [
        StepInterval(s * t_step, (s + 1) * t_step, name, temps, cycle)
        for s, (name, cycle) in enumerate(names)
    ]


def translated_series(layout, steps, shift_during_step, dt=1.0):
    """Rigid translations along x: step s moves the whole gel by shift_during_step(s) linearly."""
    t_end = steps[-1].t_end
    times = np.arange(0.0, t_end + 0.5 * dt, dt)
    shift = np.zeros_like(times)
    offset = 0.0
    for s, step in enumerate(steps):
        inside = (times > step.t_start) & (times <= step.t_end)
        frac = (times[inside] - step.t_start) / (step.t_end - step.t_start)
        shift[inside] = offset + frac * shift_during_step(s, step)
        offset += shift_during_step(s, step)
    r0 = reference_positions(layout)
    positions = np.repeat(r0[None], times.size, axis=0)
    positions[:, 0] += shift[:, None, None, None]
    return times, positions


# ---------------------------------------------------------------------------------------------
# Layout and centroids


def test_element_centres_of_the_reference_grid_are_half_integers():
    layout = three_blocks()
    centres = element_centres(reference_positions(layout))
    assert centres.shape == (3, 10, 2, 4)
    i, j, k = np.meshgrid(np.arange(10), np.arange(2), np.arange(4), indexing="ij")
    np.testing.assert_allclose(centres, np.stack([i, j, k]) + 0.5)


def test_region_and_bot_centroids_at_the_reference_state():
    layout = three_blocks()
    r0 = reference_positions(layout)
    blocks = region_centroids(r0, layout)
    np.testing.assert_allclose(blocks, [[1.0, 1.0, 2.0], [5.0, 1.0, 2.0], [9.0, 1.0, 2.0]])
    # 16 + 24 + 16 elements; x weighted by element count
    expected_x = (16 * 1.0 + 24 * 5.0 + 16 * 9.0) / 56
    np.testing.assert_allclose(bot_centroid(r0, layout), [expected_x, 1.0, 2.0])


def test_centroids_of_a_batch_of_frames_follow_a_translation():
    layout = three_blocks()
    r0 = reference_positions(layout)
    frames = np.stack([r0, r0 + np.array([2.0, 0.0, -1.0])[:, None, None, None]])
    blocks = region_centroids(frames, layout)
    assert blocks.shape == (2, 3, 3)
    np.testing.assert_allclose(blocks[1] - blocks[0], [[2.0, 0.0, -1.0]] * 3)
    np.testing.assert_allclose(
        bot_centroid(frames, layout)[1] - bot_centroid(r0, layout), [2, 0, -1]
    )


def test_region_node_masks_share_the_joining_nodes():
    nodes = three_blocks().region_node_masks()
    assert nodes.shape == (3, 11, 3, 5)
    assert nodes[0, 2, 0, 2] and nodes[1, 2, 0, 2]  # L/M interface node
    assert not nodes[1, 2, 0, 0]  # below M
    assert nodes[0].sum() == 3 * 3 * 5


@pytest.mark.parametrize(
    ("mask", "ids", "names", "match"),
    [
        (np.ones((2, 2)), np.zeros((2, 2), int), ("A",), "shape"),
        (np.ones((2, 2, 2), bool), np.zeros((2, 2, 1), int), ("A",), "region_ids shape"),
        (np.zeros((2, 2, 2), bool), np.zeros((2, 2, 2), int), ("A",), "no active"),
        (np.ones((2, 2, 2), bool), np.ones((2, 2, 2), int), ("A",), r"\[0, 0\]"),
        (np.ones((2, 2, 2), bool), np.zeros((2, 2, 2), int), ("A", "A"), "distinct"),
        (np.ones((2, 2, 2), bool), np.zeros((2, 2, 2)), ("A",), "integers"),
    ],
)
def test_bad_layouts_are_rejected(mask, ids, names, match):
    with pytest.raises(GelbotsInputError, match=match):
        GelLayout(mask, ids, names)


@pytest.mark.parametrize(
    ("strides", "cycles", "mean"),
    [
        ([], (), None),
        ([2.0], (1,), 2.0),
        ([9.0, 3.0], (2,), 3.0),
        ([9.0, 3.0, 4.0, 5.0], (2, 3, 4), 4.0),
    ],
)
def test_the_mean_stride_leaves_out_cycle_1_when_there_are_later_ones(strides, cycles, mean):
    assert mean_stride_cycles(len(strides)) == cycles
    if mean is None:
        assert math.isnan(mean_stride(strides))
    else:
        assert mean_stride(strides) == pytest.approx(mean)


def test_walk_metrics_mean_stride_and_speed_use_cycles_2_on():
    layout = three_blocks()
    steps = protocol(n_cycles=3)
    # cycle 1 walks 6 (1 per step), cycles 2 and 3 walk 3 (0.5 per step)
    times, positions = translated_series(
        layout, steps, lambda s, step: 0.0 if step.cycle < 0 else 1.0 if step.cycle == 0 else 0.5
    )
    metrics = walk_metrics(times, positions, layout, steps)
    assert metrics.strides == pytest.approx((6.0, 3.0, 3.0))
    assert metrics.stride_mean_cycles == (2, 3)
    assert metrics.stride_mean == pytest.approx(3.0)
    assert metrics.stride_std == pytest.approx(0.0, abs=1e-12)
    assert metrics.speed == pytest.approx(3.0 / 60.0)
    assert metrics.to_dict()["stride_mean_cycles"] == [2, 3]


def test_anchor_slip_is_warned_about_above_the_limit():
    """A gel sliding rigidly by 0.5 per gait step while every node touches the bottom plate
    slips 0.5 per step; 0.05 per step stays below the 0.1 limit."""
    layout = three_blocks()
    steps = protocol(n_cycles=1)
    lines = []
    for per_step in (0.05, 0.5):
        times, positions = translated_series(
            layout, steps, lambda s, step, d=per_step: 0.0 if step.cycle < 0 else d
        )
        touching = np.ones((times.size, *layout.node_shape), dtype=bool)
        metrics = walk_metrics(
            times, positions, layout, steps, on_bottom=touching, on_top=~touching
        )
        lines.append(anchor_slip_warning(metrics))
    assert lines[0] is None
    assert lines[1].startswith("block L slid 0.50 Δ0 along a plate during step ")
    assert "(cycle 1) (limit 0.1 Δ0)" in lines[1]


def test_mismatched_positions_are_rejected():
    layout = three_blocks()
    with pytest.raises(GelbotsInputError, match="positions must have shape"):
        region_centroids(np.zeros((3, 10, 3, 5)), layout)


# ---------------------------------------------------------------------------------------------
# Steps, cycles, strides


def test_rigid_translation_of_3_2_per_cycle_gives_stride_3_2_every_cycle():
    layout = three_blocks()
    steps = protocol(n_cycles=4)
    # the initial steps move the bot by 5 (not part of any cycle); each gait step by 3.2/6
    times, positions = translated_series(
        layout, steps, lambda s, step: 5.0 if step.cycle < 0 else 3.2 / 6
    )
    x = bot_centroid(positions, layout)[:, 0]
    np.testing.assert_allclose(stride_per_cycle(times, x, steps), [3.2] * 4, atol=1e-12)
    metrics = walk_metrics(times, positions, layout, steps, seconds_per_tau0=2.0)
    assert metrics.n_cycles == 4
    assert metrics.stride_mean == pytest.approx(3.2)
    assert metrics.stride_std == pytest.approx(0.0, abs=1e-12)
    assert metrics.speed == pytest.approx(3.2 / 60.0)
    summary = json.loads(json.dumps(metrics.to_dict(), allow_nan=False))
    assert summary["stride_per_cycle"] == pytest.approx([3.2] * 4)
    assert summary["stride_mean_um"] == pytest.approx(128.0)
    assert summary["cycle_time_tau0"] == [60.0] * 4
    assert summary["cycle_time_s"] == [120.0] * 4
    assert summary["total_displacement"] == pytest.approx(10.0 + 4 * 3.2)
    assert summary["steps"][0]["slip"] == {"L": None, "M": None, "R": None}
    assert summary["steps"][2]["block_dx"] == pytest.approx(
        {"L": 3.2 / 6, "M": 3.2 / 6, "R": 3.2 / 6}
    )


def test_strides_differ_per_cycle_and_frames_between_steps_are_found():
    layout = three_blocks()
    steps = protocol(n_cycles=3)
    per_cycle = [1.0, 2.0, 4.0]
    times, positions = translated_series(
        layout, steps, lambda s, step: 0.0 if step.cycle < 0 else per_cycle[step.cycle] / 6
    )
    x = bot_centroid(positions, layout)[:, 0]
    np.testing.assert_allclose(stride_per_cycle(times, x, steps), per_cycle, atol=1e-12)
    np.testing.assert_allclose(step_displacements(times, x, steps)[2:8], [1 / 6] * 6, atol=1e-12)
    frames = step_frames(times, steps)
    assert frames[0].tolist() == [0, 10]
    assert frames[-1].tolist() == [190, 200]
    assert [c.cycle for c in cycles(steps)] == [0, 1, 2]
    np.testing.assert_allclose(cycle_durations(steps), [60.0, 60.0, 60.0])


def test_protocol_without_cycles_has_no_strides():
    steps = protocol(n_cycles=0)
    times = np.linspace(0.0, 20.0, 5)
    assert stride_per_cycle(times, np.zeros(5), steps).size == 0
    assert cycle_durations(steps).size == 0


def test_frame_index_at_picks_the_last_frame_at_or_before_t():
    times = np.array([0.0, 1.0, 2.0, 3.0])
    assert frame_index_at(times, 2.0) == 2
    assert frame_index_at(times, 2.0 - 1e-12) == 2  # within the tolerance
    assert frame_index_at(times, 2.5) == 2
    with pytest.raises(GelbotsInputError, match="outside the recorded times"):
        frame_index_at(times, 3.5)


@pytest.mark.parametrize(
    ("steps", "match"),
    [
        ([(0.0, 1.0, "a", {}, 0, "extra")], "must be"),
        ([(2.0, 1.0, "a", {}, 0)], "t_end"),
        ([(0.0, 2.0, "a", {}, 0), (1.0, 3.0, "b", {}, 0)], "time order"),
        ([(0.0, 1.0, "a", {}, 0), (1.0, 2.0, "b", {}, 1), (2.0, 3.0, "c", {}, 0)], "contiguous"),
        ([(0.0, float("nan"), "a", {}, 0)], "finite"),
    ],
)
def test_bad_step_lists_are_rejected(steps, match):
    with pytest.raises(GelbotsInputError, match=match):
        as_step_intervals(steps)


@pytest.mark.parametrize(
    ("times", "match"),
    [
        (np.zeros(0), "at least one frame"),
        (np.array([0.0, 0.0]), "increasing"),
        (np.zeros((2, 2)), "shape"),
    ],
)
def test_bad_times_are_rejected(times, match):
    steps = protocol(n_cycles=1)
    with pytest.raises(GelbotsInputError, match=match):
        stride_per_cycle(times, np.zeros(len(times)), steps)


def test_series_with_the_wrong_number_of_frames_is_rejected():
    layout = three_blocks()
    steps = protocol(n_cycles=1)
    times, positions = translated_series(layout, steps, lambda s, step: 0.0)
    with pytest.raises(GelbotsInputError, match="F = "):
        walk_metrics(times, positions[:-1], layout, steps)
    with pytest.raises(GelbotsInputError, match="one row per frame"):
        stride_per_cycle(times, np.zeros(times.size + 1), steps)
    with pytest.raises(GelbotsInputError, match="outside the recorded times"):
        walk_metrics(times[:40], positions[:40], layout, steps)


# ---------------------------------------------------------------------------------------------
# Contact: slip and anchoring


def sliding_series():
    """Two steps of 4 frames each. L never moves; R slides +0.5 per frame in step 0, M rests.

    Contact: L's bottom nodes throughout; R's bottom nodes in step 0; in step 1, R's top nodes
    touch only from frame 6 on, while R slides +1 per frame from frame 4 to 8.
    """
    layout = three_blocks()
    r0 = reference_positions(layout)
    times = np.arange(9.0)
    positions = np.repeat(r0[None], 9, axis=0)
    right = np.zeros(layout.node_shape, dtype=bool)
    right[8:] = True
    for f in range(9):
        shift = 0.5 * min(f, 4) + 1.0 * max(f - 4, 0)
        positions[f, 0][right] += shift
    on_bottom = np.zeros((9, *layout.node_shape), dtype=bool)
    on_top = np.zeros_like(on_bottom)
    on_bottom[:, 0:3, :, 0] = True  # L bottom face
    on_bottom[0:5, 8:, :, 0] = True  # R bottom face during step 0
    on_top[6:, 8:, :, 4] = True  # R top face from frame 6
    steps = [(0.0, 4.0, "slide", {}, 0), (4.0, 8.0, "lift", {}, 0)]
    return layout, times, positions, on_bottom, on_top, steps


def test_contact_nodes_that_do_not_move_have_zero_slip_and_sliding_ones_their_slide():
    layout, times, positions, on_bottom, on_top, steps = sliding_series()
    slip = contact_slip(times, positions, on_bottom | on_top, layout, steps)
    assert slip.shape == (2, 3)
    assert slip[0, 0] == 0.0 and slip[1, 0] == 0.0  # L anchored
    assert np.isnan(slip[0, 1]) and np.isnan(slip[1, 1])  # M never touches
    assert slip[0, 2] == pytest.approx(2.0)  # R slid 4 x 0.5 while touching
    assert slip[1, 2] == pytest.approx(2.0)  # touching only for the pairs (6, 7) and (7, 8)


def test_anchoring_is_reported_from_the_contact_flags():
    layout, times, positions, on_bottom, on_top, steps = sliding_series()
    on_top[:, 0:3, :, 4] = True  # L touches both plates
    ends = step_frames(times, steps)[:, 1]
    bottom, top = plate_contacts(on_bottom, on_top, layout, ends)
    assert bottom.tolist() == [[True, False, True], [True, False, False]]
    assert top.tolist() == [[True, False, False], [True, False, True]]
    assert [anchor_state(b, t) for b, t in zip(bottom[0], top[0])] == ["anchored", "free", "bottom"]
    metrics = walk_metrics(times, positions, layout, steps, on_bottom, on_top)
    assert dict(metrics.steps[1].contact) == {"L": "anchored", "M": "free", "R": "top"}
    assert metrics.steps[0].slip["L"] == 0.0 and metrics.steps[0].slip["M"] is None
    assert metrics.to_dict()["steps"][0]["anchored"] == ["L"]


def test_bad_contact_flags_are_rejected():
    layout, times, positions, on_bottom, on_top, steps = sliding_series()
    with pytest.raises(GelbotsInputError, match="both on_bottom and on_top"):
        walk_metrics(times, positions, layout, steps, on_bottom=on_bottom)
    with pytest.raises(GelbotsInputError, match="contact must have shape"):
        contact_slip(times, positions, on_bottom[:, :-1], layout, steps)
    with pytest.raises(GelbotsInputError, match="bool"):
        contact_slip(times, positions, on_bottom.astype(int), layout, steps)
    with pytest.raises(GelbotsInputError, match="frames must be in"):
        plate_contacts(on_bottom, on_top, layout, [9])


# ---------------------------------------------------------------------------------------------
# Helpers


def test_equilibrium_reached():
    assert equilibrium_reached(np.array([1e-8, 5e-7]), 1e-6)
    assert not equilibrium_reached(np.array([1e-8, 2e-6]), 1e-6)
    assert not equilibrium_reached(np.array([np.nan]), 1e-6)
    with pytest.raises(GelbotsInputError, match="tol"):
        equilibrium_reached(np.zeros(3), 0.0)
    with pytest.raises(GelbotsInputError, match="empty"):
        equilibrium_reached(np.zeros(0), 1e-6)


def test_swelling_ratio_is_the_cube_root_of_the_volume_ratio():
    np.testing.assert_allclose(swelling_ratio([8.0, 1.0, 27.0], 1.0), [2.0, 1.0, 3.0])
    np.testing.assert_allclose(swelling_ratio(np.full(2, 2.0), [2.0, 0.25]), [1.0, 2.0])
    with pytest.raises(GelbotsInputError, match="reference"):
        swelling_ratio([1.0], 0.0)


def test_metrics_without_cycles_serialise_to_strict_json():
    layout = three_blocks()
    steps = protocol(n_cycles=0)
    times, positions = translated_series(layout, steps, lambda s, step: 1.0)
    summary = walk_metrics(times, positions, layout, steps).to_dict()
    text = json.dumps(summary, allow_nan=False)
    assert json.loads(text)["stride_mean"] is None
    assert summary["cycle_time_s"] is None and summary["speed_um_per_s"] is None


def test_plates_held_asks_for_both_plates_in_every_frame_of_the_cycles():
    layout = three_blocks()
    steps = protocol(1)
    start = reference_positions(layout)  # z from 0 to 4: touches a bottom 0 and a top 4
    times = np.array([0.0, 15.0, 20.0, 45.0, 80.0])
    positions = np.stack([start] * times.size)
    assert plates_held(times, positions, layout, steps, 0.0, 4.0)
    lifted = positions.copy()
    lifted[3, 2] += 0.01  # frame 3 (t = 45, in the cycle): off the bottom plate
    assert not plates_held(times, lifted, layout, steps, 0.0, 4.01)
    assert not plates_held(times, lifted, layout, steps, 0.0, 4.0)
    early = positions.copy()
    early[1, 2] *= 0.5  # t = 15: the initial steps (the bot starts free of the top plate)
    assert plates_held(times, early, layout, steps, 0.0, 4.0)
    outside = positions.copy()
    outside[4, 2][~layout.region_node_masks().any(axis=0)] = 4.0  # nodes outside the gel
    outside[4, 2][layout.region_node_masks().any(axis=0)] *= 0.5
    assert not plates_held(times, outside, layout, steps, 0.0, 4.0)


T = np.linspace(0.0, 1000.0, 201)


@pytest.mark.parametrize(
    ("theta", "behaviour", "cycles"),
    [
        (5.0 * (1.0 - np.exp(-T / 100.0)), "settles", 0),  # a first-order lag
        # a lag with an overshoot of 0.05 K, below the 0.1 K that counts
        (
            5.0 * (1.0 - np.exp(-T / 100.0)) + 0.05 * np.sin(T / 50.0) * np.exp(-T / 300.0),
            "settles",
            0,
        ),
        (5.0 + 2.0 * np.sin(2.0 * np.pi * T / 200.0), "oscillates", 5),  # 5 periods
        # one and a half periods only: not two cycles
        (5.0 + 2.0 * np.sin(2.0 * np.pi * np.minimum(T, 300.0) / 200.0), "settles", 1),
        (np.exp(T / 300.0), "runaway", 0),  # rising faster and faster
        (10.0 * (1.0 - np.exp(-T / 600.0)), "still rising", 0),  # a level beyond the run
        (10.0 * np.exp(-T / 600.0), "still falling", 0),
    ],
)
def test_heating_behaviour_classifies_known_histories(theta, behaviour, cycles):
    result = heating_behaviour(T, theta, amplitude=0.1)
    assert result["behaviour"] == behaviour
    assert result["cycles"] == cycles
    assert result["final"] == theta[-1] and result["max"] == theta.max()


def test_heating_behaviour_measures_the_swings_and_period():
    """A sustained sine: swings of twice its amplitude, its period; a damped one: the last
    swing below the first by the decay over the time between them."""
    sustained = heating_behaviour(T, 5.0 + 2.0 * np.sin(2.0 * np.pi * T / 200.0))
    assert sustained["period"] == pytest.approx(200.0)
    assert sustained["first_swing"] == pytest.approx(4.0) == sustained["last_swing"]
    damped = heating_behaviour(T, 5.0 + 2.0 * np.exp(-T / 400.0) * np.cos(2.0 * np.pi * T / 200.0))
    assert damped["behaviour"] == "oscillates"
    assert damped["last_swing"] < damped["first_swing"]
    assert damped["period"] == pytest.approx(200.0, abs=5.0)  # frames every 5 τ0
