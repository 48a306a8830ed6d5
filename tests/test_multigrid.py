"""Multigrid preconditioner of the implicit step: exact element Hessians, exact Galerkin coarse
operators, transfer operators, size-independent convergence, Dirichlet rows, implicit runs."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import engine, implicit, lattice, multigrid
from gelbots import forces as frc
from gelbots import kinematics as kin
from gelbots.equilibrium import free_swelling_stretch
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to_rest

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FJC = GelMaterial(phi0=0.1, c0=1e-3, n=4.0)


def _perturbed(shape, material, stretch=1.1, noise=0.05, seed=0):
    world = lattice.make_world(lattice.box(shape, material), temperature=15.0)
    gel = world.gels[0]
    rng = np.random.default_rng(seed)
    x = np.asarray(gel.reference_positions) * stretch
    x = jnp.asarray(x + noise * rng.standard_normal(x.shape))
    zeros = jnp.zeros(gel.element_mask.shape)
    return world, gel, x, zeros, {"temperature": jnp.full(gel.element_mask.shape, 15.0)}


def _hierarchy(world, gel, x, p_u, environment, dt, fixed=None):
    """A float64 hierarchy (the engine builds it in float32)."""
    model = frc.elastic_model(world)
    coefficients = _coefficients(x, gel, p_u, environment, model)
    volume = kin.element_kinematics(x).volume
    sums = kin.assemble_uniform(jnp.stack([volume, gel.fields.phi0 / volume]))
    drag = frc.node_drag(gel, sums[0], sums[1]) / dt
    fixed = np.zeros(x.shape, bool) if fixed is None else fixed
    free = jnp.asarray(~fixed & np.asarray(gel.node_mask)[None], jnp.float64)
    return _build(x, coefficients, drag, free, gel.node_element_count)


_coefficients = jax.jit(multigrid.element_coefficients, static_argnums=4)
_build = jax.jit(multigrid.build)
_v_cycle = jax.jit(multigrid.v_cycle)
_fine_operator = jax.jit(multigrid.fine_operator)
_element_matvec = jax.jit(multigrid._element_matvec)


@pytest.mark.slow
def test_element_hessian_equals_the_force_jacobian_without_the_prestress_term():
    world, gel, x, p_u, environment = _perturbed((3, 4, 5), FJC)
    model = frc.elastic_model(world)
    w = jnp.asarray(np.random.default_rng(1).standard_normal(x.shape))
    lin = multigrid.linearise(x, multigrid.element_coefficients(x, gel, p_u, environment, model))
    _, force_change = jax.jvp(
        lambda y: -frc.gel_forces(y, gel, p_u, environment, model)[0], (x,), (w,)
    )
    # The prestress term eta' d2V w, eta' = -P_eff held fixed, from autodiff of the volume.
    response = frc.element_response(kin.element_kinematics(x), gel, p_u, environment, model)

    def prestress_energy(y):
        return jnp.sum(-response.pressure * kin.element_kinematics(y).volume)

    _, prestress = jax.jvp(jax.grad(prestress_energy), (x,), (w,))
    expected = force_change - prestress
    got = multigrid.apply_hessian(lin, w)
    assert float(jnp.max(jnp.abs(got - expected))) <= 1e-12 * float(jnp.max(jnp.abs(expected)))


@pytest.mark.parametrize("shape", [(5, 7, 3), (1, 3, 2)])
@pytest.mark.slow
def test_coarse_operators_are_exactly_galerkin(shape):
    world, gel, x, p_u, environment = _perturbed(shape, NEO)
    h = _hierarchy(world, gel, x, p_u, environment, dt=10.0)
    rng = np.random.default_rng(2)
    fine_nodes = x.shape[1:]
    operators = [lambda w: _fine_operator(h, w)]
    operators += [lambda w, m=m: _element_matvec(m, w) for m in h.coarse]
    for level, axes in enumerate(h.axes):
        coarse_nodes = h.smoothers[level + 1].free.shape[1:]
        wc = jnp.asarray(rng.standard_normal((3, *coarse_nodes)))
        fine = multigrid.prolong(wc, axes, fine_nodes)
        galerkin = multigrid.restrict(operators[level](fine), axes, coarse_nodes)
        assembled = operators[level + 1](wc)
        scale = float(jnp.max(jnp.abs(assembled)))
        assert float(jnp.max(jnp.abs(galerkin - assembled))) <= 1e-12 * scale
        fine_nodes = coarse_nodes


@pytest.mark.slow
def test_prolongation_interpolates_linear_fields_and_restriction_is_its_transpose():
    axes, fine_nodes, coarse_nodes = (True, False, True), (6, 3, 5), (4, 3, 3)
    grid = np.indices(coarse_nodes).astype(float)
    coarse_linear = 2.0 * grid[0] - grid[1] + 0.5 * grid[2]
    fine = np.asarray(multigrid.prolong(jnp.asarray(coarse_linear), axes, fine_nodes))
    fine_grid = np.indices(fine_nodes).astype(float)
    np.testing.assert_allclose(fine, fine_grid[0] - fine_grid[1] + 0.25 * fine_grid[2])
    rng = np.random.default_rng(3)
    u, v = rng.standard_normal(coarse_nodes), rng.standard_normal(fine_nodes)
    pu = multigrid.prolong(jnp.asarray(u), axes, fine_nodes)
    rv = multigrid.restrict(jnp.asarray(v), axes, coarse_nodes)
    assert float(jnp.vdot(pu, v)) == pytest.approx(float(jnp.vdot(u, rv)), rel=1e-13)
    weights = multigrid.child_weights((True, True, False))
    np.testing.assert_allclose(weights.sum(axis=-1), 1.0)  # partition of unity


def _pcg_iterations(h, b, tol):
    """Conjugate gradients on A z = b preconditioned by one V-cycle; iterations to tol."""
    x, r = jnp.zeros_like(b), b
    z = _v_cycle(h, r)
    p, rz = z, jnp.vdot(r, z)
    for k in range(1, 60):
        ap = _fine_operator(h, p)
        alpha = rz / jnp.vdot(p, ap)
        x, r = x + alpha * p, r - alpha * ap
        if float(jnp.linalg.norm(r)) <= tol * float(jnp.linalg.norm(b)):
            return k
        z = _v_cycle(h, r)
        rz_new = jnp.vdot(r, z)
        p, rz = z + (rz_new / rz) * p, rz_new
    return 60


@pytest.mark.slow
def test_preconditioned_iterations_do_not_grow_with_the_gel_size():
    """The swelling state of the time-to-equilibrium benchmark (collapsed at 30 °C, now 15 °C)."""
    hot = free_swelling_stretch(NEO, 30.0)
    counts = {}
    for size in (4, 8, 16):
        world, gel, x, p_u, environment = _perturbed((size,) * 3, NEO, stretch=hot, noise=0.0)
        for dt in (10.0, 1e4):
            h = _hierarchy(world, gel, x, p_u, environment, dt)
            b = jnp.asarray(np.random.default_rng(4).standard_normal(x.shape))
            counts[size, dt] = _pcg_iterations(h, b, 1e-6)
    for dt in (10.0, 1e4):
        assert counts[16, dt] <= counts[4, dt] + 2, counts
        assert counts[16, dt] <= 16, counts


@pytest.mark.slow
def test_dirichlet_components_are_returned_unchanged_and_never_corrected():
    world, gel, x, p_u, environment = _perturbed((4, 3, 3), NEO)
    fixed = np.zeros(x.shape, bool)
    fixed[:, 0] = True  # clamped face x = 0
    fixed[2, :, :, 0] = True  # wall z = 0
    h = _hierarchy(world, gel, x, p_u, environment, dt=5.0, fixed=fixed)
    r = jnp.asarray(np.random.default_rng(5).standard_normal(x.shape))
    precondition = jax.jit(multigrid.precondition)
    out = np.asarray(precondition(h, r))
    np.testing.assert_array_equal(out[fixed], np.asarray(r)[fixed])
    assert np.all(np.isfinite(out))
    # A correction confined to the free components: zero free residual gives zero output there.
    r_fixed_only = jnp.where(jnp.asarray(fixed), r, 0.0)
    out = np.asarray(precondition(h, r_fixed_only))
    np.testing.assert_allclose(out[~fixed], 0.0, atol=1e-12)


@pytest.mark.slow
def test_one_element_gel_is_solved_exactly():
    world, gel, x, p_u, environment = _perturbed((1, 1, 1), NEO)
    h = _hierarchy(world, gel, x, p_u, environment, dt=1.0)
    assert h.coarse == ()
    b = jnp.asarray(np.random.default_rng(6).standard_normal(x.shape))
    z = _v_cycle(h, b)
    np.testing.assert_allclose(_fine_operator(h, z), b, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("preconditioner", ["multigrid", "block-jacobi"])
@pytest.mark.slow
def test_implicit_swelling_reaches_the_root_with_either_preconditioner(preconditioner):
    hot, cold = free_swelling_stretch(NEO, 30.0), free_swelling_stretch(NEO, 15.0)
    world = lattice.make_world(lattice.box((4, 4, 2), NEO), temperature=15.0)
    numerics = engine.Numerics(
        dt=0.5,
        dt_max=1e5,
        chunk_steps=16,
        integrator="implicit",
        implicit=implicit.ImplicitOptions(error_tol=0.1, preconditioner=preconditioner),
    )
    positions = [np.asarray(world.gels[0].reference_positions) * hot]
    state = engine.init_state(world, numerics, positions=positions)
    state, at_rest = advance_to_rest(world, state, 1e-10, 1e7, numerics)
    assert at_rest
    stretch = np.cbrt(engine.observe(world, state)["gels"][0]["volume"])
    np.testing.assert_allclose(stretch, cold, rtol=1e-6)


def test_unknown_preconditioner_is_rejected():
    with pytest.raises(GelbotsInputError, match="preconditioner"):
        implicit.ImplicitOptions(preconditioner="ilu")
