"""Stimuli as named fields: temperature profiles against their formulas, element arrays from
files, timed ramps, a stateful stimulus, and changing a stimulus without recompiling."""

from __future__ import annotations

import dataclasses
import math

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import engine, lattice
from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.run.loop import advance_to
from gelbots.run.sinks import state_from_arrays, state_to_arrays
from gelbots.stimuli import profiles
from gelbots.stimuli.base import Stimulus

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)


def _world(shape=(6, 3, 2), temperature=20.0, origin=(0.0, 0.0, 0.0)):
    return lattice.make_world(lattice.box(shape, NEO, origin=origin), temperature)


def _with_profiles(world, *items):
    return world.with_stimulus("temperature", world.temperature.with_profiles(items))


def _centres(positions):
    """Element centres from node positions by plain numpy (mean of the 8 corners)."""
    x = np.asarray(positions)
    corners = [
        x[:, a : x.shape[1] - 1 + a, b : x.shape[2] - 1 + b, c : x.shape[3] - 1 + c]
        for a in (0, 1)
        for b in (0, 1)
        for c in (0, 1)
    ]
    return np.mean(corners, axis=0)


def _temperatures(world, positions, t):
    fields = engine.environment(world, (jnp.asarray(positions),), t, {})
    return np.asarray(fields[0]["temperature"])


def _deformed(world, seed=0):
    """Reference positions stretched and shifted unevenly (a lab frame unlike the material one)."""
    rng = np.random.default_rng(seed)
    x = np.asarray(world.gels[0].reference_positions)
    scale = np.array([1.3, 0.8, 1.1])[:, None, None, None]
    return (
        x * scale + np.array([2.0, -1.0, 0.5])[:, None, None, None] + rng.normal(0, 0.05, x.shape)
    )


