"""Plates, friction laws and gel-gel steric repulsion (gelbots.contact)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import Delaunay

import gelbots  # noqa: F401  (float64)
from gelbots.contact import (
    Plates,
    RepulsionParams,
    boundary_surface,
    make_plate_hooks,
    plate_velocities,
    project_onto_plates,
    repulsion_energy,
    signed_distance,
)
from gelbots.errors import GelbotsInputError
from gelbots.repulsion import (
    make_repulsion_energy,
    pair_budget,
    pair_budget_overflow,
    smallest_box_gap,
)
from gelbots.run.loop import advance_to

# ------------------------------------------------------------------------------ helpers


def node_row(points):
    """(n, 3) list of node positions -> (3, n, 1, 1) node array."""
    return jnp.asarray(np.asarray(points, dtype=float).T[:, :, None, None])


def box_nodes(shape, origin=(0.0, 0.0, 0.0)):
    """Undeformed node grid of a box of ``shape`` elements, (3, X, Y, Z)."""
    axes = [np.arange(n + 1.0) + o for n, o in zip(shape, origin, strict=True)]
    return jnp.asarray(np.stack(np.meshgrid(*axes, indexing="ij")))


def single(points, forces, plates, drag=1.0):
    positions, forces = node_row(points), node_row(forces)
    n = positions.shape[1]
    drag = jnp.full((n, 1, 1), drag)
    active = jnp.ones((n, 1, 1), dtype=bool)
    return plate_velocities(positions, forces, drag, active, plates)


# ------------------------------------------------------------------------------ plates


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"bottom_z": 1.0, "top_z": 1.0}, "top_z"),
        ({"friction": -1.0}, "friction"),
        ({"top_friction": -0.1}, "top_friction"),
        ({"law": "viscous"}, "law"),
        ({"v_eps": 0.0}, "v_eps"),
        ({"tolerance": -1e-3}, "tolerance"),
        ({"bottom_z": float("nan")}, "bottom_z"),
    ],
)
def test_plates_validation_names_the_parameter(kwargs, key):
    with pytest.raises(GelbotsInputError, match=key):
        Plates(**kwargs)


def test_node_pushed_into_bottom_plate_stays_and_reaction_balances_push():
    plates = Plates(bottom_z=0.0, top_z=5.0)
    v, contact = single([[0.3, 0.2, 0.0]], [[0.0, 0.0, -2.5]], plates)
    assert float(v[2, 0, 0, 0]) == 0.0
    assert bool(contact.on_bottom[0, 0, 0]) and not bool(contact.on_top[0, 0, 0])
    assert float(contact.normal_force[0, 0, 0]) == pytest.approx(2.5)
    moved = project_onto_plates(node_row([[0.3, 0.2, 0.0]]) + 0.1 * v, plates)
    assert float(moved[2, 0, 0, 0]) == 0.0


def test_node_pushed_into_top_plate_gets_reaction():
    plates = Plates(bottom_z=0.0, top_z=5.0)
    v, contact = single([[0.0, 0.0, 5.0]], [[0.0, 0.0, 0.7]], plates)
    assert float(v[2, 0, 0, 0]) == 0.0
    assert bool(contact.on_top[0, 0, 0])
    assert float(contact.normal_force[0, 0, 0]) == pytest.approx(0.7)


def test_node_pulled_away_leaves_the_plate():
    plates = Plates(bottom_z=0.0, top_z=5.0, friction=1e3)
    v, contact = single([[0.0, 0.0, 0.0]], [[0.4, 0.0, 1.5]], plates, drag=2.0)
    assert float(v[2, 0, 0, 0]) == pytest.approx(0.75)
    assert float(v[0, 0, 0, 0]) == pytest.approx(0.2)  # unloaded: no friction
    assert float(contact.normal_force[0, 0, 0]) == 0.0


def test_plates_are_never_penetrated_after_projection():
    rng = np.random.default_rng(1)
    plates = Plates(bottom_z=-1.0, top_z=1.0, friction=10.0)
    velocity_hook, project = make_plate_hooks(plates)
    positions = jnp.asarray(rng.uniform(-1.0, 1.0, (3, 4, 4, 4)))
    drag = jnp.ones((4, 4, 4))
    active = jnp.ones((4, 4, 4), dtype=bool)
    step = jax.jit(lambda r, f: project(r + 0.5 * velocity_hook(r, f, drag, active, 0.0)[0]))
    for _ in range(50):
        forces = jnp.asarray(rng.normal(0.0, 1.0, positions.shape))
        positions = step(positions, forces)
        assert float(positions[2].min()) >= -1.0 and float(positions[2].max()) <= 1.0
    assert bool(jnp.any(positions[2] == -1.0)) and bool(jnp.any(positions[2] == 1.0))


@pytest.mark.parametrize("law", ["drag", "coulomb"])
def test_frictionless_tangential_velocity_is_free(law):
    plates = Plates(bottom_z=0.0, friction=0.0, law=law)
    v, contact = single([[0.0, 0.0, 0.0]], [[0.3, -0.6, -4.0]], plates, drag=3.0)
    np.testing.assert_allclose(np.asarray(v[:, 0, 0, 0]), [0.1, -0.2, 0.0], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(contact.tangential_force[:, 0, 0, 0]), 0.0, atol=1e-15)


def test_drag_law_matches_model_and_large_friction_anchors_loaded_nodes():
    points = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.5]]  # on the plate / above it
    forces = [[0.3, 0.4, -1.0], [0.3, 0.4, -1.0]]
    v, contact = single(points, forces, Plates(bottom_z=0.0, friction=2.0), drag=0.5)
    np.testing.assert_allclose(np.asarray(v[:2, 0, 0, 0]), np.array([0.3, 0.4]) / 2.5)
    np.testing.assert_allclose(
        np.asarray(contact.tangential_force[:, 0, 0, 0]), -2.0 * 1.0 * np.asarray(v[:2, 0, 0, 0])
    )
    v_big, _ = single(points, forces, Plates(bottom_z=0.0, friction=1e9), drag=0.5)
    assert float(jnp.abs(v_big[:2, 0]).max()) < 1e-9
    np.testing.assert_allclose(np.asarray(v_big[:, 1, 0, 0]), [0.6, 0.8, -2.0])  # off the plate


def test_top_friction_overrides_top_plate_only():
    plates = Plates(bottom_z=0.0, top_z=1.0, friction=1e9, top_friction=0.0)
    points = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    v, _ = single(points, [[1.0, 0.0, -1.0], [1.0, 0.0, 1.0]], plates)
    assert abs(float(v[0, 0, 0, 0])) < 1e-8
    assert float(v[0, 1, 0, 0]) == pytest.approx(1.0)


def coulomb(f_t, load, *, mu=1.0, drag=1.0, v_eps=1e-5):
    plates = Plates(bottom_z=0.0, friction=mu, law="coulomb", v_eps=v_eps)
    v, contact = single([[0.0, 0.0, 0.0]], [[f_t[0], f_t[1], -load]], plates, drag=drag)
    return np.asarray(v[:, 0, 0, 0]), np.asarray(contact.tangential_force[:, 0, 0, 0])


def test_coulomb_below_threshold_creeps_at_order_v_eps():
    v, friction = coulomb((0.3, 0.4), 1.0, drag=1e-3)  # |F_t| = 0.5 < mu N = 1
    speed = np.hypot(*v[:2])
    assert speed == pytest.approx(1e-5 * 0.5 / np.sqrt(1.0 - 0.25), rel=1e-2)  # drag negligible
    np.testing.assert_allclose(friction, -np.array([0.3, 0.4]), rtol=1e-3)  # holds the node


def test_coulomb_above_threshold_slides_with_the_excess_force():
    v, friction = coulomb((1.8, -2.4), 1.0, drag=2.0)  # |F_t| = 3 > mu N = 1
    direction = np.array([0.6, -0.8])
    np.testing.assert_allclose(v[:2], direction * (3.0 - 1.0) / 2.0, rtol=1e-8)
    np.testing.assert_allclose(friction, -direction, rtol=1e-8)  # |F_fric| -> mu N
    assert v[2] == 0.0


@pytest.mark.parametrize("f_t", [(1e-3, 2e-3), (0.7, -0.7), (0.99, 0.0), (5.0, 1.0)])
def test_coulomb_velocity_parallel_to_force_and_balances(f_t):
    drag, load, v_eps = 0.3, 1.0, 1e-4
    v, friction = coulomb(f_t, load, drag=drag, v_eps=v_eps)
    f = np.asarray(f_t)
    vt = v[:2]
    assert vt[0] * f[1] - vt[1] * f[0] == pytest.approx(0.0, abs=1e-12) and vt @ f > 0.0
    assert friction @ vt < 0.0  # friction opposes motion
    speed = np.hypot(*vt)
    np.testing.assert_allclose(friction, -load * vt / np.sqrt(speed**2 + v_eps**2), rtol=1e-10)
    np.testing.assert_allclose(drag * vt - friction, f, rtol=1e-10)  # force balance


def test_inactive_nodes_do_not_move_and_zero_drag_is_safe():
    positions = node_row([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    forces = node_row([[1.0, 1.0, -1.0], [1.0, 1.0, -1.0]])
    active = jnp.asarray([True, False])[:, None, None]
    drag = jnp.asarray([1.0, 0.0])[:, None, None]
    for law in ("drag", "coulomb"):
        plates = Plates(bottom_z=0.0, friction=1.0, law=law)
        v, contact = plate_velocities(positions, forces, drag, active, plates)
        assert bool(jnp.all(jnp.isfinite(v)))
        assert float(jnp.abs(v[:, 1]).max()) == 0.0
        assert not bool(contact.on_bottom[1, 0, 0]) and float(contact.normal_force[1, 0, 0]) == 0


def test_plate_hooks_jit_and_report_contact_fields():
    plates = Plates(bottom_z=0.0, top_z=2.0, friction=1.0, law="coulomb")
    velocity_hook, projection_hook = make_plate_hooks(plates)
    positions = box_nodes((1, 1, 2))
    forces = jnp.zeros_like(positions).at[2].set(-1.0)
    drag = jnp.ones(positions.shape[1:])
    active = jnp.ones(positions.shape[1:], dtype=bool)
    v, aux = jax.jit(velocity_hook)(positions, forces, drag, active, 3.0)
    assert set(aux) == {"on_bottom", "on_top", "normal_force", "tangential_force"}
    assert aux["tangential_force"].shape == (2, 2, 2, 3)
    assert int(aux["on_bottom"].sum()) == 4 and int(aux["on_top"].sum()) == 4
    assert float(aux["normal_force"].sum()) == pytest.approx(4.0)  # only bottom nodes loaded
    np.testing.assert_allclose(np.asarray(v[2, :, :, 1:]), -1.0)
    shifted = jax.jit(projection_hook)(positions.at[2].add(-0.5))
    assert float(shifted[2].min()) == 0.0


def test_plate_hooks_take_tuples_of_gels():
    velocity_hook, projection_hook = make_plate_hooks(Plates(bottom_z=0.0, friction=1.0))
    gels = (box_nodes((1, 1, 1)), box_nodes((2, 1, 1), origin=(3.0, 0.0, 0.0)))
    forces = tuple(jnp.zeros_like(x).at[2].set(-1.0).at[0].set(1.0) for x in gels)
    drags = tuple(jnp.ones(x.shape[1:]) for x in gels)
    active = tuple(jnp.ones(x.shape[1:], dtype=bool) for x in gels)
    velocities, aux = velocity_hook(gels, forces, drags, active, 0.0)
    assert isinstance(velocities, tuple) and len(aux["normal_force"]) == 2
    for g in range(2):
        v, contact = plate_velocities(
            gels[g], forces[g], drags[g], active[g], Plates(0.0, None, 1.0)
        )
        np.testing.assert_array_equal(np.asarray(velocities[g]), np.asarray(v))
        np.testing.assert_array_equal(
            np.asarray(aux["on_bottom"][g]), np.asarray(contact.on_bottom)
        )
    projected = projection_hook(tuple(x.at[2].add(-2.0) for x in gels))
    assert all(float(x[2].min()) == 0.0 for x in projected)


def test_no_plate_means_no_contact_and_no_clipping():
    positions = node_row([[0.0, 0.0, -100.0]])
    v, contact = single([[0.0, 0.0, -100.0]], [[0.0, 0.0, -1.0]], Plates())
    assert float(v[2, 0, 0, 0]) == -1.0 and not bool(contact.on_bottom.any())
    np.testing.assert_array_equal(np.asarray(project_onto_plates(positions, Plates())), positions)


# ------------------------------------------------------------------------------ surfaces


def element_containing(mask, point):
    index = np.floor(point).astype(int)
    if np.any(index < 0) or np.any(index >= mask.shape):
        return False
    return bool(mask[tuple(index)])


@pytest.mark.parametrize(
    ("mask", "n_quads", "n_nodes"),
    [
        (np.ones((2, 2, 2), bool), 24, 26),
        (np.ones((1, 1, 1), bool), 6, 8),
        (np.ones((3, 1, 1), bool), 14, 16),  # 3 x 6 faces - 2 x 2 shared
        (np.array([[[1], [1]], [[1], [0]]], bool), 14, 16),  # flat L: 3 elements, 2 shared faces
        # cube minus a corner element: 3 outer faces lost, 3 inner ones exposed; the removed
        # corner's outer vertex leaves, the centre node comes to the surface
        (np.ones((2, 2, 2), bool) & ~np.eye(8, dtype=bool)[7].reshape(2, 2, 2), 24, 26),
        # 3D L (2 x 1 x 2 minus the top of column x = 1): 18 - 4 quads; 12 nodes - 2
        (np.array([[[1, 1]], [[1, 0]]], bool), 14, 16),
    ],
)
def test_boundary_surface_counts_and_outward_orientation(mask, n_quads, n_nodes):
    surface = boundary_surface(mask)
    assert surface.quads.shape == (n_quads, 4)
    assert surface.nodes.shape == (n_nodes,)
    assert surface.grid_shape == tuple(n + 1 for n in mask.shape)
    corners = np.asarray(box_nodes(mask.shape)).reshape(3, -1)[:, surface.quads]  # (3, Q, 4)
    normal = np.cross(corners[..., 1] - corners[..., 0], corners[..., 3] - corners[..., 0], axis=0)
    centre = corners.mean(axis=2)
    for q in range(n_quads):
        assert np.linalg.norm(normal[:, q]) == pytest.approx(1.0)
        assert element_containing(mask, centre[:, q] - 0.1 * normal[:, q])
        assert not element_containing(mask, centre[:, q] + 0.1 * normal[:, q])


def test_boundary_surface_rejects_bad_masks():
    with pytest.raises(GelbotsInputError, match="mask"):
        boundary_surface(np.ones((2, 2), bool))
    with pytest.raises(GelbotsInputError, match="no active element"):
        boundary_surface(np.zeros((2, 2, 2), bool))


def test_signed_distance_to_a_unit_cube():
    surface = boundary_surface(np.ones((1, 1, 1), bool))
    points = jnp.asarray(
        [
            [0.5, 0.5, 1.2],  # above the top face
            [0.5, 0.5, 0.9],  # inside, near the top face
            [1.3, 1.3, 1.3],  # beyond a corner
            [0.5, 0.5, 0.5],  # centre
            [1.3, 1.4, 0.5],  # beyond an edge
            [1.0, 1.0, 1.0],  # on a corner
            [0.8, 0.9, 0.95],  # inside, nearest to the top face
        ]
    ).T
    expected = [0.2, -0.1, np.sqrt(3 * 0.09), -0.5, 0.5, 0.0, -0.05]
    s = signed_distance(points, box_nodes((1, 1, 1)), surface)
    np.testing.assert_allclose(np.asarray(s), expected, atol=1e-11)


# ------------------------------------------------------------------------------ repulsion

CUBE = boundary_surface(np.ones((1, 1, 1), bool))
# one compiled energy-and-gradient of two unit-cube gels, shared by the tests below
cube_energy_and_grads = jax.jit(jax.value_and_grad(repulsion_energy, argnums=(0, 1)))


def cube_pair(a, b, params=None):
    """Energy and total forces on gels a and b (unit cubes)."""
    params = RepulsionParams() if params is None else params
    energy, (grad_a, grad_b) = cube_energy_and_grads(a, b, CUBE, CUBE, params)
    return (
        float(energy),
        -np.asarray(grad_a).sum(axis=(1, 2, 3)),
        -np.asarray(grad_b).sum(axis=(1, 2, 3)),
    )


def facing_cubes_energy(gap, params):
    return cube_pair(box_nodes((1, 1, 1)), box_nodes((1, 1, 1), (1.0 + gap, 0.0, 0.0)), params)[0]


@pytest.mark.parametrize("params", [RepulsionParams(), RepulsionParams(cutoff=0.8, strength=2.0)])
@pytest.mark.slow
def test_cube_repulsion_zero_far_and_matches_face_to_face_law(params):
    assert facing_cubes_energy(params.cutoff, params) == 0.0
    assert facing_cubes_energy(3.0, params) == 0.0
    gaps = np.linspace(0.05, 0.95, 7) * params.cutoff
    energies = [facing_cubes_energy(g, params) for g in gaps]
    assert all(e > 0 for e in energies) and np.all(np.diff(energies) < 0)
    # 4 nodes of each facing face at distance gap from the other face
    expected = 8 * params.strength * (1 - gaps / params.cutoff) ** 2
    np.testing.assert_allclose(energies, expected, rtol=1e-10)


@pytest.mark.slow
def test_repulsion_is_symmetric_and_gradient_pushes_apart():
    a = box_nodes((1, 1, 1))
    b = box_nodes((1, 1, 1), origin=(1.2, 0.3, -0.2))
    energy, force_a, force_b = cube_pair(a, b)
    assert energy > 0.0 and energy == pytest.approx(cube_pair(b, a)[0], rel=1e-12)
    assert force_a[0] < 0.0 < force_b[0]
    np.testing.assert_allclose(force_a + force_b, 0.0, atol=1e-12)  # action = reaction


@pytest.mark.slow
def test_crossed_nodes_are_pushed_back_harder_the_deeper_they_go():
    b = box_nodes((1, 1, 1))
    # corners of a (at y = z = 0.5) and of b (at 1, 1, 1) are the nodes that cross
    results = [cube_pair(box_nodes((1, 1, 1), (1.0 - d, 0.5, 0.5)), b) for d in (-0.2, 0, 0.1, 0.3)]
    energies = [e for e, _, _ in results]
    push_back = [f_a[0] for _, f_a, _ in results]  # +x: out of b
    assert np.all(np.diff(energies) > 0) and np.all(np.diff(push_back) > 0)
    assert push_back[0] > 0.0


@pytest.mark.slow
def test_make_repulsion_energy_sums_pairs_and_jits():
    gels = [box_nodes((1, 1, 1), origin=(1.3 * i, 0.0, 0.0)) for i in range(3)]
    extra_energy = jax.jit(make_repulsion_energy([CUBE] * 3))
    pair = facing_cubes_energy(0.3, RepulsionParams())
    assert pair > 0.0
    assert float(extra_energy(tuple(gels))) == pytest.approx(2 * pair, rel=1e-12)  # 0-2 too far
    with pytest.raises(GelbotsInputError, match="positions_tuple"):
        make_repulsion_energy([CUBE] * 3)(tuple(gels[:2]))


def _bar_row(count, gap, seed=0):
    """``count`` deformed 6x2x3 bars in a row along x, ``gap`` apart (jittered nodes)."""
    mask = np.ones((6, 2, 3), bool)
    rng = np.random.default_rng(seed)
    positions = [
        box_nodes(mask.shape, origin=(i * (6.0 + gap), 0.1 * i, -0.05 * i))
        + 0.04 * rng.standard_normal((3, 7, 3, 4))
        for i in range(count)
    ]
    return boundary_surface(mask), positions


@pytest.mark.slow
def test_pruned_repulsion_equals_the_all_pairs_sum_with_its_gradient():
    """Four bars, neighbours in contact (and one pair crossed): the pruned energy and its
    forces equal the exact pair law summed over all pairs."""
    surface, positions = _bar_row(4, 0.25)
    positions[2] = positions[2] - np.array([0.4, 0.0, 0.0])[:, None, None, None]  # crossed
    params = RepulsionParams()
    pruned = jax.jit(jax.value_and_grad(make_repulsion_energy([surface] * 4, params)))
    energy, forces = pruned(tuple(positions))

    def exact(xs):
        return sum(
            repulsion_energy(xs[i], xs[j], surface, surface, params)
            for i in range(4)
            for j in range(i + 1, 4)
        )

    expected, expected_forces = jax.value_and_grad(exact)(tuple(positions))
    assert float(expected) > 0.0
    assert float(energy) == pytest.approx(float(expected), rel=1e-12)
    for got, want in zip(forces, expected_forces, strict=True):
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-14)
    assert pair_budget_overflow([surface] * 4, positions, params) is None


@pytest.mark.slow
def test_pruned_repulsion_batches_under_vmap_as_one_by_one():
    """Swarms batch (sweeps, docs/batching.md): the pruned energy and forces of a batch of two
    configurations, one pair in contact and one far apart (where the unbatched step skips
    the contact stages), equal each configuration's own."""
    surface, near = _bar_row(2, 0.25)
    _, far = _bar_row(2, 3.0, seed=1)
    energy_and_forces = jax.value_and_grad(make_repulsion_energy([surface] * 2, RepulsionParams()))
    stacked = tuple(np.stack([a, b]) for a, b in zip(near, far, strict=True))
    energies, forces = jax.jit(jax.vmap(energy_and_forces))(stacked)
    for k, positions in enumerate((near, far)):
        energy, alone = jax.jit(energy_and_forces)(tuple(positions))
        assert float(energies[k]) == pytest.approx(float(energy), rel=1e-13, abs=1e-300)
        for got, want in zip(forces, alone, strict=True):
            np.testing.assert_allclose(np.asarray(got[k]), np.asarray(want), atol=1e-15)
    assert float(energies[0]) > 0.0 and float(energies[1]) == 0.0


