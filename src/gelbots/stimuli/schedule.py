"""Per-region temperature tables in time: piecewise constant with optional ramps.

One :class:`TemperatureSchedule` is a table of switching times ``times`` (K,) and the
temperatures that hold from each time on, ``values`` (K, R), one column per region (R = 1: the
same temperature everywhere). Between switches the temperature is constant; with ``ramp > 0``
it goes linearly from the previous row to the new one over ``ramp`` after each switch
(docs/model.md §5: "optional smooth ramp T(t) over ~1 tau0 to avoid shocks"). Temperature changes of
a block are physically step-like (docs/model.md §2.4), so the default is ``ramp = 0``.

The schedule is a JAX pytree; :meth:`TemperatureSchedule.region_temperatures` and
:meth:`TemperatureSchedule.element_temperatures` are jit-friendly (the time may be traced).
Times are in tau0, temperatures in °C.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.errors import GelbotsInputError


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TemperatureSchedule:
    """Piecewise-constant (optionally ramped) temperature table, per region.

    Build it with :func:`constant`, :func:`step_change`, :func:`per_region` or
    :func:`piecewise` rather than directly.

    Attributes
    ----------
    times : array, shape (K,)
        Switching times in tau0, strictly increasing. Row k of ``values`` holds from
        ``times[k]`` on; before ``times[0]`` row 0 holds.
    values : array, shape (K, R)
        Temperatures in °C, one column per region (R = 1: uniform).
    ramp : array, shape ()
        Duration in tau0 of the linear transition after each switch (0: a step).
    region_names : tuple of str or None
        Names of the R columns, or None when the columns follow the world's region order
        (R = 1 without names: uniform).
    """

    times: jax.Array
    values: jax.Array
    ramp: jax.Array
    region_names: tuple[str, ...] | None = field(default=None, metadata={"static": True})

    @property
    def n_regions(self) -> int:
        """Number of temperature columns R."""
        return int(self.values.shape[1])

    def region_temperatures(self, t):
        """Temperature of every region at time ``t``.

        Parameters
        ----------
        t : float or scalar array
            Time in tau0 (may be a tracer).

        Returns
        -------
        array, shape (R,)
            Temperatures in °C.
        """
        times = jnp.asarray(self.times)
        values = jnp.asarray(self.values)
        k = jnp.clip(jnp.sum(times <= t) - 1, 0, times.shape[0] - 1)
        previous = values[jnp.maximum(k - 1, 0)]
        ramp = jnp.asarray(self.ramp)
        ramping = ramp > 0.0
        fraction = jnp.where(
            ramping, jnp.clip((t - times[k]) / jnp.where(ramping, ramp, 1.0), 0.0, 1.0), 1.0
        )
        return previous + fraction * (values[k] - previous)

    def element_temperatures(self, t, region_index):
        """Temperature of every element at time ``t``.

        Parameters
        ----------
        t : float or scalar array
            Time in tau0.
        region_index : int array, any shape
            Column of each element (its region in the schedule's column order); ignored for
            a uniform schedule (R = 1).

        Returns
        -------
        array, shape of ``region_index``
            Temperatures in °C.
        """
        temperatures = self.region_temperatures(t)
        if self.n_regions == 1 and self.region_names is None:
            return jnp.broadcast_to(temperatures[0], jnp.shape(region_index))
        return temperatures[region_index]

    def for_regions(self, region_names: Sequence[str]) -> TemperatureSchedule:
        """The same schedule with its columns in the order of ``region_names``.

        Parameters
        ----------
        region_names : sequence of str
            Region order of the world that uses the schedule.

        Returns
        -------
        TemperatureSchedule
            Unnamed uniform schedules are returned unchanged; a named schedule is reordered; an
            unnamed per-region schedule must already have one column per region.

        Raises
        ------
        GelbotsInputError
            If a region has no column, a column names no region, or the column count differs.
        """
        names = tuple(region_names)
        if self.n_regions == 1 and self.region_names is None:
            return self
        if self.region_names is None:
            if self.n_regions != len(names):
                raise GelbotsInputError(
                    f"temperature schedule has {self.n_regions} columns but the world has "
                    f"{len(names)} regions ({', '.join(names)})"
                )
            return TemperatureSchedule(self.times, self.values, self.ramp, names)
        missing = [name for name in names if name not in self.region_names]
        extra = [name for name in self.region_names if name not in names]
        if missing or extra:
            raise GelbotsInputError(
                "temperature schedule regions do not match the world: "
                f"missing {missing or 'none'}, unknown {extra or 'none'}"
            )
        order = [self.region_names.index(name) for name in names]
        return TemperatureSchedule(self.times, np.asarray(self.values)[:, order], self.ramp, names)


def piecewise(times, temperatures, ramp: float = 0.0, region_names=None) -> TemperatureSchedule:
    """General piecewise-constant temperature table.

    Parameters
    ----------
    times : array_like, shape (K,)
        Switching times in tau0, strictly increasing, finite.
    temperatures : array_like (K,) or (K, R), or mapping region name -> (K,) values
        Temperatures in °C holding from each switching time on. A mapping names the regions.
    ramp : float
        Linear transition time in tau0 after each switch, 0 <= ramp <= the shortest interval.
    region_names : sequence of str, optional
        Names of the R columns of an array ``temperatures`` (default: world order).

    Returns
    -------
    TemperatureSchedule

    Raises
    ------
    GelbotsInputError
        On non-increasing or non-finite times, mismatched shapes, non-finite temperatures or a
        ramp longer than an interval.
    """
    if isinstance(temperatures, Mapping):
        if region_names is not None:
            raise GelbotsInputError("give region names either as mapping keys or region_names")
        region_names = tuple(str(name) for name in temperatures)
        columns = [np.asarray(temperatures[name], dtype=float) for name in temperatures]
        values = np.stack([np.broadcast_to(c, np.shape(times)) for c in columns], axis=1)
    else:
        values = np.asarray(temperatures, dtype=float)
    t = np.atleast_1d(np.asarray(times, dtype=float))
    if t.ndim != 1 or t.size == 0:
        raise GelbotsInputError(f"times must be a non-empty 1-D sequence, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise GelbotsInputError(f"times = {t.tolist()} must be finite and strictly increasing")
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[0] != t.size:
        raise GelbotsInputError(
            f"temperatures must have shape ({t.size},) or ({t.size}, R), got {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise GelbotsInputError("temperatures must be finite (°C)")
    if region_names is not None:
        region_names = tuple(str(name) for name in region_names)
        if len(region_names) != values.shape[1] or len(set(region_names)) != len(region_names):
            raise GelbotsInputError(
                f"region_names {region_names} must name the {values.shape[1]} columns, once each"
            )
    ramp = float(ramp)
    shortest = float(np.min(np.diff(t))) if t.size > 1 else np.inf
    if not (0.0 <= ramp <= shortest):
        raise GelbotsInputError(f"ramp = {ramp} must be in [0, {shortest}] (shortest interval)")
    return TemperatureSchedule(t, values, np.asarray(ramp), region_names)


def constant(temperature_c: float) -> TemperatureSchedule:
    """The same temperature everywhere, at all times.

    Parameters
    ----------
    temperature_c : float
        Temperature in °C.

    Returns
    -------
    TemperatureSchedule
    """
    return piecewise([0.0], [temperature_c])


def step_change(
    t_switch: float, before_c, after_c, ramp: float = 0.0, region_names=None
) -> TemperatureSchedule:
    """A single switch at ``t_switch`` (uniform, or per region).

    Parameters
    ----------
    t_switch : float
        Switching time in tau0 (> 0 is usual; the run starts at the state's own time).
    before_c, after_c : float, sequence (R,) or mapping region name -> float
        Temperatures in °C before and from ``t_switch`` on.
    ramp : float
        Linear transition time in tau0 after the switch.
    region_names : sequence of str, optional
        Names of the columns of sequence values.

    Returns
    -------
    TemperatureSchedule
    """
    t0 = min(0.0, float(t_switch) - 1.0)
    if isinstance(before_c, Mapping) or isinstance(after_c, Mapping):
        if not (isinstance(before_c, Mapping) and isinstance(after_c, Mapping)):
            raise GelbotsInputError("before_c and after_c must both be mappings or both not")
        if set(before_c) != set(after_c):
            raise GelbotsInputError("before_c and after_c must name the same regions")
        table = {name: [before_c[name], after_c[name]] for name in before_c}
        return piecewise([t0, t_switch], table, ramp=ramp)
    rows = np.stack(
        [np.atleast_1d(np.asarray(before_c, float)), np.atleast_1d(np.asarray(after_c, float))]
    )
    return piecewise([t0, t_switch], rows, ramp=ramp, region_names=region_names)


def per_region(temperatures_c, region_names=None) -> TemperatureSchedule:
    """One constant temperature per region.

    Parameters
    ----------
    temperatures_c : mapping region name -> float, or sequence (R,)
        Temperatures in °C.
    region_names : sequence of str, optional
        Names of a sequence's entries (default: world region order).

    Returns
    -------
    TemperatureSchedule
    """
    if isinstance(temperatures_c, Mapping):
        return piecewise([0.0], {name: [value] for name, value in temperatures_c.items()})
    row = np.atleast_1d(np.asarray(temperatures_c, dtype=float))[None, :]
    return piecewise([0.0], row, region_names=region_names)


def as_schedule(temperature) -> TemperatureSchedule:
    """A schedule from a schedule or a constant temperature in °C."""
    if isinstance(temperature, TemperatureSchedule):
        return temperature
    return constant(float(temperature))
