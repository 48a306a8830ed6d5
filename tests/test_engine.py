"""Relaxational dynamics: free swelling, boundary conditions, guards, schedules, restarts, hooks."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import engine, lattice
from gelbots.equilibrium import free_swelling_roots
from gelbots.errors import GelbotsInputError, SimulationError
from gelbots.physics import stress
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to, advance_to_rest
from gelbots.stimuli import schedule

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FJC = GelMaterial(phi0=0.1, c0=1e-3, n=4.0)
LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4)
NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=512)
# docs/model.md §9.1 / §3: free swelling at 15 °C relative to the as-prepared state
LAMBDA_NEO_15C = 1.24965
LAMBDA_FJC4_15C = 1.1824


def _root(material, temperature):
    (root,) = [r for r in free_swelling_roots(material, temperature) if r.stable]
    return root.lam


@pytest.fixture(scope="module")
def cubes():
    """Neo-Hookean free cubes of 1, 2 and 3 elements per side at 15 °C (one world)."""
    gels = [lattice.box((s, s, s), NEO, name=f"cube{s}") for s in (1, 2, 3)]
    return lattice.make_world(gels, temperature=15.0)


def _mass(observables, world):
    return [
        float(np.sum(g["phi"] * g["volume"])) / (gel.n_elements * float(gel.fields.phi0[0, 0, 0]))
        for g, gel in zip(observables["gels"], world.gels, strict=True)
    ]


@pytest.mark.slow
def test_free_cubes_relax_to_flory_rehner_root_with_decreasing_energy(cubes):
    records = []
    state = engine.init_state(cubes, NUMERICS)
    state = advance_to(
        cubes,
        state,
        150.0,
        NUMERICS,
        sinks=[lambda t, s, obs: records.append(obs)],
        observe_every=5.0,
        observe_initial=True,
    )
    state, at_rest = advance_to_rest(cubes, state, 1e-10, 3000.0, NUMERICS)
    assert at_rest
    final = engine.observe(cubes, state)
    root = _root(NEO, 15.0)
    for g in final["gels"]:
        lam = np.cbrt(g["volume"])
        assert np.all(np.abs(lam / LAMBDA_NEO_15C - 1) < 1e-5)
        assert np.all(np.abs(lam / root - 1) < 1e-9)
        assert abs(g["mean_stretch"] / root - 1) < 1e-9
        np.testing.assert_allclose(g["lam_bar"], root, rtol=1e-9)  # homogeneous: I1 = 3 lam^2
    energies = np.array([r["energy"] for r in records] + [final["energy"]])
    assert np.all(np.diff(energies) <= 1e-12 * np.abs(energies[:-1]))
    assert energies[0] - energies[-1] > 1e-3
    for r in [*records, final]:
        np.testing.assert_allclose(_mass(r, cubes), 1.0, rtol=1e-13)
    assert [r["t"] for r in records[:3]] == [0.0, 5.0, 10.0]


@pytest.mark.parametrize(
    ("material", "expected"), [(FJC, LAMBDA_FJC4_15C), (LOOPS, None)], ids=["fjc", "loops"]
)
@pytest.mark.slow
def test_fjc_and_loop_cubes_relax_to_equilibrium(material, expected):
    world = lattice.make_world(lattice.box((2, 2, 2), material), temperature=15.0)
    state = engine.init_state(world, NUMERICS)
    state, at_rest = advance_to_rest(world, state, 1e-10, 3000.0, NUMERICS)
    assert at_rest
    lam = np.cbrt(engine.observe(world, state)["gels"][0]["volume"])
    root = _root(material, 15.0)
    if expected is not None:
        assert np.all(np.abs(lam / expected - 1) < 1e-4)
    else:
        assert root > 2.0  # beyond sqrt(n): the loops have unfolded (docs/model.md §6.8: 2.34)
    assert np.all(np.abs(lam / root - 1) < 1e-9)


@pytest.mark.slow
def test_uniaxially_constrained_swelling(cubes):
    """Bottom clamped, frictionless side walls: lambda_z = 1.3995 at 15 °C (docs/model.md §9.2)."""
    world = cubes
    for g in range(3):
        world = world.clamp(g, "z-")
        for face in ("x-", "x+", "y-", "y+"):
            world = world.frictionless_wall(g, face)
    state = engine.init_state(world, NUMERICS)
    state, at_rest = advance_to_rest(world, state, 1e-10, 5000.0, NUMERICS)
    assert at_rest
    for gel, x in zip(world.gels, state.positions, strict=True):
        x = np.asarray(x)
        ref = np.asarray(gel.reference_positions)
        height = gel.shape[2]
        np.testing.assert_array_equal(x[:, :, :, 0], ref[:, :, :, 0])  # clamped bottom
        np.testing.assert_array_equal(x[0, 0], ref[0, 0])  # walls: x- face keeps x
        np.testing.assert_array_equal(x[1, :, -1], ref[1, :, -1])  # y+ face keeps y
        np.testing.assert_allclose(x[2, :, :, -1] / height, 1.3995, rtol=1e-4)


@pytest.mark.slow
def test_split_run_is_bit_identical(cubes):
    numerics = dataclasses.replace(NUMERICS, grow_after=3, growth=1.5, chunk_steps=7)
    start = engine.init_state(cubes, numerics)
    whole = advance_to(cubes, start, 40.0, numerics, observe_every=10.0)
    half = advance_to(cubes, start, 20.0, numerics, observe_every=10.0)
    rest = advance_to(cubes, half, 40.0, numerics, observe_every=10.0)
    assert int(whole.steps) > 20
    for a, b in zip(jax.tree_util.tree_leaves(whole), jax.tree_util.tree_leaves(rest), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.fixture(scope="module")
def bar():
    return lattice.make_world(lattice.box((3, 1, 1), NEO), temperature=15.0)


@pytest.mark.slow
def test_inverting_step_raises_with_element_and_last_good_state(bar):
    numerics = engine.Numerics(dt=5.0, dt_min=4.0, dt_max=5.0, safety=None)
    x = np.array(bar.gels[0].reference_positions)
    x[0, 2] = 1.3  # squeeze element (1, 0, 0) to phi = 1/3: it pushes its neighbours away
    state = engine.init_state(bar, numerics, positions=[x])
    with pytest.raises(SimulationError) as info:
        advance_to(bar, state, 100.0, numerics)
    error = info.value
    assert isinstance(error, engine.StepFailure)
    assert "gel 'gel'" in str(error) and "inverted element" in str(error)
    assert error.element == (0, 0, 0) and str(error.element) in str(error)
    good = error.state
    assert 0.0 < float(good.t) < 100.0 and int(good.status) == 0
    volumes = engine.observe(bar, good)["gels"][0]["volume"]
    assert np.all(volumes > 0)
    np.testing.assert_allclose(
        error.position, np.asarray(good.positions[0])[:, 0:2, 0:2, 0:2].mean(axis=(1, 2, 3))
    )
    again = advance_to(bar, state, float(good.t), numerics)
    np.testing.assert_array_equal(np.asarray(again.positions[0]), np.asarray(good.positions[0]))


@pytest.mark.slow
def test_adaptive_dt_halves_on_instability_and_recovers(bar):
    """dt = 64 is far beyond the forward Euler limit (docs/model.md §4.6: unstable at 8)."""
    unstable = engine.Numerics(dt=64.0, dt_max=64.0, safety=None, grow_after=5)
    state = engine.init_state(bar, unstable)
    state = advance_to(bar, state, 400.0, unstable)
    assert int(state.rejections) >= 3
    assert float(state.dt) <= 8.0
    assert np.all(engine.observe(bar, state)["gels"][0]["volume"] > 0)
    bounded = dataclasses.replace(unstable, dt=1.0, dt_max=2.0)
    state, at_rest = advance_to_rest(bar, state, 1e-10, 3000.0, bounded)
    assert at_rest
    assert float(state.dt) == 2.0  # grown back up to dt_max
    lam = np.cbrt(engine.observe(bar, state)["gels"][0]["volume"])
    np.testing.assert_allclose(lam, _root(NEO, 15.0), rtol=1e-9)


@pytest.mark.slow
def test_invalid_initial_configuration_is_rejected(bar):
    x = np.array(bar.gels[0].reference_positions)
    x[0, 2] = 0.5  # element (1, 0, 0) turned inside out
    with pytest.raises(engine.StepFailure, match=r"element \(1, 0, 0\).*inverted"):
        engine.init_state(bar, positions=[x])


@pytest.mark.slow
def test_schedule_step_change_and_regions_inside_the_run():
    gel = lattice.blocks(
        [
            lattice.Block((1, 1, 1), (0, 0, 0), NEO, "L"),
            lattice.Block((1, 1, 1), (1, 0, 0), NEO, "R"),
        ]
    )
    protocol = schedule.piecewise([0.0, 4.0], {"R": [20.0, 20.0], "L": [30.0, 15.0]})
    world = lattice.make_world(gel, temperature=protocol)
    seen = []
    state = engine.init_state(world, NUMERICS)
    advance_to(
        world,
        state,
        8.0,
        NUMERICS,
        sinks=[lambda t, s, obs: seen.append((t, obs["gels"][0]["temperature"][:, 0, 0]))],
        observe_every=1.0,
        observe_initial=True,
    )
    times = [t for t, _ in seen]
    assert times == [float(k) for k in range(9)]
    for t, temperatures in seen:
        np.testing.assert_array_equal(temperatures, [30.0 if t < 4.0 else 15.0, 20.0])


@pytest.mark.slow
def test_kinetic_unfolding_lags_and_reaches_the_steady_equilibrium():
    """Slow bonds (k_r0 = 1e-5/tau0, kappa = 1e4: total rate <~ 1e-2/tau0) lag the swelling;
    the rest state is the steady-state equilibrium (report eqs. 1 and 6)."""
    world = lattice.make_world(lattice.box((1, 1, 1), LOOPS), temperature=15.0)
    numerics = dataclasses.replace(NUMERICS, p_u_mode="kinetic", k_r0=1e-5)
    state = engine.init_state(world, numerics)
    p_start = float(state.p_u[0][0, 0, 0])
    assert p_start == pytest.approx(0.0086, abs=5e-4)  # steady value at lam_bar = 1 (§6.7)
    early = advance_to(world, state, 5.0, numerics)
    p_early = float(early.p_u[0][0, 0, 0])
    lam_early = float(engine.observe(world, early)["gels"][0]["lam_bar"][0, 0, 0])
    # |dp/dt| <= (k_r + k_f) < k_r0 (e^(gamma beta) + kappa b^3 P_c) ~ 1e-2: at most 0.05 in 5 tau0
    assert p_start < p_early < p_start + 0.05
    assert stress.steady_unfolded_fraction(lam_early, LOOPS) > p_early + 0.3
    final, at_rest = advance_to_rest(world, early, 1e-10, 20000.0, numerics)
    assert at_rest
    assert float(final.p_u[0][0, 0, 0]) == pytest.approx(1.0, abs=1e-9)
    lam = np.cbrt(engine.observe(world, final)["gels"][0]["volume"])
    np.testing.assert_allclose(lam, _root(LOOPS, 15.0), rtol=1e-8)


@pytest.mark.slow
def test_hooks_extra_energy_projection_and_velocity():
    """A tether (extra energy) on node (0,0,0) to a point on a floor (projection + contact
    velocity hook): at rest the free gel exerts no net force, so the node sits on the point and
    the gel has its free-swelling size."""
    target = jnp.array([-0.3, 0.2, 0.1])
    floor = 0.1

    def tether(positions):
        return 0.5 * 1e-4 * jnp.sum((positions[0][:, 0, 0, 0] - target) ** 2)

    def onto_floor(positions):
        return tuple(x.at[2].set(jnp.maximum(x[2], floor)) for x in positions)

    def floor_contact(positions, forces, drag, active, t):
        velocities = []
        touching = 0
        for x, f, d in zip(positions, forces, drag, strict=True):
            v = f / d
            on_floor = x[2] <= floor
            v = v.at[2].set(jnp.where(on_floor & (v[2] < 0.0), 0.0, v[2]))
            velocities.append(v)
            touching = touching + jnp.sum(on_floor)
        return tuple(velocities), {"floor_nodes": touching}

    world = lattice.make_world(
        lattice.box((1, 1, 1), NEO),
        temperature=15.0,
        node_velocity=floor_contact,
        project=onto_floor,
        extra_energy=tether,
    )
    state = engine.init_state(world, NUMERICS)
    state, at_rest = advance_to_rest(world, state, 1e-11, 20000.0, NUMERICS)
    assert at_rest
    x = np.asarray(state.positions[0])
    np.testing.assert_allclose(x[:, 0, 0, 0], target, atol=1e-6)
    assert np.min(x[2]) == floor
    observables = engine.observe(world, state)
    assert int(observables["aux"]["floor_nodes"]) == np.count_nonzero(x[2] <= floor) >= 1
    np.testing.assert_allclose(
        np.cbrt(observables["gels"][0]["volume"]), _root(NEO, 15.0), rtol=1e-6
    )


@pytest.mark.slow
def test_numerics_and_inputs_are_validated(bar):
    with pytest.raises(GelbotsInputError, match="numerics.dt_min"):
        engine.Numerics(dt=0.1, dt_min=1.0)
    with pytest.raises(GelbotsInputError, match="p_u_mode"):
        engine.Numerics(p_u_mode="fast")
    with pytest.raises(GelbotsInputError, match=r"positions\[0\] must have shape"):
        engine.init_state(bar, positions=[np.zeros((3, 2, 2, 2))])
    state = engine.init_state(bar)
    with pytest.raises(GelbotsInputError, match="observe_every"):
        advance_to(bar, state, 1.0, observe_every=0.0)