@pytest.mark.slow
def test_contact_report_gives_each_pairs_force_and_the_smallest_gap():
    """Three bars in a row (the middle one crossed into the first, the third 2 apart: out of
    range): the report's force on a from b is −∂U_ab/∂x_a of the exact pair law summed over
    a's nodes, action = reaction, and the smallest gap is the most negative exact signed
    distance of a node to another bar; two bars apart give the gap of their boxes."""
    surface, positions = _bar_row(3, 0.25)
    positions[1] = positions[1] - np.array([0.4, 0.0, 0.0])[:, None, None, None]  # crossed
    positions[2] = positions[2] + np.array([1.75, 0.0, 0.0])[:, None, None, None]  # far
    params = RepulsionParams()
    report = jax.jit(make_repulsion_energy([surface] * 3, params).contact_report)
    forces, gap = (np.asarray(v) for v in report(tuple(positions)))

    def pair_force(a, b):
        grad_a = jax.grad(lambda x: repulsion_energy(x, positions[b], surface, surface, params))
        return -np.asarray(grad_a(positions[a])).reshape(3, -1).sum(axis=1)

    np.testing.assert_allclose(forces[0, 1], pair_force(0, 1), atol=1e-14)
    np.testing.assert_allclose(forces[1, 0], -forces[0, 1], atol=1e-14)
    assert forces[0, 1, 0] < -1e-3  # pushed back along -x, out of the crossed bar
    np.testing.assert_array_equal(forces[:, 2], 0.0)
    nodes = [x.reshape(3, -1)[:, surface.nodes] for x in positions]
    exact = min(
        float(np.min(signed_distance(nodes[i], positions[j], surface))) for i, j in ((0, 1), (1, 0))
    )
    assert exact < 0.0 and float(gap) == pytest.approx(exact, abs=1e-12)
    shift = np.array([30.0, 0.0, 0.0])[:, None, None, None]
    far = (positions[0], positions[2], positions[2] + shift)
    _, far_gap = report(far)
    box = float(np.min(positions[2][0]) - np.max(positions[0][0]))
    assert float(far_gap) == pytest.approx(box, rel=1e-12) and box > params.cutoff
    # the swarm's summary skips the report when the boxes stay out of range: the same gap
    frames = [np.stack([x, x + shift]) for x in far]  # two frames, the second farther apart
    assert smallest_box_gap([surface] * 3, frames) == pytest.approx(box, rel=1e-12)
    # with the first pair excluded (glued) the nearest is the third bar behind the second
    length = float(np.max(positions[2][0]) - np.min(positions[2][0]))
    first = [f[:1] for f in frames]
    assert smallest_box_gap([surface] * 3, first, {(0, 1)}) == pytest.approx(30.0 - length)


