"""Lattice builders, world assembly and temperature schedules (no compiled engine)."""

import math

import numpy as np
import pytest

from gelbots import lattice
from gelbots.errors import GelbotsInputError
from gelbots.physics.langevin import zeta
from gelbots.physics.material import GelMaterial
from gelbots.stimuli import schedule

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FJC = GelMaterial(phi0=0.1, c0=1e-3, n=4.0)
LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0)


def test_box_geometry_and_fields():
    gel = lattice.box((2, 3, 4), FJC, origin=(1.0, -2.0, 0.5), name="b")
    assert gel.shape == (2, 3, 4)
    assert gel.n_elements == 24
    ref = np.asarray(gel.reference_positions)
    assert ref.shape == (3, 3, 4, 5)
    np.testing.assert_array_equal(ref[:, 0, 0, 0], [1.0, -2.0, 0.5])
    np.testing.assert_array_equal(ref[:, 2, 3, 4], [3.0, 1.0, 4.5])
    assert np.all(gel.node_mask)
    counts = np.asarray(gel.node_element_count)
    assert counts[0, 0, 0] == 1 and counts[1, 1, 1] == 8 and counts[0, 1, 1] == 4
    f = gel.fields
    np.testing.assert_array_equal(f.phi0, 0.1)
    np.testing.assert_array_equal(f.n, 4.0)
    np.testing.assert_array_equal(f.n_plain, 4.0)  # n + l, l = 0
    np.testing.assert_allclose(f.zeta0_folded, zeta(0.5), rtol=1e-14)
    assert gel.region_names == ("gel",)


def test_neo_hookean_fields_have_unit_zeta0():
    gel = lattice.box((1, 1, 1), NEO)
    assert np.isinf(gel.fields.n).all()
    np.testing.assert_array_equal(gel.fields.zeta0_folded, 1.0)


def test_loop_zeta0_follows_strand_model():
    shared = lattice.box((1, 1, 1), LOOPS).fields
    literal = lattice.box((1, 1, 1), LOOPS.with_(strand_model="report-literal")).fields
    np.testing.assert_allclose(shared.zeta0_unfolded, zeta(0.5))  # zeta(n^-1/2), docs/model.md §6.9
    np.testing.assert_allclose(literal.zeta0_unfolded, zeta(1 / math.sqrt(8.0)))
    np.testing.assert_allclose(shared.zeta0_plain, zeta(1 / math.sqrt(8.0)))  # n_plain = n + l


def test_blocks_share_nodes_and_regions():
    gel = lattice.blocks(
        [
            lattice.Block((2, 2, 2), (0, 0, 0), NEO, "L"),
            lattice.Block((3, 2, 1), (2, 0, 0), FJC, "M"),
        ],
        name="bot",
    )
    assert gel.shape == (5, 2, 2)
    assert gel.n_elements == 8 + 6
    assert gel.region_names == ("L", "M")
    rid = np.asarray(gel.region_id)
    assert (rid[:2] == 0).all() and (rid[2:, :, 0] == 1).all()
    mask = np.asarray(gel.element_mask)
    assert not mask[2:, :, 1].any()
    # the interface plane x = 2 is one set of nodes, touched by both blocks
    counts = np.asarray(gel.node_element_count)
    assert counts[2, 1, 1] == 4 + 2  # 4 elements of L, 2 of M
    assert not np.asarray(gel.node_mask)[4, 0, 2]  # above M's far end
    np.testing.assert_array_equal(np.asarray(gel.fields.n)[2:, :, 0], 4.0)


def test_blocks_negative_offsets_shift_grid():
    gel = lattice.blocks(
        [
            lattice.Block((1, 1, 1), (-1, 0, 0), NEO, "a"),
            lattice.Block((1, 1, 1), (0, 0, 0), NEO, "b"),
        ]
    )
    assert gel.shape == (2, 1, 1) and gel.region_names == ("a", "b")


def test_blocks_reject_overlap_and_conflicting_materials():
    with pytest.raises(GelbotsInputError, match="overlaps"):
        lattice.blocks(
            [
                lattice.Block((2, 2, 2), (0, 0, 0), NEO, "a"),
                lattice.Block((2, 2, 2), (1, 1, 1), NEO, "b"),
            ]
        )
    with pytest.raises(GelbotsInputError, match="two different materials"):
        lattice.blocks(
            [
                lattice.Block((1, 1, 1), (0, 0, 0), NEO, "a"),
                lattice.Block((1, 1, 1), (1, 0, 0), FJC, "a"),
            ]
        )


