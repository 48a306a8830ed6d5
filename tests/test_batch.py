"""Batched runs (jax.vmap over worlds) equal the individual runs."""

import math

import numpy as np
import pytest

from gelbots import batch, engine, implicit, lattice
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=64)


@pytest.fixture(scope="module")
def members():
    """Four 2x2x2 cubes with different stiffness and temperature, one template."""
    template = lattice.make_world(lattice.box((2, 2, 2), NEO), temperature=15.0)
    choices = [(1e-3, 15.0), (2e-3, 15.0), (1e-3, 20.0), (3e-3, 25.0)]
    worlds = [
        batch.member(template, materials=[GelMaterial(phi0=0.1, c0=c, n=math.inf)]).with_schedule(t)
        for c, t in choices
    ]
    return template, worlds


@pytest.mark.slow
def test_batch_equals_individual_runs(members):
    template, worlds = members
    assert batch.can_batch(worlds)
    result = batch.simulate_batch(template, worlds, 60.0, NUMERICS)
    assert not result.failed.any()
    stretches = []
    for i, world in enumerate(worlds):
        alone = advance_to(world, engine.init_state(world, NUMERICS), 60.0, NUMERICS)
        together = result.state(i)
        assert int(together.steps) == int(alone.steps)
        assert float(together.t) == 60.0
        np.testing.assert_allclose(
            np.asarray(together.positions[0]), np.asarray(alone.positions[0]), rtol=1e-13
        )
        expected = engine.observe(world, alone)["gels"][0]["mean_stretch"]
        got = result.observables[i]["gels"][0]["mean_stretch"]
        assert got == pytest.approx(expected, rel=1e-13)
        stretches.append(got)
    assert len(np.unique(stretches)) == len(stretches)  # the members really differ


def test_worlds_of_other_shapes_or_models_do_not_batch(members):
    template, worlds = members
    other_shape = lattice.make_world(lattice.box((2, 2, 3), NEO), temperature=15.0)
    loops = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4)
    other_model = batch.member(template, materials=[loops])
    assert not batch.can_batch([template, other_shape])
    assert not batch.can_batch([template, other_model])
    with pytest.raises(GelbotsInputError, match="cannot share a batch"):
        batch.stack_worlds([template, other_shape])
    with pytest.raises(GelbotsInputError, match="one material each"):
        batch.member(template, materials=[[NEO, NEO]])


@pytest.mark.slow
def test_implicit_batch_equals_individual_implicit_runs(members):
    template, worlds = members
    numerics = engine.Numerics(dt=0.5, dt_max=100.0, chunk_steps=16, integrator="implicit")
    result = batch.simulate_batch(template, worlds[:2], 300.0, numerics)
    newton_tol = implicit.ImplicitOptions().newton_tol
    # The second member (not the template's material) against its run alone: every run
    # alone compiles its own implicit program, which is most of this test's time.
    world = worlds[1]
    alone = advance_to(world, engine.init_state(world, numerics), 300.0, numerics)
    assert int(result.state(1).steps) == int(alone.steps)
    # The float32 multigrid V-cycle rounds differently under vmap, so the Newton solves stop
    # at slightly different points, well inside the solver tolerance.
    np.testing.assert_allclose(
        np.asarray(result.state(1).positions[0]),
        np.asarray(alone.positions[0]),
        rtol=0.0,
        atol=1e-2 * newton_tol,
    )
    # ... and the batch's members really differ
    assert not np.allclose(
        np.asarray(result.state(0).positions[0]), np.asarray(result.state(1).positions[0])
    )