def test_pair_budget_grows_linearly_and_its_overflow_is_named():
    surface, positions = _bar_row(2, 0.2)
    assert pair_budget([surface] * 16).max_pairs == 4 * 16  # not 16 * 15
    assert pair_budget([surface] * 2).max_pairs == 2
    crowd = [positions[0] + np.array([0.0, 0.0, 0.01 * k])[:, None, None, None] for k in range(6)]
    message = pair_budget_overflow([surface] * 6, crowd)
    assert message is not None and "ordered gel pairs are close" in message


def test_repulsion_params_validation():
    with pytest.raises(GelbotsInputError, match="cutoff"):
        RepulsionParams(cutoff=0.0)
    with pytest.raises(GelbotsInputError, match="strength"):
        RepulsionParams(strength=-1.0)


@pytest.mark.slow
def test_pushed_cube_stops_outside_the_other():
    """Overdamped dynamics: a springy tilted cube pushed into a fixed one never crosses it."""
    block = box_nodes((1, 1, 1))
    tilt_z, tilt_y = np.radians(20.0), np.radians(15.0)
    rz = np.array(
        [[np.cos(tilt_z), -np.sin(tilt_z), 0], [np.sin(tilt_z), np.cos(tilt_z), 0], [0, 0, 1]]
    )
    ry = np.array(
        [[np.cos(tilt_y), 0, np.sin(tilt_y)], [0, 1, 0], [-np.sin(tilt_y), 0, np.cos(tilt_y)]]
    )
    cube = ry @ rz @ (np.asarray(block).reshape(3, -1) - 0.5) + np.array([[2.4], [0.6], [0.5]])
    rest = np.linalg.norm(cube[:, :, None] - cube[:, None, :], axis=0)
    # per node, towards the block: 0.08 in all, twice what one contact holds at s = 0
    # (2 eps_r / r_c = 0.04), so the load has to spread over several contacts
    push = np.array([[-0.01], [0.0], [0.0]])
    fronts = []
    for _ in range(2500):
        offsets = cube[:, :, None] - cube[:, None, :]
        lengths = np.linalg.norm(offsets, axis=0) + np.eye(8)
        springs = -np.sum((lengths - rest) * offsets / lengths, axis=2)  # k = 1, every pair
        _, (grad, _) = cube_energy_and_grads(
            jnp.asarray(cube.reshape(3, 2, 2, 2)), block, CUBE, CUBE, RepulsionParams()
        )
        cube = cube + 0.05 * (springs + push - np.asarray(grad).reshape(3, 8))
        fronts.append(cube[0].min())
    assert fronts[-1] < 1.25  # it pressed well into the cutoff range (r_c = 0.5) ...
    assert min(fronts) > 1.0  # ... but no cube node ever entered the block (x < 1)
    assert not np.all((cube > 0.0) & (cube < 1.0), axis=0).any()
    hull = Delaunay(cube.T)
    assert np.all(hull.find_simplex(np.asarray(block).reshape(3, -1).T) < 0)