def test_from_voxels_regions_and_validation():
    mask = np.zeros((4, 2, 1), dtype=bool)
    mask[0] = mask[3] = True
    regions = np.zeros((4, 2, 1), dtype=int)
    regions[3] = 7
    gel = lattice.from_voxels(mask, regions, {0: NEO, 7: FJC}, {7: "seven"})
    assert gel.region_names == ("region0", "seven")
    assert gel.n_elements == 4
    node_mask = np.asarray(gel.node_mask)
    assert node_mask[1].all() and node_mask[3].all() and not node_mask[2].any()
    np.testing.assert_array_equal(np.asarray(gel.region_id)[3], 1)
    np.testing.assert_array_equal(np.asarray(gel.fields.n)[3], 4.0)
    assert np.isinf(np.asarray(gel.fields.n)[1:3]).all()  # inactive: first region's values
    with pytest.raises(GelbotsInputError, match="no material for region"):
        lattice.from_voxels(mask, regions, {0: NEO})
    with pytest.raises(GelbotsInputError, match="shape"):
        lattice.from_voxels(mask, np.zeros((2, 2, 1), dtype=int), NEO)
    with pytest.raises(GelbotsInputError, match="no active element"):
        lattice.from_voxels(np.zeros((2, 2, 2), bool), None, NEO)
    with pytest.raises(GelbotsInputError, match="3-D"):
        lattice.from_voxels(np.ones((2, 2), bool), None, NEO)
    with pytest.raises(GelbotsInputError, match="strand_model"):
        lattice.from_voxels(
            mask, regions, {0: LOOPS, 7: LOOPS.with_(strand_model="report-literal")}
        )


def test_box_rejects_bad_shape():
    with pytest.raises(GelbotsInputError, match="shape"):
        lattice.box((2, 0, 2), NEO)
    with pytest.raises(GelbotsInputError, match="shape"):
        lattice.box((2, 2), NEO)


def test_patterned_sections_alternate_loops():
    gel = lattice.patterned_sections(LOOPS, FJC, n_sections=8, section_shape=(2, 1, 1))
    assert gel.shape == (16, 1, 1)
    assert gel.region_names == tuple(f"section{k}" for k in range(8))
    loops = np.asarray(gel.fields.l)[:, 0, 0]
    np.testing.assert_array_equal(loops, np.repeat([0.0, 4.0] * 4, 2))
    first = lattice.patterned_sections(LOOPS, FJC, n_sections=3, loops_first=True)
    np.testing.assert_array_equal(np.asarray(first.fields.l)[::3, 0, 0], [4.0, 0.0, 4.0])


def test_world_regions_and_constraints():
    a = lattice.blocks(
        [
            lattice.Block((1, 1, 1), (0, 0, 0), NEO, "L"),
            lattice.Block((1, 1, 1), (1, 0, 0), NEO, "M"),
        ],
        name="a",
    )
    b = lattice.box((1, 1, 1), NEO, name="b", region="M")
    world = lattice.make_world([a, b], temperature=schedule.per_region({"M": 30.0, "L": 15.0}))
    assert world.region_names == ("L", "M")
    np.testing.assert_array_equal(np.asarray(world.region_index[0])[:, 0, 0], [0, 1])
    np.testing.assert_array_equal(world.region_index[1], 1)
    np.testing.assert_array_equal(np.asarray(world.temperature.schedule.values), [[15.0, 30.0]])
    walled = world.frictionless_wall(0, "z-").clamp(1, "x+")
    fixed = np.asarray(walled.fixed[0])
    assert fixed[2, :, :, 0].all() and not fixed[2, :, :, 1].any() and not fixed[:2].any()
    assert np.asarray(walled.fixed[1])[:, 1].all() and not np.asarray(walled.fixed[1])[:, 0].any()
    with pytest.raises(GelbotsInputError, match="unique"):
        lattice.make_world([a, a])
    with pytest.raises(GelbotsInputError, match="missing"):
        lattice.make_world([a], temperature=schedule.per_region({"L": 15.0}))
    with pytest.raises(GelbotsInputError, match="columns"):
        lattice.make_world([a], temperature=schedule.per_region([15.0, 20.0, 25.0]))
    with pytest.raises(GelbotsInputError, match="face"):
        world.clamp(0, "w+")


