"""Light (SP photo-gels): chromophore kinetics, the chi coupling, Beer-Lambert attenuation
through the current geometry, and the equilibria they give (docs/light.md)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import engine, lattice
from gelbots.equilibrium import free_swelling_roots
from gelbots.errors import GelbotsInputError
from gelbots.physics import flory_huggins
from gelbots.physics import light as photo
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to, advance_to_rest
from gelbots.stimuli import profiles
from gelbots.stimuli.light import LIGHT, Light, Uniform, light_stimulus, photomask

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0, gamma_over_b=1.0, kappa=1e4)
NUMERICS = engine.Numerics(dt=0.5, dt_max=8.0, chunk_steps=512)
PARAMETERS = photo.PhotoParameters()


def _lit(world, sources, attenuate=True, parameters=PARAMETERS, direction=(0.0, 0.0, -1.0)):
    light = light_stimulus(sources, parameters, direction=direction, attenuate=attenuate)
    return world.with_stimulus(LIGHT, light)


def _stable_roots(material, temperature, chi_shift=0.0):
    return [
        r.lam for r in free_swelling_roots(material, temperature, chi_shift=chi_shift) if r.stable
    ]


# ---------------------------------------------------------------------------------------------
# kinetics (light eqs. 1, 3)


def test_exact_update_solves_the_rate_equation():
    z0, intensity, dt = 0.3, 0.7, 0.37
    k_l, k_d = 0.9, 0.1
    z = photo.advance_fraction(z0, intensity, dt, k_l, k_d)
    # one fine RK4 integration of dZ/dt = k_L I (1 - Z) - k_D Z as an independent reference
    rate = lambda v: k_l * intensity * (1 - v) - k_d * v  # noqa: E731
    v, h = z0, dt / 2000
    for _ in range(2000):
        a = rate(v)
        b = rate(v + h * a / 2)
        c = rate(v + h * b / 2)
        d = rate(v + h * c)
        v += h * (a + 2 * b + 2 * c + d) / 6
    assert abs(z - v) < 1e-13
    assert photo.steady_fraction(1.0, k_l, k_d) == pytest.approx(0.9, rel=1e-15)
    # two half steps = one full step (the update is the exact flow)
    half = photo.advance_fraction(
        photo.advance_fraction(z0, intensity, dt / 2, k_l, k_d), intensity, dt / 2, k_l, k_d
    )
    assert abs(half - z) < 1e-15


@pytest.mark.slow
def test_z_after_an_intensity_step_in_the_engine():
    """A free cube in the dark, then under uniform light I: Z(t) = Z_ss + (Z0 - Z_ss)
    exp(-(k_L I + k_D) t) to 1e-12 at every element, whatever the adaptive steps were."""
    world = lattice.make_world(lattice.box((2, 2, 2), NEO), temperature=20.0)
    intensity = 0.6
    world = _lit(world, [("lamp", Uniform(), intensity)], attenuate=False)
    state = engine.init_state(world, NUMERICS)
    assert np.all(np.asarray(state.stimulus_state[LIGHT][0]) == 0.0)
    times, zs = [], []

    def sink(t, s, obs):
        times.append(t)
        zs.append(np.asarray(obs["gels"][0]["Z"]))

    advance_to(world, state, 12.0, NUMERICS, sinks=[sink], observe_every=3.0)
    z_ss = photo.steady_fraction(intensity, PARAMETERS.k_light, PARAMETERS.k_dark)
    rate = PARAMETERS.k_light * intensity + PARAMETERS.k_dark
    for t, z in zip(times, zs, strict=True):
        np.testing.assert_allclose(z, z_ss * (1.0 - np.exp(-rate * t)), rtol=0, atol=1e-12)
    assert len(times) == 4 and zs[-1].min() > 0.5


# ---------------------------------------------------------------------------------------------
# chi coupling (light eq. 2) and steady light = a chemical shift


def test_chi_zero_adds_the_photo_term():
    environment = {"temperature": jnp.full((2,), 25.0), photo.PHOTO_CHI: jnp.array([0.0, 0.18])}
    chi = np.asarray(flory_huggins.chi_zero(environment))
    assert chi[0] == pytest.approx(float(flory_huggins.chi0(25.0)), rel=1e-15)
    assert chi[1] - chi[0] == pytest.approx(0.18, rel=1e-12)


@pytest.mark.parametrize("material", [NEO, LOOPS], ids=["plain", "loops"])
@pytest.mark.slow
def test_uniform_steady_light_is_a_chemical_shift(material):
    """A free 3D cube under uniform steady light (attenuation off) relaxes to the 0-D root
    with chi0 + chi_SP Z_ss, to 1e-6 relative, with and without loops."""
    temperature, intensity = 15.0, 0.05
    world = lattice.make_world(lattice.box((2, 2, 2), material), temperature=temperature)
    world = _lit(world, [("lamp", Uniform(), intensity)], attenuate=False)
    state = engine.init_state(world, NUMERICS)
    state, at_rest = advance_to_rest(world, state, 1e-10, 4000.0, NUMERICS)
    assert at_rest
    lam = np.cbrt(engine.observe(world, state)["gels"][0]["volume"])
    shift = PARAMETERS.steady_chi_shift(intensity)
    (lit,) = _stable_roots(material, temperature, shift)
    dark = max(_stable_roots(material, temperature))
    assert abs(lit / dark - 1) > 1e-2  # the light changes the size
    np.testing.assert_allclose(lam, lit, rtol=1e-6)


def test_full_light_at_room_temperature_switches_swollen_to_collapsed():
    """The defaults: at 20 °C the dark gel is swollen and full light collapses it (the lit
    root is below the 30 °C root of the temperature bot's hot state)."""
    material = GelMaterial()
    dark = max(_stable_roots(material, 20.0))
    lit = min(_stable_roots(material, 20.0, PARAMETERS.steady_chi_shift(1.0)))
    hot = min(_stable_roots(material, 30.0))
    cold = max(_stable_roots(material, 15.0))
    assert lit < hot < dark < cold
    # the shift in temperature: chi_SP Z_ss / |dchi0/dT| at 303 K (MODEL calibration rule)
    slope = abs(float(flory_huggins.chi0(30.5) - flory_huggins.chi0(29.5)))
    assert PARAMETERS.steady_chi_shift(1.0) / slope == pytest.approx(17.5, abs=1.0)


# ---------------------------------------------------------------------------------------------
# Beer-Lambert (light eqs. 4, 5)


def _slab_intensity(world, positions=None, t=0.0):
    """Local intensity of every element of the first gel (no compiled step needed)."""
    if positions is None:
        positions = tuple(jnp.asarray(g.reference_positions) for g in world.gels)
    positions = tuple(jnp.asarray(x) for x in positions)
    states = engine.initial_stimulus_state(world, positions)
    return np.asarray(engine.environment(world, positions, t, states)[0][LIGHT])


@pytest.mark.slow
def test_beer_lambert_on_an_undeformed_slab():
    nz = 6
    alpha = 0.3
    world = lattice.make_world(lattice.box((2, 3, nz), NEO), temperature=20.0)
    parameters = photo.PhotoParameters(absorbance=alpha)
    depth = nz - (np.arange(nz) + 0.5)  # from the top face to each element centre, Delta0
    from_above = _slab_intensity(_lit(world, [("lamp", Uniform(), 0.8)], parameters=parameters))
    np.testing.assert_allclose(
        from_above, np.broadcast_to(0.8 * np.exp(-alpha * depth), (2, 3, nz)), rtol=1e-12
    )
    from_below = _slab_intensity(
        _lit(world, [("lamp", Uniform(), 0.8)], parameters=parameters, direction=(0, 0, 2.0))
    )
    np.testing.assert_allclose(from_below, from_above[:, :, ::-1], rtol=1e-12)
    off = _slab_intensity(
        _lit(world, [("lamp", Uniform(), 0.8)], parameters=parameters, attenuate=False)
    )
    np.testing.assert_allclose(off, 0.8, rtol=0, atol=0)


@pytest.mark.parametrize(
    ("stretch", "direction"),
    [((1.0, 1.0, 1.7), (0, 0, -1)), ((1.5, 0.8, 1.3), (0, 0, -1)), ((1.2, 1.1, 0.9), (-1, 0, 0))],
)
@pytest.mark.slow
def test_attenuation_follows_the_deformed_geometry(stretch, direction):
    """Affinely deformed slab: optical depth per element = alpha (phi/phi0) x its thickness
    along the beam = alpha / (area across the beam)."""
    shape = (4, 3, 5)
    alpha = 0.2
    world = lattice.make_world(lattice.box(shape, NEO), temperature=20.0)
    reference = np.asarray(world.gels[0].reference_positions)
    positions = (reference * np.asarray(stretch)[:, None, None, None],)
    parameters = photo.PhotoParameters(absorbance=alpha)
    lit = _lit(world, [("lamp", Uniform(), 1.0)], parameters=parameters, direction=direction)
    intensity = _slab_intensity(lit, positions)
    axis = int(np.argmax(np.abs(direction)))
    volume = np.prod(stretch)
    thickness = stretch[axis]
    tau = alpha * (1.0 / volume) * thickness  # (phi/phi0) * deformed thickness of one element
    n = shape[axis]
    depth_in_elements = (n - (np.arange(n) + 0.5)) if direction[axis] < 0 else (np.arange(n) + 0.5)
    expected = np.exp(-tau * depth_in_elements)
    along = [1, 1, 1]
    along[axis] = n
    np.testing.assert_allclose(
        intensity, np.broadcast_to(expected.reshape(along), shape), rtol=1e-12
    )


@pytest.mark.slow
def test_surface_patterns_are_read_on_the_plane_seen_by_the_light():
    world = lattice.make_world(lattice.box((4, 2, 3), NEO), temperature=20.0)
    mask = photomask(np.array([[1.0, 0.0, 1.0, 0.0]]), lower=(0.0, 0.0), upper=(4.0, 2.0))
    band = profiles.band(axis="x", position=1.5, width=1.0)
    lit = _lit(world, [("mask", mask, 1.0), ("band", band, 0.5)], attenuate=False)
    intensity = _slab_intensity(lit)
    expected_x = np.array([1.0, 0.5, 1.0, 0.0])  # mask columns + the band over x in [1, 2]
    np.testing.assert_allclose(intensity, np.broadcast_to(expected_x[:, None, None], (4, 2, 3)))


@pytest.mark.slow
def test_switching_intensities_does_not_recompile():
    world = lattice.make_world(lattice.box((2, 2, 2), NEO), temperature=20.0)
    lit = _lit(world, [("a", Uniform(), 0.0), ("b", Uniform(), 0.0)], attenuate=False)
    state = engine.init_state(lit, NUMERICS)
    engine.explicit_chunk(lit, state, 1.0, NUMERICS)
    before = engine._run_chunk._cache_size()
    switched = lit.with_stimulus(LIGHT, lit.stimuli[LIGHT].with_intensities({"b": 0.7}))
    after_state = engine.explicit_chunk(switched, state, 1.0, NUMERICS)
    assert engine._run_chunk._cache_size() == before
    assert float(np.max(after_state.stimulus_state[LIGHT][0])) > 0.0
    assert isinstance(switched.stimuli[LIGHT], Light)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: photo.PhotoParameters(k_light=0.0), "light.k_light"),
        (lambda: photo.PhotoParameters(k_dark=-1.0), "light.k_dark"),
        (lambda: photo.PhotoParameters(absorbance=-0.1), "light.absorbance"),
        (lambda: light_stimulus([("a", Uniform(), -1.0)]), "must be an intensity >= 0"),
        (lambda: light_stimulus([("a", Uniform(), 1.0)], direction=(0, 0, 0)), "non-zero"),
        (lambda: light_stimulus([("a", Uniform(), 1.0), ("a", Uniform(), 1.0)]), "unique"),
        (lambda: photomask(np.ones((2, 2, 2)), (0, 0), (1, 1)), "2-D"),
        (lambda: photomask(np.ones((2, 2)), (0, 0), (0, 1)), "must exceed"),
        (
            lambda: light_stimulus([("a", Uniform(), 1.0)]).with_intensities({"b": 1.0}),
            "does not exist",
        ),
    ],
)
def test_bad_light_input_is_one_clear_error(build, message):
    with pytest.raises(GelbotsInputError, match=message):
        build()
