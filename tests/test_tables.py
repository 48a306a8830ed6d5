"""Interpolation tables of zeta and the steady p_U against the direct evaluation."""

import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import engine, kinematics, lattice, tables
from gelbots import forces as frc
from gelbots.equilibrium import free_swelling_roots
from gelbots.physics.chains import unfolded_fraction_steady
from gelbots.physics.langevin import zeta
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to_rest

LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4)


def _samples(rng, tails):
    """Uniform points in [0, 1) plus points crowding 0 and 1 (1 - x down to ``tails``)."""
    return np.concatenate(
        [
            rng.uniform(0.0, 1.0, 100_000),
            1.0 - 10.0 ** rng.uniform(np.log10(tails), -1.0, 20_000),
            10.0 ** rng.uniform(-10.0, -1.0, 20_000),
            [0.0],
        ]
    )


@pytest.mark.slow
def test_zeta_table_matches_direct_evaluation():
    x = _samples(np.random.default_rng(1), 1e-9)
    direct = np.asarray(zeta(jnp.asarray(x)))
    table = np.asarray(tables.table_zeta(jnp.asarray(x)))
    assert np.max(np.abs(table / direct - 1.0)) < 1e-12


@pytest.mark.parametrize(
    ("n", "l", "gamma_over_b", "kappa", "density_model", "closure_model"),
    [
        (4.0, 4.0, 1.0, 1e4, "saddle", "gaussian"),
        (4.0, 4.0, 3.0, 1e2, "saddle", "gaussian"),
        (10.0, 5.0, 1.0, 1e4, "saddle", "gaussian"),
        (4.0, 4.0, 1.0, 1e4, "exact", "exact"),
    ],
)
@pytest.mark.slow
def test_unfolded_fraction_table_matches_direct_evaluation(
    n, l, gamma_over_b, kappa, density_model, closure_model
):
    x = _samples(np.random.default_rng(2), 1e-12)
    segments = (int(n), int(l)) if density_model == "exact" else (n, l)
    direct = np.asarray(
        unfolded_fraction_steady(
            jnp.asarray(x * np.sqrt(n)),
            *segments,
            gamma_over_b,
            kappa,
            density_model,
            closure_model,
        )
    )
    coefficients = tables.unfolded_fraction_table(
        n, l, gamma_over_b, kappa, density_model, closure_model
    )
    table = np.asarray(tables.interpolate(coefficients, jnp.asarray(x)))
    assert np.max(np.abs(table - direct)) < 1e-11
    assert table[-1] == direct[-1]  # x = 0 is a node


@pytest.mark.slow
def test_tabulated_forces_match_direct_forces_to_round_off():
    other = LOOPS.with_(n=6.0, kappa=1e3, loop_fraction=0.7)
    gel = lattice.blocks(
        [
            lattice.Block((3, 3, 2), (0, 0, 0), LOOPS, region="a"),
            lattice.Block((3, 3, 2), (0, 0, 2), other, region="b"),
        ]
    )
    world = lattice.make_world(gel, temperature=20.0)
    rng = np.random.default_rng(3)
    x = jnp.asarray(np.asarray(gel.reference_positions) * 1.6 + rng.normal(0, 0.05, (3, 4, 4, 5)))
    environment = {"temperature": jnp.full(gel.shape, 20.0)}
    results = []
    for use_tables in (True, False):
        model = frc.elastic_model(world, use_tables=use_tables)
        lam_bar = kinematics.mean_stretch(kinematics.first_invariant(x))
        p_u = frc.steady_unfolded_fraction(lam_bar, gel.fields, model)
        forces, response = frc.gel_forces(x, gel, p_u, environment, model)
        results.append((np.asarray(p_u), np.asarray(forces), np.asarray(response.stiffness)))
    (p_t, f_t, s_t), (p_d, f_d, s_d) = results
    assert 0.0 < p_d.min() and p_d.max() < 1.0  # inside the unfolding transition
    np.testing.assert_allclose(p_t, p_d, rtol=0, atol=1e-11)
    np.testing.assert_allclose(s_t, s_d, rtol=1e-10)
    np.testing.assert_allclose(f_t, f_d, rtol=0, atol=1e-10 * np.max(np.abs(f_d)))


@pytest.mark.slow
def test_looped_cube_in_the_unfolding_transition_reaches_the_root():
    (root,) = [r for r in free_swelling_roots(LOOPS, 32.0) if r.stable]
    world = lattice.make_world(lattice.box((2, 2, 2), LOOPS), temperature=32.0)
    numerics = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=512)
    state = engine.init_state(world, numerics)
    state, at_rest = advance_to_rest(world, state, 1e-10, 3000.0, numerics)
    assert at_rest
    gel = engine.observe(world, state)["gels"][0]
    assert 0.01 < gel["p_u"].min() and gel["p_u"].max() < 0.1  # partly unfolded
    assert np.max(np.abs(np.cbrt(gel["volume"]) / root.lam - 1.0)) < 1e-6