def test_world_rejects_mixed_models():
    g1 = lattice.box((1, 1, 1), LOOPS, name="one")
    g2 = lattice.box((1, 1, 1), LOOPS.with_(density_model="exact"), name="two")
    with pytest.raises(GelbotsInputError, match="density_model"):
        lattice.make_world([g1, g2])


def test_world_exact_models_need_one_segment_pair():
    exact = LOOPS.with_(density_model="exact")
    g1 = lattice.box((1, 1, 1), exact, name="one")
    g2 = lattice.box((1, 1, 1), exact.with_(l=5.0), name="two")
    assert lattice.make_world([g1]).exact_segments == (4, 4)
    with pytest.raises(GelbotsInputError, match=r"\(n, l\)"):
        lattice.make_world([g1, g2])


# --- schedules --------------------------------------------------------------------------------


def test_step_change_switches_at_the_right_time():
    s = schedule.step_change(10.0, 30.0, 15.0)
    values = [float(s.region_temperatures(t)[0]) for t in (0.0, 9.999, 10.0, 50.0)]
    assert values == [30.0, 30.0, 15.0, 15.0]


def test_piecewise_table_per_region_and_ramp():
    table = schedule.piecewise(
        [0.0, 5.0, 20.0], {"L": [30.0, 15.0, 15.0], "R": [30.0, 30.0, 15.0]}, ramp=2.0
    )
    ordered = table.for_regions(["R", "L"])
    np.testing.assert_allclose(ordered.region_temperatures(1.0), [30.0, 30.0])
    np.testing.assert_allclose(ordered.region_temperatures(6.0), [30.0, 22.5])  # mid-ramp L
    np.testing.assert_allclose(ordered.region_temperatures(7.0), [30.0, 15.0])
    np.testing.assert_allclose(ordered.region_temperatures(21.5), [18.75, 15.0])
    region_index = np.array([[[0, 1]]])
    np.testing.assert_allclose(ordered.element_temperatures(100.0, region_index), [[[15, 15]]])


def test_piecewise_before_first_time_uses_first_row():
    s = schedule.piecewise([5.0, 8.0], [20.0, 25.0])
    assert float(s.region_temperatures(0.0)[0]) == 20.0


def test_schedule_validation():
    with pytest.raises(GelbotsInputError, match="strictly increasing"):
        schedule.piecewise([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(GelbotsInputError, match="ramp"):
        schedule.piecewise([0.0, 1.0], [1.0, 2.0], ramp=2.0)
    with pytest.raises(GelbotsInputError, match="shape"):
        schedule.piecewise([0.0, 1.0], [1.0, 2.0, 3.0])
    with pytest.raises(GelbotsInputError, match="finite"):
        schedule.constant(float("nan"))


def test_constant_schedule_broadcasts_to_elements():
    s = schedule.constant(25.0)
    out = s.element_temperatures(3.0, np.zeros((2, 3, 1), dtype=int))
    assert out.shape == (2, 3, 1) and np.all(np.asarray(out) == 25.0)


def test_element_materials_mix_materials_in_one_region():
    gel = lattice.blocks([lattice.Block((3, 1, 1), (0, 0, 0), NEO, "a")])
    mixed = lattice.with_element_materials(gel, np.array([1, 0, 1]).reshape(3, 1, 1), [NEO, FJC])
    assert mixed.region_names == ("a",) and mixed.materials == (NEO, FJC)
    assert np.asarray(mixed.fields.n).ravel().tolist() == [FJC.n, NEO.n, FJC.n]
    with pytest.raises(GelbotsInputError, match="outside the 2 materials"):
        lattice.with_element_materials(gel, np.array([0, 2, 1]).reshape(3, 1, 1), [NEO, FJC])
    with pytest.raises(GelbotsInputError, match="shape"):
        lattice.with_element_materials(gel, np.zeros((2, 1, 1), dtype=int), [NEO])
