"""Element kinematics (docs/model.md §4.2) and node forces (docs/model.md §4.3-4.4, §6.9)."""

import itertools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import forces as frc
from gelbots import kinematics as kin
from gelbots import lattice
from gelbots.physics import stress
from gelbots.physics.material import GelMaterial

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FJC = GelMaterial(phi0=0.1, c0=1e-3, n=4.0)
LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4)
LOOPS_LITERAL = LOOPS.with_(strand_model="report-literal")
LOOPS_PLAIN = LOOPS.with_(loop_fraction=0.6, n_plain=10.0)
MATERIALS = {
    "neo": NEO,
    "fjc": FJC,
    "loops": LOOPS,
    "loops-literal": LOOPS_LITERAL,
    "loops-plain": LOOPS_PLAIN,
}
T = 20.0
RNG = np.random.default_rng(20240501)


def _world(gels, temperature=T):
    return lattice.make_world(gels, temperature=temperature)


def _distorted(gel, scale, amplitude, rng=RNG):
    x = np.asarray(gel.reference_positions) * scale
    return jnp.asarray(x + amplitude * rng.standard_normal(x.shape))


def _steady(world, g, x):
    lam = kin.mean_stretch(jnp.where(world.gels[g].element_mask, kin.first_invariant(x), 3.0))
    return frc.steady_unfolded_fraction(lam, world.gels[g].fields, frc.elastic_model(world))


def _uniform(gel, temperature):
    """The environment of a gel at one temperature (°C)."""
    return {"temperature": jnp.full(gel.shape, temperature)}


@jax.jit
def _forces(world, xs, temperature=T):
    """Analytic forces of every gel, steady p_U, uniform temperature."""
    model = frc.elastic_model(world)
    return tuple(
        frc.gel_forces(x, gel, _steady(world, g, x), _uniform(gel, temperature), model)[0]
        for g, (gel, x) in enumerate(zip(world.gels, xs, strict=True))
    )


@jax.jit
def _forces_autodiff(world, xs):
    model = frc.elastic_model(world)
    return tuple(
        frc.gel_forces_autodiff(x, gel, _steady(world, g, x), _uniform(gel, T), model)
        for g, (gel, x) in enumerate(zip(world.gels, xs, strict=True))
    )


def _energy_of_gel0(world, x, p_u):
    gel = world.gels[0]
    return frc.gel_energy(x, gel, p_u, _uniform(gel, T), frc.elastic_model(world))


_energy_and_gradient = jax.jit(jax.value_and_grad(_energy_of_gel0, argnums=1))


@pytest.fixture(scope="module")
def mixed_world():
    """Neo-Hookean, FJC, looped and partly looped blocks on one grid, with inactive elements."""
    gel = lattice.blocks(
        [
            lattice.Block((2, 2, 2), (0, 0, 0), NEO, "neo"),
            lattice.Block((2, 2, 2), (2, 0, 0), LOOPS, "loops"),
            lattice.Block((1, 2, 1), (4, 0, 0), FJC, "fjc"),
            lattice.Block((1, 1, 2), (5, 0, 0), LOOPS_PLAIN, "plain"),
        ]
    )
    return _world(gel)


@pytest.fixture(scope="module")
def literal_world():
    gel = lattice.blocks(
        [
            lattice.Block((2, 2, 2), (0, 0, 0), LOOPS_LITERAL, "loops"),
            lattice.Block((1, 2, 2), (2, 0, 0), LOOPS_LITERAL.with_(l=0.0), "fjc"),
        ]
    )
    return _world(gel)


@pytest.fixture(scope="module")
def shapes_world():
    """Homogeneous boxes (neo-Hookean, loops) and a looped gel with a hole."""
    mask = np.ones((3, 2, 2), dtype=bool)
    mask[1, 1, 1] = False
    return _world(
        [
            lattice.box((3, 3, 3), NEO, name="neo"),
            lattice.box((3, 3, 3), LOOPS, name="loops"),
            lattice.from_voxels(mask, None, LOOPS, name="holed"),
        ]
    )


# --- kinematics -------------------------------------------------------------------------------


def _diagonal_spring_i1(r):
    """(1/12) sum over the 12 face + 4 body diagonals |r_p - r_q|^2 (docs/model.md §4.2)."""
    corners = list(itertools.product((0, 1), repeat=3))
    total = 0.0
    for p, q in itertools.combinations(corners, 2):
        if sum(abs(a - b) for a, b in zip(p, q, strict=True)) >= 2:
            total += np.sum((r[(slice(None), *p)] - r[(slice(None), *q)]) ** 2)
    return total / 12.0