def test_linear_gradient_gives_its_formula_at_the_current_element_centres():
    world = _world()
    g, origin = np.array([0.4, -0.2, 1.5]), np.array([1.0, 2.0, -0.5])
    graded = _with_profiles(world, profiles.gradient(g, origin))
    x = _deformed(world)
    expected = 20.0 + np.einsum("i,i...->...", g, _centres(x) - origin[:, None, None, None])
    np.testing.assert_allclose(_temperatures(graded, x, 7.0), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("t", [0.0, 3.0, 11.5])
def test_moving_band_follows_x_minus_v_t(t):
    world = _world(shape=(12, 2, 2))
    band = profiles.band(axis="x", position=1.0, speed=0.75, width=3.0, amplitude=12.0, edge=0.5)
    heated = _with_profiles(world, band)
    x = _deformed(world, seed=1)
    cx = _centres(x)[0]
    distance = 1.5 - np.abs(cx - (1.0 + 0.75 * t))
    expected = 20.0 + 12.0 * 0.5 * (1.0 + np.tanh(2.0 * distance / 0.5))
    np.testing.assert_allclose(_temperatures(heated, x, t), expected, rtol=0, atol=1e-12)


def test_sharp_band_back_and_forth_is_a_triangle_wave():
    world = _world(shape=(10, 1, 1))
    band = profiles.band(axis="x", position=2.0, speed=1.0, width=1.0, amplitude=5.0, bounds=(2, 8))
    heated = _with_profiles(world, band)
    x = np.asarray(world.gels[0].reference_positions)
    # centre: 2 -> 8 over t in [0, 6], back to 2 at t = 12, then out again
    for t, centre in [(0.0, 2.0), (4.0, 6.0), (6.0, 8.0), (9.0, 5.0), (12.0, 2.0), (13.0, 3.0)]:
        hot = np.flatnonzero(_temperatures(heated, x, t)[:, 0, 0] > 22.0)
        centres = np.arange(10) + 0.5
        np.testing.assert_array_equal(hot, np.flatnonzero(np.abs(centres - centre) <= 0.5))


def test_spot_moves_in_the_plane():
    world = _world(shape=(8, 8, 1))
    spot = profiles.spot(centre=(2.0, 2.0), velocity=(0.5, 0.25), radius=1.6, amplitude=-4.0)
    cooled = _with_profiles(world, spot)
    x = np.asarray(world.gels[0].reference_positions)
    c = _centres(x)
    t = 4.0
    inside = np.hypot(c[0] - 4.0, c[1] - 3.0) <= 1.6
    np.testing.assert_allclose(_temperatures(cooled, x, t), np.where(inside, 16.0, 20.0))


def test_timed_profile_ramps_on_and_switches_off():
    world = _world()
    step = profiles.timed(profiles.gradient([0, 0, 0.0]), start=0.0)  # zero field: no effect
    offset = profiles.timed(
        profiles.element_array([np.full((6, 3, 2), 10.0)], [(6, 3, 2)]),
        start=5.0,
        ramp=4.0,
        stop=20.0,
    )
    ramped = _with_profiles(world, step, offset)
    x = np.asarray(world.gels[0].reference_positions)
    for t, expected in [
        (0.0, 20.0),
        (5.0, 20.0),
        (6.0, 22.5),
        (9.0, 30.0),
        (19.9, 30.0),
        (20.0, 20.0),
    ]:
        np.testing.assert_allclose(_temperatures(ramped, x, t), expected, atol=1e-12)


@pytest.mark.parametrize("suffix", [".npy", ".h5"])
def test_element_array_round_trips_through_a_file(tmp_path, suffix):
    world = _world()
    values = np.random.default_rng(2).uniform(-5, 5, (6, 3, 2))
    path = tmp_path / f"field{suffix}"
    if suffix == ".npy":
        np.save(path, values)
    else:
        with h5py.File(path, "w") as handle:
            handle["gel"] = values
    loaded = profiles.load_element_arrays(path, [g.name for g in world.gels])
    field = profiles.element_array(loaded, [g.shape for g in world.gels])
    x = _deformed(world)
    np.testing.assert_array_equal(
        _temperatures(_with_profiles(world, field), x, 1.0), 20.0 + values
    )


def test_bad_profiles_are_refused_with_a_message(tmp_path):
    with pytest.raises(GelbotsInputError, match="width"):
        profiles.band(width=0.0)
    with pytest.raises(GelbotsInputError, match="axis"):
        profiles.band(axis="w")
    with pytest.raises(GelbotsInputError, match="bounds"):
        profiles.band(bounds=(3.0, 1.0))
    with pytest.raises(GelbotsInputError, match="gradient"):
        profiles.gradient([1.0, math.nan, 0.0])
    with pytest.raises(GelbotsInputError, match="shape"):
        profiles.element_array([np.zeros((2, 2, 2))], [(6, 3, 2)])
    with pytest.raises(GelbotsInputError, match="does not exist"):
        profiles.load_element_arrays(tmp_path / "missing.npy", ["gel"])
    (tmp_path / "f.txt").write_text("1 2 3")
    with pytest.raises(GelbotsInputError, match="must end in"):
        profiles.load_element_arrays(tmp_path / "f.txt", ["gel"])
    with pytest.raises(GelbotsInputError, match="stop"):
        profiles.timed(profiles.gradient([0, 0, 0]), start=5.0, stop=5.0)


@pytest.mark.slow
def test_a_gradient_makes_the_cold_end_swell_more():
    """The physics reads the field: along a 15-30 °C gradient the cold end swells most."""
    world = _with_profiles(
        _world(shape=(8, 2, 2), temperature=15.0), profiles.gradient([15 / 8, 0, 0])
    )
    state = engine.init_state(world)
    state = advance_to(world, state, 400.0, engine.Numerics(), observe_every=400.0)
    volume = engine.observe(world, state)["gels"][0]["volume"].mean(axis=(1, 2))
    assert np.all(np.diff(volume) < 0)
    assert volume[0] > 1.5 * volume[-1]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Dose(Stimulus):
    """A test stimulus with a state: dD/dt = k (I - D), advanced exactly; exposes "dose"."""

    intensity: jax.Array
    rate: jax.Array

    def fields(self, t, site, state):
        return {"dose": state}

    def initial_state(self, site):
        return jnp.zeros(site.region_index.shape)

    def advance(self, state, t, dt, site):
        return self.intensity + (state - self.intensity) * jnp.exp(-self.rate * dt)


@pytest.mark.slow
def test_a_stimulus_state_advances_is_observed_and_checkpointed():
    world = _world(shape=(2, 2, 2)).with_stimulus("dose", Dose(jnp.asarray(2.0), jnp.asarray(0.05)))
    state = engine.init_state(world)
    np.testing.assert_array_equal(np.asarray(state.stimulus_state["dose"][0]), 0.0)
    state = advance_to(world, state, 30.0, engine.Numerics(), observe_every=30.0)
    expected = 2.0 * (1.0 - math.exp(-0.05 * 30.0))
    np.testing.assert_allclose(np.asarray(state.stimulus_state["dose"][0]), expected, rtol=1e-12)
    np.testing.assert_allclose(
        engine.observe(world, state)["gels"][0]["dose"], expected, rtol=1e-12
    )
    restored = state_from_arrays(state, state_to_arrays(state))
    np.testing.assert_array_equal(
        restored.stimulus_state["dose"][0], state.stimulus_state["dose"][0]
    )


def test_two_stimuli_may_not_set_the_same_field():
    class Hot(Stimulus):
        def fields(self, t, site, state):
            return {"temperature": jnp.zeros(site.region_index.shape)}

    world = _world(shape=(1, 1, 1))
    with pytest.raises(GelbotsInputError, match="temperature"):
        positions = (world.gels[0].reference_positions,)
        engine.environment(world.with_stimulus("hot", Hot()), positions, 0.0, {})


@pytest.mark.slow
def test_changing_a_stimulus_between_steps_does_not_recompile():
    world = _world(shape=(3, 2, 2))
    first = _with_profiles(world, profiles.band(speed=0.1, width=2.0, amplitude=5.0))
    state = engine.init_state(first)
    state = engine.explicit_chunk(first, state, 1.0)
    compiled = engine._run_chunk._cache_size()  # noqa: SLF001 - the compiled chunk's cache
    second = _with_profiles(
        world, profiles.band(speed=-0.3, width=1.0, amplitude=9.0, position=2.0)
    )
    state = engine.explicit_chunk(second, state, 2.0)
    state = engine.explicit_chunk(second.with_schedule(25.0), state, 3.0)
    assert engine._run_chunk._cache_size() == compiled  # noqa: SLF001
