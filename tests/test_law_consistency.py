"""The lattice's constitutive law (gelbots.forces) equals the 0-D law (gelbots.physics.stress).

Both implement report eqs. 7-11; they are written for different callers (one element of a
lattice with its hand-written forces, and a homogeneous gel for the root finders). Here one
hexahedral element under a homogeneous diagonal stretch, at many random stretches,
temperatures and unfolded fractions, must give the principal stresses of the 0-D law, both
from its element response (sigma_i = (2/J) W_s' lam_i^2 - P_eff) and from the derivative of
its energy, and the same steady p_U.
"""

from __future__ import annotations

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

MATERIALS = {
    "neo-Hookean": GelMaterial(phi0=0.1, c0=1e-3, n=math.inf),
    "FJC n=4": GelMaterial(phi0=0.2, c0=2e-3, n=4.0),
    "loops l=4": GelMaterial(phi0=0.2, c0=1e-3, n=4.0, l=4.0),
    "loops l=8, f_L=0.6, report-literal": GelMaterial(
        phi0=0.15, c0=1e-3, n=4.0, l=8.0, loop_fraction=0.6, strand_model="report-literal"
    ),
    "loops l=2, n_plain=5, gamma 0.5": GelMaterial(
        phi0=0.2, c0=3e-3, n=4.0, l=2.0, loop_fraction=0.8, n_plain=5.0, gamma_over_b=0.5
    ),
}
SAMPLES = 40


def _states(material: GelMaterial, seed: int):
    """Random diagonal stretches (every strand population below full extension, whatever
    p_U: mean stretch < 0.92 sqrt(shortest strand)), temperatures and p_U."""
    rng = np.random.default_rng(seed)
    limit = 0.92 * math.sqrt(min(material.n, material.plain_segments))
    stretches = []
    while len(stretches) < SAMPLES:
        lam = rng.uniform(0.55, 2.4, 3)
        if np.sqrt(np.mean(lam**2)) < limit:
            stretches.append(lam)
    return np.array(stretches), rng.uniform(5.0, 40.0, SAMPLES), rng.uniform(0.0, 1.0, SAMPLES)


def _element(material: GelMaterial):
    world = lattice.make_world(lattice.box((1, 1, 1), material), temperature=20.0)
    return world.gels[0], frc.elastic_model(world)


@pytest.mark.parametrize("name", list(MATERIALS))
@pytest.mark.slow
def test_element_stress_equals_the_0d_principal_stress(name):
    material = MATERIALS[name]
    gel, model = _element(material)
    reference = jnp.asarray(gel.reference_positions)

    def lattice_law(lam, temperature, p_u):
        x = lam[:, None, None, None] * reference
        environment = {"temperature": jnp.full((1, 1, 1), temperature)}
        p = jnp.full((1, 1, 1), p_u)
        response = frc.element_response(kin.element_kinematics(x), gel, p, environment, model)
        j = jnp.prod(lam)
        from_response = 2.0 * response.stiffness[0, 0, 0] * lam**2 / j - response.pressure[0, 0, 0]

        def energy(stretch):
            return frc.gel_energy(
                stretch[:, None, None, None] * reference, gel, p, environment, model
            )

        from_energy = lam * jax.grad(energy)(lam) / j  # sigma_i = (lam_i / J) dU/dlam_i, V0 = 1
        return from_response, from_energy

    law = jax.jit(jax.vmap(lattice_law))
    stretches, temperatures, p_u = _states(material, seed=len(name))
    from_response, from_energy = (np.asarray(a) for a in law(stretches, temperatures, p_u))
    expected = stress.principal_stress(
        stretches, material, temperatures, p_u if material.has_loops else None
    )
    scale = np.max(np.abs(expected), axis=1, keepdims=True)
    np.testing.assert_allclose(from_response / scale, expected / scale, rtol=0, atol=1e-12)
    np.testing.assert_allclose(from_energy / scale, expected / scale, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name", [n for n, m in MATERIALS.items() if m.has_loops])
@pytest.mark.slow
def test_lattice_steady_unfolded_fraction_equals_the_0d_one(name):
    material = MATERIALS[name]
    gel, model = _element(material)
    stretches, _, _ = _states(material, seed=7)
    lam_bar = np.sqrt(np.mean(stretches**2, axis=1))
    lattice_p = jax.vmap(
        lambda lb: frc.steady_unfolded_fraction(jnp.full((1, 1, 1), lb), gel.fields, model)
    )(jnp.asarray(lam_bar))
    expected = stress.steady_unfolded_fraction(lam_bar, material)
    assert np.ptp(expected) > 0.05  # the samples cross the unfolding transition
    np.testing.assert_allclose(np.asarray(lattice_p).ravel(), expected, rtol=0, atol=1e-10)
