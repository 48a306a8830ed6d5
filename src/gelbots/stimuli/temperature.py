"""The temperature stimulus: per-region schedules plus spatial profiles (report eq. 8 via chi0(T)).

The temperature of an element at time t is

    T(element, t) = T_region(t) + sum_k profile_k(element, t)

with T_region from a :class:`~gelbots.stimuli.schedule.TemperatureSchedule` (per region,
piecewise constant with optional ramps: what protocol steps set) and the profiles of
:mod:`gelbots.stimuli.profiles` (a linear gradient, a moving band or spot, an array on the
element grid, each optionally :func:`~gelbots.stimuli.profiles.timed`). It fills the
environment field ``"temperature"`` (°C), which the mixing free energy reads
(:func:`gelbots.physics.flory_huggins.chi_zero`). Temperature has no per-element state.

Units: °C, tau0, Delta0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import jax

from gelbots.stimuli.base import ElementSite, Stimulus
from gelbots.stimuli.profiles import Profile
from gelbots.stimuli.schedule import TemperatureSchedule, as_schedule

#: Name of the temperature stimulus and of its environment field.
TEMPERATURE = "temperature"


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Temperature(Stimulus):
    """Element temperatures: a region schedule plus additive spatial profiles.

    Attributes
    ----------
    schedule : TemperatureSchedule
        Per-region temperature in time (columns in the world's region order).
    profiles : tuple of Profile
        Added to the region temperature, °C.
    """

    schedule: TemperatureSchedule
    profiles: tuple[Profile, ...] = ()

    def element_temperatures(self, t, site: ElementSite) -> jax.Array:
        """T of every element of the gel at time ``t``, °C, shape (Nx, Ny, Nz)."""
        temperature = self.schedule.element_temperatures(t, site.region_index)
        for profile in self.profiles:
            temperature = temperature + profile.values(t, site)
        return temperature

    def fields(self, t, site: ElementSite, state) -> dict[str, jax.Array]:
        del state
        return {TEMPERATURE: self.element_temperatures(t, site)}

    def with_schedule(self, temperature, region_names) -> Temperature:
        """The same profiles over another schedule (or a constant temperature in °C)."""
        return replace(self, schedule=as_schedule(temperature).for_regions(region_names))

    def with_profiles(self, profiles) -> Temperature:
        """The same schedule with other profiles."""
        return replace(self, profiles=tuple(profiles))


def temperature_stimulus(temperature, region_names, profiles=()) -> Temperature:
    """A temperature stimulus from a constant (°C) or a schedule, over the given regions.

    Parameters
    ----------
    temperature : float or TemperatureSchedule
    region_names : sequence of str
        The world's regions (the schedule's columns are put in their order).
    profiles : sequence of Profile
        Additive spatial profiles.
    """
    return Temperature(as_schedule(temperature).for_regions(tuple(region_names)), tuple(profiles))


__all__ = ["TEMPERATURE", "Temperature", "temperature_stimulus"]
