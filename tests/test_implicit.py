"""Backward-Euler Newton-Krylov integrator: equilibrium, trajectory, failures, auto rule, plates."""

import math

import numpy as np
import pytest

from gelbots import engine, implicit, integrators, lattice
from gelbots.contact import Plates, make_plate_hooks
from gelbots.equilibrium import free_swelling_stretch
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to, advance_to_rest

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
LAMBDA_30C = free_swelling_stretch(NEO, 30.0)
LAMBDA_15C = free_swelling_stretch(NEO, 15.0)


def _implicit(**options):
    dt_max = options.pop("dt_max", 1e5)
    dt = options.pop("dt", 0.5)
    dt_min = options.pop("dt_min", 1e-6)
    return engine.Numerics(
        dt=dt,
        dt_max=dt_max,
        dt_min=dt_min,
        chunk_steps=8,
        integrator="implicit",
        implicit=implicit.ImplicitOptions(**options),
    )


@pytest.fixture(scope="module")
def cube():
    """A 2x2x2 neo-Hookean cube cooled from its 30 °C equilibrium to 15 °C."""
    world = lattice.make_world(lattice.box((2, 2, 2), NEO), temperature=15.0)
    hot = [np.asarray(world.gels[0].reference_positions) * LAMBDA_30C]
    return world, hot


@pytest.mark.slow
def test_free_cube_equilibrium_equals_the_root_and_the_explicit_one(cube):
    world, hot = cube
    stretches = {}
    for name, numerics in (
        ("explicit", engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=64)),
        ("implicit", _implicit()),
    ):
        state = engine.init_state(world, numerics, positions=hot)
        state, at_rest = advance_to_rest(world, state, 1e-11, 1e6, numerics)
        assert at_rest, name
        stretches[name] = np.cbrt(engine.observe(world, state)["gels"][0]["volume"])
        if name == "implicit":
            assert int(state.steps) < 100  # large steps near equilibrium
    np.testing.assert_allclose(stretches["implicit"], LAMBDA_15C, rtol=1e-6)
    np.testing.assert_allclose(stretches["implicit"], stretches["explicit"], rtol=1e-6)


@pytest.mark.slow
def test_end_state_mode_jumps_to_the_equilibrium_in_one_step(cube):
    # error_tol = inf: no error control; a step far beyond the relaxation time (a few tau0
    # for this cube) damps every mode by about tau/dt, and Newton solves v(r) = 0
    world, hot = cube
    numerics = _implicit(error_tol=math.inf, dt=1e6, dt_max=1e9)
    state = engine.init_state(world, numerics, positions=hot)
    state = integrators.run_chunk(world, state, 1e6, numerics)
    assert int(state.rejections) == 0 and int(state.steps) == 1
    assert float(state.t) == 1e6 and float(state.dt) == 5e6  # grown by growth_limit
    stretch = np.cbrt(engine.observe(world, state)["gels"][0]["volume"])
    np.testing.assert_allclose(stretch, LAMBDA_15C, rtol=1e-6)


@pytest.mark.slow
def test_trajectory_agrees_with_the_explicit_integrator(cube):
    world, hot = cube
    times = [2.0, 5.0, 10.0, 20.0, 40.0]

    def trajectory(numerics):
        records = []
        state = engine.init_state(world, numerics, positions=hot)
        advance_to(
            world,
            state,
            times[-1],
            numerics,
            sinks=[lambda t, s, obs: records.append(obs["gels"][0]["mean_stretch"])],
            observe_every=1.0,
        )
        return np.array(records)[[int(t) - 1 for t in times]]

    explicit = trajectory(engine.Numerics(dt=0.01, dt_max=0.01, chunk_steps=1024))
    backward = trajectory(_implicit(error_tol=1e-5, dt_max=1.0))
    assert np.all(np.diff(explicit) > 0) and explicit[0] - LAMBDA_30C > 0.1  # swelling
    # both first order: the explicit error at dt = 0.01 is ~1e-4, the implicit one ~4e-4
    np.testing.assert_allclose(backward, explicit, rtol=1e-3)


@pytest.mark.slow
def test_newton_failure_cuts_the_step_and_retries(cube):
    world, hot = cube
    numerics = _implicit(
        dt=1e3, max_iterations=1, linear_tol=1e-12, forcing_max=1e-12, newton_tol=1e-9
    )
    state = engine.init_state(world, numerics, positions=hot)
    state = integrators.run_chunk(world, state, 1e4, numerics)
    assert int(state.status) == 0
    assert int(state.rejections) >= 1
    assert int(state.steps) >= 1
    assert int(state.fail_reason) == engine.NO_CONVERGENCE
    assert 0.0 < float(state.t) < 1e3


