"""Scalar fields over the gel in space and time: gradients, moving bands and spots, arrays.

A profile gives one number per element at time t (:meth:`Profile.values`), from the element
centres in the lab frame (gradient, band, spot) or from the element grid itself (an array from
a file). A stimulus adds profiles to its base value: the temperature of an element is the
temperature of its region plus the profiles of :class:`gelbots.stimuli.temperature.Temperature`.
:class:`Timed` switches any profile on at a time, with a linear ramp, and off again.

Every profile is a frozen pytree dataclass whose numbers are leaves (changing them does not
recompile); build them with the functions of this module, which validate their input.

Formulas (c = element centre, t = time):

* :func:`gradient`:  value = g . (c - origin)
* :func:`band`:  a slab of ``width`` normal to ``axis`` whose centre moves as
  s(t) = path(position + speed t): value = amplitude S(width/2 - |c_axis - s(t)|), S the edge
  profile below;
* :func:`spot`:  a disc of ``radius`` in the x-y plane whose centre moves as
  p0 + v_hat path(|v| t) along its velocity v: value = amplitude S(radius - |c_xy - p(t)|);
* the path of a moving band or spot (:func:`sweep_path`) between two bounds [lower, upper]:
  ``"once"`` s (no bounds), ``"back-and-forth"`` a triangle wave between the bounds,
  ``"repeat"`` a sawtooth (the bounds swept again and again in the direction of motion:
  rastering);
* :func:`element_array`:  value = the array's entry of the element (one array per gel);
* edge profile S(d) = 1/2 (1 + tanh(2 d / edge)) for edge > 0 (10 % to 90 % over ``edge``),
  the step d >= 0 for edge = 0.

Units: lengths in Delta0, time in tau0, speeds in Delta0/tau0; values in the unit of the
stimulus (°C for temperature).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.stimuli.base import ElementSite

AXES = ("x", "y", "z")
#: How a band or spot moves: straight on, back and forth between bounds, or swept repeatedly.
MOTIONS = ("once", "back-and-forth", "repeat")


class Profile:
    """Base of every profile: :meth:`values` at time t over the elements of a gel."""

    def values(self, t, site: ElementSite) -> jax.Array:
        """Value of every element of the gel at time ``t``, shape (Nx, Ny, Nz)."""
        raise NotImplementedError


def _edge(distance, edge):
    """S(d): smooth step from 0 (d << 0) to 1 (d >> 0) over ``edge``; a step at edge = 0."""
    smooth = edge > 0.0
    width = jnp.where(smooth, edge, 1.0)
    return jnp.where(smooth, 0.5 * (1.0 + jnp.tanh(2.0 * distance / width)), distance >= 0.0)


def sweep_path(travelled, lower, upper, motion: str):
    """Position on the path of a moving pattern after travelling ``travelled`` (Delta0).

    ``"once"``: ``travelled``; ``"back-and-forth"``: a triangle wave between ``lower`` and
    ``upper``; ``"repeat"``: a sawtooth, lower + ((travelled - lower) mod (upper - lower)).
    """
    if motion == "once":
        return travelled
    span = upper - lower
    if motion == "repeat":
        return lower + jnp.mod(travelled - lower, span)
    phase = jnp.mod(travelled - lower, 2.0 * span)
    return lower + jnp.where(phase <= span, phase, 2.0 * span - phase)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class LinearGradient(Profile):
    """value = gradient . (c - origin); see :func:`gradient`."""

    gradient: jax.Array
    origin: jax.Array

    def values(self, t, site: ElementSite) -> jax.Array:
        del t
        offset = site.centroids - self.origin[:, None, None, None]
        return jnp.tensordot(self.gradient, offset, axes=1)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MovingBand(Profile):
    """A band normal to ``axis`` moving along it; see :func:`band`."""

    position: jax.Array
    speed: jax.Array
    width: jax.Array
    amplitude: jax.Array
    edge: jax.Array
    lower: jax.Array
    upper: jax.Array
    axis: int = field(default=0, metadata={"static": True})
    motion: str = field(default="once", metadata={"static": True})

    def centre(self, t):
        """Band centre s(t) along the axis, Delta0."""
        return sweep_path(self.position + self.speed * t, self.lower, self.upper, self.motion)

    def values(self, t, site: ElementSite) -> jax.Array:
        distance = 0.5 * self.width - jnp.abs(site.centroids[self.axis] - self.centre(t))
        return self.amplitude * _edge(distance, self.edge)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class MovingSpot(Profile):
    """A disc in the x-y plane moving along its velocity; see :func:`spot`."""

    centre0: jax.Array
    velocity: jax.Array
    radius: jax.Array
    amplitude: jax.Array
    edge: jax.Array
    lower: jax.Array
    upper: jax.Array
    motion: str = field(default="once", metadata={"static": True})

    def centre(self, t):
        """Disc centre p(t) in the x-y plane, Delta0, shape (2,)."""
        speed = jnp.sqrt(jnp.sum(self.velocity**2))
        heading = self.velocity / jnp.where(speed > 0.0, speed, 1.0)
        return self.centre0 + heading * sweep_path(speed * t, self.lower, self.upper, self.motion)

    def values(self, t, site: ElementSite) -> jax.Array:
        centre = self.centre(t)
        dx = site.centroids[0] - centre[0]
        dy = site.centroids[1] - centre[1]
        distance = self.radius - jnp.sqrt(dx * dx + dy * dy)
        return self.amplitude * _edge(distance, self.edge)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ElementArray(Profile):
    """Given values on the element grid, one array (Nx, Ny, Nz) per gel; see :func:`element_array`."""

    arrays: tuple

    def values(self, t, site: ElementSite) -> jax.Array:
        del t
        return self.arrays[site.gel_index]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Timed(Profile):
    """A profile switched on at ``start`` (linear ramp over ``ramp``) and off at ``stop``."""

    profile: Profile
    start: jax.Array
    ramp: jax.Array
    stop: jax.Array

    def factor(self, t):
        """0 before ``start``, rising linearly to 1 over ``ramp``, 0 again from ``stop`` on."""
        ramping = self.ramp > 0.0
        rise = jnp.where(
            ramping,
            jnp.clip((t - self.start) / jnp.where(ramping, self.ramp, 1.0), 0.0, 1.0),
            t >= self.start,
        )
        return jnp.where(t < self.stop, rise, 0.0)

    def values(self, t, site: ElementSite) -> jax.Array:
        return self.factor(t) * self.profile.values(t, site)


# ---------------------------------------------------------------------------------------------
# Builders (validated)


def _number(name: str, value, rule=lambda v: True, text: str = "must be finite") -> np.ndarray:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{name} = {value!r} must be a number") from None
    if not (math.isfinite(number) and rule(number)):
        raise GelbotsInputError(f"{name} = {value!r} {text}")
    return np.asarray(number)


def _vector(name: str, value, size: int = 3) -> np.ndarray:
    try:
        vector = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{name} = {value!r} must be {size} numbers") from None
    if vector.shape != (size,) or not np.all(np.isfinite(vector)):
        raise GelbotsInputError(f"{name} = {value!r} must be {size} finite numbers")
    return vector


def _non_negative(name: str, value) -> np.ndarray:
    return _number(name, value, lambda v: v >= 0.0, "must be >= 0 and finite")


def gradient(gradient, origin=(0.0, 0.0, 0.0)) -> LinearGradient:
    """A linear field g . (c - origin).

    Parameters
    ----------
    gradient : sequence of 3 float
        g, value unit per Delta0 (°C/Delta0 for temperature).
    origin : sequence of 3 float
        Where the field is zero, Delta0.
    """
    return LinearGradient(_vector("gradient", gradient), _vector("origin", origin))


def band(
    axis: str = "x",
    position: float = 0.0,
    speed: float = 0.0,
    width: float = 1.0,
    amplitude: float = 1.0,
    edge: float = 0.0,
    bounds: tuple[float, float] | None = None,
    motion: str | None = None,
) -> MovingBand:
    """A band of ``width`` normal to ``axis`` whose centre moves as path(position + speed t).

    Parameters
    ----------
    axis : {"x", "y", "z"}
    position : float
        Centre at t = 0, Delta0.
    speed : float
        Delta0/tau0 (any sign).
    width : float
        Full width, Delta0, > 0.
    amplitude : float
        Value inside the band.
    edge : float
        10-90 % width of the smooth edges, Delta0, >= 0 (0: sharp).
    bounds : (float, float), optional
        (lower, upper) of the path (:func:`sweep_path`).
    motion : {"once", "back-and-forth", "repeat"} or None
        How the centre moves; None: "back-and-forth" with bounds, "once" without.
    """
    if axis not in AXES:
        raise GelbotsInputError(f"axis = {axis!r} is not one of {', '.join(AXES)}")
    motion, lower, upper = _path(bounds, motion)
    return MovingBand(
        position=_number("position", position),
        speed=_number("speed", speed),
        width=_number("width", width, lambda v: v > 0.0, "must be > 0 and finite"),
        amplitude=_number("amplitude", amplitude),
        edge=_non_negative("edge", edge),
        lower=lower,
        upper=upper,
        axis=AXES.index(axis),
        motion=motion,
    )


def _path(bounds, motion) -> tuple[str, np.ndarray, np.ndarray]:
    """Validated (motion, lower, upper) of a moving pattern."""
    if motion is None:
        motion = "once" if bounds is None else "back-and-forth"
    if motion not in MOTIONS:
        raise GelbotsInputError(f"motion = {motion!r} is not one of {', '.join(MOTIONS)}")
    if (motion == "once") != (bounds is None):
        raise GelbotsInputError(
            f"motion = {motion!r} " + ("takes no bounds" if motion == "once" else "needs bounds")
        )
    lower, upper = (0.0, 1.0) if bounds is None else bounds
    lower, upper = _number("bounds[0]", lower), _number("bounds[1]", upper)
    if bounds is not None and not upper > lower:
        raise GelbotsInputError(f"bounds = {tuple(bounds)!r} must be (lower, upper), upper > lower")
    return motion, lower, upper


def spot(
    centre=(0.0, 0.0),
    velocity=(0.0, 0.0),
    radius: float = 1.0,
    amplitude: float = 1.0,
    edge: float = 0.0,
    bounds: tuple[float, float] | None = None,
    motion: str | None = None,
) -> MovingSpot:
    """A disc of ``radius`` in the x-y plane whose centre moves as
    centre + v_hat path(|v| t) (without bounds: centre + velocity t).

    Parameters
    ----------
    centre, velocity : sequence of 2 float
        Centre at t = 0 (Delta0) and its velocity (Delta0/tau0).
    radius : float
        Delta0, > 0.
    amplitude, edge : float
        As for :func:`band`.
    bounds, motion
        As for :func:`band`; the bounds are distances along the velocity from ``centre``.
    """
    motion, lower, upper = _path(bounds, motion)
    return MovingSpot(
        centre0=_vector("centre", centre, 2),
        velocity=_vector("velocity", velocity, 2),
        radius=_number("radius", radius, lambda v: v > 0.0, "must be > 0 and finite"),
        amplitude=_number("amplitude", amplitude),
        edge=_non_negative("edge", edge),
        lower=lower,
        upper=upper,
        motion=motion,
    )


def element_array(arrays, shapes) -> ElementArray:
    """Values given on the element grid of every gel.

    Parameters
    ----------
    arrays : sequence of array_like
        One array per gel, each of that gel's element shape (Nx, Ny, Nz).
    shapes : sequence of tuple of 3 int
        The gels' element shapes, to check against.
    """
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    shapes = [tuple(s) for s in shapes]
    if len(arrays) != len(shapes):
        raise GelbotsInputError(f"element array: {len(arrays)} arrays for {len(shapes)} gels")
    for g, (a, s) in enumerate(zip(arrays, shapes, strict=True)):
        if a.shape != s:
            raise GelbotsInputError(f"element array of gel {g} has shape {a.shape}, expected {s}")
        if not np.all(np.isfinite(a)):
            raise GelbotsInputError(f"element array of gel {g} holds non-finite values")
    return ElementArray(tuple(arrays))


def load_element_arrays(path: str | Path, names) -> list[np.ndarray]:
    """Element arrays from a file: NPY (one gel) or HDF5 (one dataset per gel name).

    Parameters
    ----------
    path : path-like
        ``.npy`` file holding one (Nx, Ny, Nz) array, or ``.h5``/``.hdf5`` file with a dataset
        named after each gel.
    names : sequence of str
        The gels' names, in world order.

    Returns
    -------
    list of numpy arrays, one per gel

    Raises
    ------
    GelbotsInputError
        On a missing or unreadable file, a wrong suffix, or a missing dataset.
    """
    path = Path(path)
    if not path.is_file():
        raise GelbotsInputError(f"element array file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            if len(names) != 1:
                raise GelbotsInputError(
                    f"{path.name}: an NPY file holds one array; the world has {len(names)} gels "
                    "(use HDF5 with one dataset per gel)"
                )
            return [np.load(path, allow_pickle=False)]
        if suffix in (".h5", ".hdf5"):
            import h5py

            with h5py.File(path, "r") as handle:
                missing = [n for n in names if n not in handle]
                if missing:
                    raise GelbotsInputError(f"{path.name} has no dataset for gel(s) {missing}")
                return [np.asarray(handle[n]) for n in names]
    except (OSError, ValueError) as error:
        raise GelbotsInputError(f"cannot read element array file {str(path)!r}: {error}") from None
    raise GelbotsInputError(f"element array file {path.name!r} must end in .npy, .h5 or .hdf5")


def timed(profile: Profile, start: float = 0.0, ramp: float = 0.0, stop: float = math.inf) -> Timed:
    """``profile`` switched on at ``start`` over a linear ramp of ``ramp`` and off at ``stop`` (tau0)."""
    start = _number("start", start)
    stop_value = float(stop)
    if not (stop_value > float(start)):
        raise GelbotsInputError(f"stop = {stop!r} must be later than start = {float(start)}")
    return Timed(profile, start, _non_negative("ramp", ramp), np.asarray(stop_value))


__all__ = [
    "AXES",
    "MOTIONS",
    "ElementArray",
    "LinearGradient",
    "MovingBand",
    "MovingSpot",
    "Profile",
    "Timed",
    "band",
    "element_array",
    "gradient",
    "load_element_arrays",
    "spot",
    "sweep_path",
    "timed",
]
