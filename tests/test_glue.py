"""Glued interfaces (gelbots.glue): the bond energy is zero at the glued start positions and
under a common translation, quadratic in a bond's stretch, action = reaction; a glued pair
pulled on one face moves as one (the swarm's [[scenario.bridges]] in tests/test_swarm.py)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import gelbots  # noqa: F401  (float64)
from gelbots import engine, glue, lattice
from gelbots.equilibrium import free_swelling_stretch
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to

MATERIAL = GelMaterial(n=float("inf"))
K = 1e-2


def touching_cubes():
    """Two 2x2x2 gels at their free-swelling stretch at 20 °C, b's x- face on a's x+ face."""
    stretch = free_swelling_stretch(MATERIAL, 20.0)
    a = lattice.box((2, 2, 2), MATERIAL, name="a")
    b = lattice.box((2, 2, 2), MATERIAL, name="b")
    xa = np.asarray(a.reference_positions) * stretch
    xb = xa.copy()
    xb[0] += 2.0 * stretch
    return (a, b), (xa, xb)


def test_bonds_join_the_facing_nodes_and_their_energy_is_zero_at_rest():
    gels, x = touching_cubes()
    bonds = glue.glue_bonds(gels, x, [(0, 1, "x+", K)])
    energy = glue.make_glue_energy(bonds)
    assert bonds.first.size == 9  # the 3 x 3 nodes of the face
    np.testing.assert_allclose(bonds.rest, 0.0, atol=1e-12)  # the faces touch
    assert float(energy(x)) == 0.0
    moved = tuple(xi + np.array([0.3, -0.2, 0.1])[:, None, None, None] for xi in x)
    assert float(energy(moved)) == pytest.approx(0.0, abs=1e-28)
    # one node of a's face (bonded once) displaced by delta: K/2 |delta|^2
    delta = np.array([0.05, 0.02, -0.01])
    pulled = (x[0].copy(), x[1])
    pulled[0][:, 2, 1, 1] += delta
    assert float(energy(pulled)) == pytest.approx(0.5 * K * delta @ delta, rel=1e-12)
    grad_a, grad_b = jax.grad(energy)(pulled)
    np.testing.assert_allclose(grad_a[:, 2, 1, 1], K * delta, rtol=1e-12)
    total = np.asarray(grad_a).reshape(3, -1).sum(1) + np.asarray(grad_b).reshape(3, -1).sum(1)
    np.testing.assert_allclose(total, 0.0, atol=1e-16)  # action = reaction
    force_on_a = glue.interface_force(bonds, pulled, 0, 1)
    np.testing.assert_allclose(force_on_a, -np.asarray(grad_a).reshape(3, -1).sum(1), rtol=1e-12)
    np.testing.assert_allclose(glue.interface_force(bonds, pulled, 1, 0), -force_on_a)


def test_faces_that_do_not_face_each_other_are_refused():
    gels, (xa, xb) = touching_cubes()
    far = xb.copy()
    far[1] += 5.0  # beside a, not in front of it
    with pytest.raises(GelbotsInputError, match="no facing nodes"):
        glue.glue_bonds(gels, (xa, far), [(0, 1, "x+", K)])
    with pytest.raises(GelbotsInputError, match="stiffness"):
        glue.glue_bonds(gels, (xa, xb), [(0, 1, "x+", 0.0)])


@pytest.mark.slow
def test_a_glued_pair_pulled_on_one_face_moves_as_one():
    """A dead load on b's x+ face, no plates: glued, a follows b with the bonds stretched by
    far less than the pair moved (b also stretches under the load), and the pair's mean drift is half that of b pulled alone
    (the same force on twice the drag: the internal forces cancel); unglued, a stays put."""
    gels, x = touching_cubes()
    world = lattice.make_world(list(gels), temperature=20.0).apply_traction(
        1, "x+", [1e-4, 0.0, 0.0]
    )
    bonds = glue.glue_bonds(gels, x, [(0, 1, "x+", K)])
    drift = {}
    for glued in (True, False):
        hooked = world.with_hooks(extra_energy=glue.make_glue_energy(bonds)) if glued else world
        state = advance_to(hooked, engine.init_state(hooked, positions=list(x)), 200.0)
        end = [np.asarray(p) for p in state.positions]
        drift[glued] = [e[0].mean() - s[0].mean() for e, s in zip(end, x, strict=True)]
        if glued:
            joined = [e.reshape(3, -1) for e in end]
            nodes = np.concatenate(joined, axis=1)
            stretch = nodes[:, bonds.second] - nodes[:, bonds.first] - bonds.rest
    (a_glued, b_glued), (a_alone, b_alone) = drift[True], drift[False]
    assert abs(a_alone) < 1e-12 and b_alone > 0.2
    assert np.abs(stretch).max() < 0.1 * a_glued
    assert 0.5 * (a_glued + b_glued) == pytest.approx(0.5 * b_alone, rel=0.02)