@pytest.mark.slow
def test_plate_hooks_in_the_engine_anchor_a_squeezed_gel():
    """A gel swelling (15 °C) between plates closer than its swollen height bulges: the loaded
    faces stick (friction) while its mid-plane spreads, and the plates are not penetrated."""
    from gelbots import engine, lattice
    from gelbots.physics.material import GelMaterial

    gel = lattice.box((2, 2, 2), GelMaterial(n=float("inf")))
    velocity_hook, projection_hook = make_plate_hooks(Plates(bottom_z=0.0, top_z=2.2, friction=1e3))
    world = lattice.make_world(
        gel, temperature=15.0, node_velocity=velocity_hook, project=projection_hook
    )
    state = advance_to(world, engine.init_state(world), 100.0)
    x = np.asarray(state.positions[0])
    aux = engine.observe(world, state)["aux"]
    assert x[2].min() == 0.0 and x[2].max() == pytest.approx(2.2, abs=1e-12)
    load = np.asarray(aux["normal_force"][0])
    bottom = load[np.asarray(aux["on_bottom"][0])].sum()
    top = load[np.asarray(aux["on_top"][0])].sum()
    assert bottom > 0.0 and top == pytest.approx(bottom, rel=1e-2)  # squeezed, near balance
    width = x[0].max(axis=(0, 1)) - x[0].min(axis=(0, 1))  # x-extent per node layer in z
    assert width[1] - width[0] > 0.3  # bottom face anchored, mid-plane spreads