def test_i1_equals_diagonal_spring_form():
    gel = lattice.box((2, 1, 1), NEO)
    x = np.asarray(_distorted(gel, 1.1, 0.15))
    i1 = np.asarray(kin.first_invariant(jnp.asarray(x)))
    for i in range(2):
        expected = _diagonal_spring_i1(x[:, i : i + 2, 0:2, 0:2])
        assert i1[i, 0, 0] == pytest.approx(expected, rel=1e-13)


def test_affine_maps_give_exact_invariants():
    gel = lattice.box((2, 2, 2), NEO)
    ref = np.asarray(gel.reference_positions)
    lam, gamma = 1.3, 0.4
    dilated = jnp.asarray(lam * ref)
    np.testing.assert_allclose(kin.first_invariant(dilated), 3 * lam**2, rtol=1e-14)
    np.testing.assert_allclose(kin.volume(dilated), lam**3, rtol=1e-14)
    np.testing.assert_allclose(kin.mean_stretch(kin.first_invariant(dilated)), lam, rtol=1e-14)
    sheared = ref.copy()
    sheared[0] += gamma * ref[1]
    np.testing.assert_allclose(kin.first_invariant(jnp.asarray(sheared)), 3 + gamma**2)
    np.testing.assert_allclose(kin.volume(jnp.asarray(sheared)), 1.0, rtol=1e-14)
    a = np.array([[1.2, 0.1, -0.3], [0.05, 0.9, 0.2], [0.1, -0.1, 1.1]])
    mapped = jnp.asarray(np.einsum("ij,j...->i...", a, ref))
    np.testing.assert_allclose(kin.volume(mapped), np.linalg.det(a), rtol=1e-13)
    np.testing.assert_allclose(kin.first_invariant(mapped), np.sum(a * a), rtol=1e-13)
    stretches = np.sort(np.sqrt(np.linalg.eigvalsh(a @ a.T)))
    np.testing.assert_allclose(
        np.asarray(kin.principal_stretches(mapped))[:, 0, 0, 0], stretches, rtol=1e-12
    )
    np.testing.assert_allclose(
        kin.element_centroids(mapped)[:, 1, 0, 1], a @ np.array([1.5, 0.5, 1.5]), rtol=1e-14
    )


@pytest.mark.slow
def test_volume_gradient_of_unit_cube_corner():
    gel = lattice.box((1, 1, 1), NEO)
    grad = jax.grad(lambda x: jnp.sum(kin.volume(x)))(jnp.asarray(gel.reference_positions))
    np.testing.assert_allclose(
        grad[:, 1, 1, 1], [0.25, 0.25, 0.25], rtol=1e-14
    )  # docs/model.md §4.4
    np.testing.assert_allclose(grad[:, 0, 0, 0], [-0.25, -0.25, -0.25], rtol=1e-14)


@pytest.mark.slow
def test_walsh_transform_round_trip_and_assembly():
    gel = lattice.box((2, 3, 1), NEO)
    x = _distorted(gel, 1.0, 0.2)
    modes = kin.walsh_modes(x)
    corners = kin.corners_from_modes({k: v / 8.0 for k, v in modes.items()})
    for a, b, c in kin.CORNERS:
        np.testing.assert_allclose(corners[(a, b, c)], kin.corner(x, a, b, c), atol=1e-14)
    ones = jnp.ones((2, 3, 1))
    np.testing.assert_array_equal(kin.assemble_uniform(ones), gel.node_element_count)
    assembled = kin.assemble_corners({k: jnp.ones((1, 2, 3, 1)) for k in kin.CORNERS})
    np.testing.assert_array_equal(assembled[0], gel.node_element_count)


# --- forces -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_spring_form_corner_forces_match_walsh_basis_and_volume_gradient():
    gel = lattice.box((2, 3, 2), NEO)
    x = _distorted(gel, 1.3, 0.2)
    k = kin.element_kinematics(x)
    ones, zeros = jnp.ones(gel.shape), jnp.zeros(gel.shape)
    spring = frc.corner_forces(x, k.cofactors, ones, zeros)  # -dI1/dr_p
    coefficients = dict(zip(kin.PATTERNS[:3], (e / 2.0 for e in k.edges), strict=True))
    coefficients.update(zip(kin.PATTERNS[3:6], (h / 6.0 for h in k.shear_modes), strict=True))
    coefficients[(1, 1, 1)] = k.twist_mode / 24.0
    walsh = kin.corners_from_modes(coefficients)  # dI1/dr_p in the Walsh basis
    for p in kin.CORNERS:
        np.testing.assert_allclose(spring[p], -walsh[p], atol=1e-13)
    volume = kin.assemble_corners(frc.corner_forces(x, k.cofactors, zeros, ones))  # dV/dr
    grad = jax.grad(lambda y: jnp.sum(kin.volume(y)))(x)
    np.testing.assert_allclose(volume, grad, atol=1e-13)