def test_repeated_newton_failure_raises_step_failure_with_the_last_good_state(cube):
    world, hot = cube
    numerics = _implicit(dt=1e3, dt_min=50.0, max_iterations=1, newton_tol=0.0)
    state = engine.init_state(world, numerics, positions=hot)
    with pytest.raises(engine.StepFailure, match="did not converge") as failure:
        advance_to(world, state, 1e4, numerics)
    good = failure.value.state
    assert float(good.t) == 0.0
    np.testing.assert_array_equal(np.asarray(good.positions[0]), hot[0])


def test_auto_rule():
    numerics = engine.Numerics(dt=0.5, dt_max=1e3, safety=1.0)
    assert implicit.choose_integrator(numerics, 2.0, 1e3) == "implicit"  # 1e3 > 100 x 2
    assert implicit.choose_integrator(numerics, 2.0, 30.0) == "explicit"  # 30 < 200
    assert implicit.choose_integrator(numerics, 100.0, 1e4) == "explicit"  # 1e3 < 1e4
    capped = engine.Numerics(dt=0.5, dt_max=4.0)
    assert implicit.choose_integrator(capped, 1.0, 1e6) == "explicit"  # dt_max = 4 < 100 x 1
    uncapped = engine.Numerics(dt=0.5, dt_max=1e3, safety=None)
    assert implicit.choose_integrator(uncapped, 1e-3, 1e6) == "explicit"  # explicit: dt_max


def test_auto_runs_the_integrator_the_rule_picks(cube):
    world, hot = cube
    results = {}
    for name in ("auto", "implicit", "explicit"):
        numerics = engine.Numerics(dt=0.5, dt_max=1e3, chunk_steps=8, integrator=name)
        state = engine.init_state(world, numerics, positions=hot)
        results[name] = advance_to(world, state, 500.0, numerics)
    assert int(results["auto"].steps) == int(results["implicit"].steps)
    assert int(results["auto"].steps) != int(results["explicit"].steps)
    np.testing.assert_array_equal(
        np.asarray(results["auto"].positions[0]), np.asarray(results["implicit"].positions[0])
    )


@pytest.mark.slow
def test_block_between_plates_stays_between_them_and_presses_on_them():
    height, gap = 3, 3.3  # free height at 15 °C: 3 x 1.25 = 3.75 > gap
    plates = Plates(bottom_z=0.0, top_z=gap, friction=1e3)
    velocity, project = make_plate_hooks(plates)
    gel = lattice.box((2, 2, height), NEO)
    world = lattice.make_world(gel, temperature=15.0, node_velocity=velocity, project=project)
    hot = [np.asarray(gel.reference_positions) * LAMBDA_30C]
    numerics = _implicit(error_tol=1e-3, dt_max=50.0)
    state = engine.init_state(world, numerics, positions=hot)
    state = advance_to(world, state, 400.0, numerics)
    z = np.asarray(state.positions[0])[2]
    assert z.min() >= -1e-12 and z.max() <= gap + 1e-12
    contact = engine.observe(world, state)["aux"]
    assert float(np.max(contact["normal_force"][0])) > 0.0
    assert np.any(contact["on_top"][0]) and np.any(contact["on_bottom"][0])


def test_options_are_validated():
    with pytest.raises(GelbotsInputError, match="error_tol"):
        implicit.ImplicitOptions(error_tol=0.0)
    with pytest.raises(GelbotsInputError, match="error_tol"):
        implicit.ImplicitOptions(error_tol=math.nan)
    with pytest.raises(GelbotsInputError, match="integrator"):
        engine.Numerics(integrator="rk4")
    with pytest.raises(GelbotsInputError, match="ImplicitOptions"):
        implicit.options_of(engine.Numerics(implicit={"error_tol": 1.0}))


def test_forcing_term_follows_eisenstat_walker_within_its_bounds():
    options = implicit.traced_options(
        implicit.ImplicitOptions(linear_tol=1e-4, forcing_max=0.1, newton_tol=1e-8)
    )

    def forcing(eta_previous, ratio, norm):
        return float(implicit._forcing(eta_previous, ratio, norm, options))

    assert forcing(0.1, 0.1, 1.0) == pytest.approx(0.9 * 0.1**2)  # 0.9 (|G_k|/|G_k-1|)^2
    assert forcing(0.1, 0.9, 1.0) == pytest.approx(0.1)  # capped at forcing_max
    assert forcing(1e-3, 1e-4, 1.0) == pytest.approx(1e-4)  # never below linear_tol
    # no tighter than needed to reach newton_tol / 2 from |G| = 1e-6
    assert forcing(1e-3, 1e-3, 1e-6) == pytest.approx(0.5 * 1e-8 / 1e-6)
    # safeguard: a large previous term keeps 0.9 eta^2 even after a big drop of |G|
    strict = implicit.traced_options(implicit.ImplicitOptions(linear_tol=1e-4, forcing_max=0.9))
    assert float(implicit._forcing(0.8, 1e-3, 1.0, strict)) == pytest.approx(0.9 * 0.8**2)