@pytest.mark.slow
def test_patch_test_affine_map_gives_zero_interior_forces(shapes_world):
    a = np.array([[1.3, 0.1, 0.0], [0.05, 1.2, 0.15], [0.0, -0.1, 1.25]])
    xs = tuple(
        jnp.asarray(np.einsum("ij,j...->i...", a, np.asarray(g.reference_positions)) + 0.7)
        for g in shapes_world.gels
    )
    for f in _forces(shapes_world, xs)[:2]:
        f = np.asarray(f)
        scale = np.max(np.abs(f))
        assert scale > 1e-5  # surface nodes do feel the stress
        assert np.max(np.abs(f[:, 1:3, 1:3, 1:3])) < 1e-13 * max(scale, 1.0)


@pytest.mark.slow
def test_rigid_rotation_rotates_forces(shapes_world):
    xs = tuple(_distorted(g, 1.4, 0.1) for g in shapes_world.gels)
    q, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    rotation = q * np.sign(np.linalg.det(q))
    shift = jnp.array([1.0, -2.0, 0.5])[:, None, None, None]
    rotated = tuple(jnp.einsum("ij,j...->i...", rotation, x) + shift for x in xs)
    for f, f_rot in zip(_forces(shapes_world, xs), _forces(shapes_world, rotated), strict=True):
        f = np.asarray(f)
        np.testing.assert_allclose(
            np.asarray(f_rot),
            np.einsum("ij,j...->i...", rotation, f),
            atol=1e-13 * np.max(np.abs(f)),
        )


def test_free_gel_forces_have_no_net_force_or_torque(shapes_world):
    xs = tuple(_distorted(g, 1.6, 0.12) for g in shapes_world.gels)
    for x, f in zip(xs, _forces(shapes_world, xs), strict=True):
        f = np.asarray(f)
        scale = np.max(np.abs(f))
        np.testing.assert_allclose(f.sum(axis=(1, 2, 3)), 0.0, atol=1e-13 * scale)
        torque = np.cross(np.asarray(x), f, axis=0).sum(axis=(1, 2, 3))
        np.testing.assert_allclose(torque, 0.0, atol=1e-12 * scale)


@pytest.mark.slow
def test_autodiff_forces_equal_finite_differences_of_energy(mixed_world):
    gel = mixed_world.gels[0]
    x = np.asarray(_distorted(gel, 1.15, 0.06))
    p_u = jnp.asarray(np.where(np.asarray(gel.fields.l) > 0, 0.3, 0.0))
    _, gradient = _energy_and_gradient(mixed_world, jnp.asarray(x), p_u)
    f = -np.asarray(gradient)
    h = 1e-5
    indices = [(0, 0, 0, 0), (1, 1, 1, 1), (2, 3, 2, 1), (0, 5, 1, 2), (2, 6, 0, 1), (1, 4, 2, 1)]
    for index in indices:
        plus, minus = x.copy(), x.copy()
        plus[index] += h
        minus[index] -= h
        e_plus = float(_energy_and_gradient(mixed_world, jnp.asarray(plus), p_u)[0])
        e_minus = float(_energy_and_gradient(mixed_world, jnp.asarray(minus), p_u)[0])
        assert f[index] == pytest.approx(-(e_plus - e_minus) / (2 * h), rel=1e-6, abs=1e-10)


@pytest.mark.parametrize("which", ["mixed_world", "literal_world"])
@pytest.mark.slow
def test_analytic_forces_equal_autodiff(which, request):
    world = request.getfixturevalue(which)
    xs = (_distorted(world.gels[0], 1.6, 0.1),)
    analytic = np.asarray(_forces(world, xs)[0])
    reference = np.asarray(_forces_autodiff(world, xs)[0])
    assert np.max(np.abs(reference)) > 1e-4
    np.testing.assert_allclose(analytic, reference, atol=1e-12 * np.max(np.abs(reference)))


def _stiffness_and_zeta0(model, fields, i1, p_u):
    lam = kin.mean_stretch(i1)
    return (
        frc.strand_stiffness(i1, fields, p_u, model),
        jax.grad(lambda i: jnp.sum(frc.strand_energy_density(i, fields, p_u, model)))(i1),
        frc.reference_zeta(lam, fields, p_u, model),
    )


_stiffness_jit = jax.jit(_stiffness_and_zeta0, static_argnums=0)


@pytest.mark.parametrize(
    "materials",
    [[(FJC, 0.0), (LOOPS, 0.3), (LOOPS_PLAIN, 0.7), (NEO, 0.0)], [(LOOPS_LITERAL, 0.3)]],
)
@pytest.mark.slow
def test_strand_stiffness_matches_effective_zeta(materials):
    """dW_s/dI1 = (c0/2) zeta_eff and the ln J factor = zeta0_eff (report eq. 11, §6.9),
    against the independent stress module; closed form = autodiff of the energy."""
    lam = np.array([1.0, 1.3, 1.7, 1.95])
    regions = np.repeat(np.arange(len(materials))[:, None, None], lam.size, axis=1)
    gel = lattice.from_voxels(
        np.ones(regions.shape, bool), regions, {k: m for k, (m, _) in enumerate(materials)}
    )
    model = frc.elastic_model(_world(gel))
    p_u = np.repeat(np.array([p for _, p in materials])[:, None, None], lam.size, axis=1)
    i1 = jnp.asarray(np.broadcast_to(3 * lam[None, :, None] ** 2, regions.shape))
    stiffness, derivative, zeta0 = _stiffness_jit(model, gel.fields, i1, jnp.asarray(p_u))
    np.testing.assert_allclose(stiffness, derivative, rtol=1e-11)
    for k, (material, p) in enumerate(materials):
        zeta_eff, zeta0_eff = stress.effective_zeta(
            lam, material, p if material.has_loops else None
        )
        np.testing.assert_allclose(stiffness[k, :, 0], 0.5 * material.c0 * zeta_eff, rtol=1e-11)
        np.testing.assert_allclose(zeta0[k, :, 0], zeta0_eff, rtol=1e-13)


@pytest.mark.slow
def test_shared_end_to_end_unfolded_strand_is_softer():
    """Variant B: an unfolded strand's dW/dI1 is (c0/2)[n/(n+l)] zeta(lam sqrt(n)/(n+l))."""
    gel = lattice.box((1, 1, 1), LOOPS)
    model = frc.elastic_model(_world(gel))
    lam, n, l = 1.5, 4.0, 4.0
    i1 = jnp.full((1, 1, 1), 3 * lam**2)
    stiffness = frc.strand_stiffness(i1, gel.fields, jnp.ones((1, 1, 1)), model)
    x = lam * math.sqrt(n) / (n + l)
    expected = 0.5 * LOOPS.c0 * (n / (n + l)) * float(stress.zeta(x))
    assert float(stiffness[0, 0, 0]) == pytest.approx(expected, rel=1e-12)


@pytest.mark.slow
def test_forces_vanish_at_free_swelling_root(shapes_world):
    """Affine dilation to the Flory-Rehner root (docs/model.md §9.1: 1.24965 at 15 °C) is a rest state."""
    refs = [jnp.asarray(g.reference_positions) for g in shapes_world.gels]

    def max_force(lam):
        return float(jnp.max(jnp.abs(_forces(shapes_world, tuple(lam * r for r in refs), 15.0)[0])))

    assert max_force(1.24965) < 1e-5 * max_force(1.0)
    assert max_force(1.2) > 1e-2 * max_force(1.0)


@pytest.mark.slow
def test_inactive_nodes_do_not_leak_nan(mixed_world):
    gel = mixed_world.gels[0]
    active = np.asarray(gel.node_mask)
    assert not active.all()
    x = np.array(_distorted(gel, 1.5, 0.05))
    x[:, ~active] = np.nan
    x[:, 5, 1, 1] = [3.0, 1.4, 1.2]  # pull an active node deep into the inactive element (4,1,1)
    for force in (_forces, _forces_autodiff):
        f = np.asarray(force(mixed_world, (jnp.asarray(x),))[0])
        assert np.all(np.isfinite(f))
        assert np.all(f[:, ~active] == 0.0)
        assert np.max(np.abs(f)) > 0.0
