"""The light stimulus: patterned, moving illumination of SP photo-gels, with Beer-Lambert
attenuation through the current geometry (:mod:`gelbots.physics.light`).

Light comes from one side along the unit vector d (default (0, 0, -1): from above, through a
transparent top plate). Its surface intensity is a sum of *sources*, each a unit-amplitude
pattern (a :class:`~gelbots.stimuli.profiles.Profile`: uniform, a photomask, a moving band or
spot, the elements of some regions) times its own intensity:

    I_surface(element, t) = sum_s intensity_s * pattern_s(c_plane, t)

evaluated at the element centre c projected along d onto the plane through the origin normal
to the lattice axis the beam mostly follows (for light from above: (x, y)). Inside the gel
the beam is attenuated column by column along that lattice axis (light eqs. 4-5): the local
intensity is I = I_surface * transmission. Attenuation is exact for a beam along a lattice
axis; an oblique beam uses its projected areas but the columns of the lattice
[CHOICE, docs/light.md]. Each gel attenuates its own light (no shadows between gels).

Per element the stimulus keeps Z, the hydrophobic chromophore fraction (its state, stored in
:attr:`gelbots.engine.State.stimulus_state` ``["light"]``), advanced by the exact update of
light eq. 3 at the step's end intensity; it starts dark-adapted (Z = 0). Its environment
fields are ``"light"`` (local intensity I), ``"Z"`` and ``"photo_chi"`` (chi_SP Z, read by
:func:`gelbots.physics.flory_huggins.chi_zero`).

The source intensities are array leaves, so switching sources on, off or to another
intensity between protocol steps (:meth:`Light.with_intensities`) runs the same compiled
program.

Units: intensity dimensionless (1 = full), lengths in Delta0, time in tau0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.physics import light as photo
from gelbots.stimuli.base import ElementSite, Stimulus
from gelbots.stimuli.profiles import Profile

#: Name of the light stimulus, and of its field of local intensities.
LIGHT = "light"
#: Environment field of the hydrophobic chromophore fraction Z.
CHROMOPHORE = "Z"
#: The fields a light stimulus adds to the environment (and to the series).
LIGHT_FIELDS = (LIGHT, CHROMOPHORE)
#: Default direction of travel: from above.
FROM_ABOVE = (0.0, 0.0, -1.0)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Uniform(Profile):
    """Pattern 1 everywhere."""

    def values(self, t, site: ElementSite) -> jax.Array:
        del t
        return jnp.ones(site.centroids.shape[1:])


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RegionPattern(Profile):
    """Pattern 1 on the elements of some world regions (a beam aimed at them), 0 elsewhere."""

    regions: tuple[int, ...] = field(default=(), metadata={"static": True})

    def values(self, t, site: ElementSite) -> jax.Array:
        del t
        lit = jnp.zeros(site.region_index.shape, dtype=bool)
        for region in self.regions:
            lit = lit | (site.region_index == region)
        return lit.astype(float)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PhotoMask(Profile):
    """A greyscale image stretched over a rectangle of the plane (nearest pixel), 0 outside.

    Attributes
    ----------
    image : array (H, W)
        Transmission of the mask in [0, 1]; row 0 is the top edge (largest second plane
        coordinate), column 0 the left edge (smallest first plane coordinate), as an image is
        seen from the light source looking down.
    lower, upper : array (2,)
        Corners of the rectangle in the plane coordinates, Delta0.
    plane_axes : (int, int)
        Lab axes of the two plane coordinates (static).
    """

    image: jax.Array
    lower: jax.Array
    upper: jax.Array
    plane_axes: tuple[int, int] = field(default=(0, 1), metadata={"static": True})

    def values(self, t, site: ElementSite) -> jax.Array:
        del t
        height, width = self.image.shape
        u = site.centroids[self.plane_axes[0]]
        v = site.centroids[self.plane_axes[1]]
        su = (u - self.lower[0]) / (self.upper[0] - self.lower[0])
        sv = (self.upper[1] - v) / (self.upper[1] - self.lower[1])
        inside = (su >= 0.0) & (su < 1.0) & (sv >= 0.0) & (sv < 1.0)
        column = jnp.clip(jnp.floor(su * width).astype(jnp.int32), 0, width - 1)
        row = jnp.clip(jnp.floor(sv * height).astype(jnp.int32), 0, height - 1)
        return jnp.where(inside, self.image[row, column], 0.0)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Light(Stimulus):
    """Light from one side, its sources, and the SP photo-gel constants.

    Build it with :func:`light_stimulus`.

    Attributes
    ----------
    sources : tuple of Profile
        Unit-amplitude surface patterns.
    intensities : array (S,)
        Intensity of each source (dimensionless, >= 0).
    direction : array (3,)
        Unit vector along which the light travels.
    k_light, k_dark, chi_sp, absorbance : arrays ()
        :class:`gelbots.physics.light.PhotoParameters`.
    source_names : tuple of str
        Names of the sources (what protocol steps set), static.
    axis : int
        Lattice axis the beam mostly follows (static).
    from_high : bool
        The beam enters at the high end of ``axis`` (static).
    attenuate : bool
        Beer-Lambert attenuation on (static).
    """

    sources: tuple
    intensities: jax.Array
    direction: jax.Array
    k_light: jax.Array
    k_dark: jax.Array
    chi_sp: jax.Array
    absorbance: jax.Array
    source_names: tuple[str, ...] = field(default=(), metadata={"static": True})
    axis: int = field(default=2, metadata={"static": True})
    from_high: bool = field(default=True, metadata={"static": True})
    attenuate: bool = field(default=True, metadata={"static": True})

    def surface_intensity(self, t, site: ElementSite) -> jax.Array:
        """Intensity arriving at every element's column, shape (Nx, Ny, Nz)."""
        c = site.centroids
        along = c[self.axis] / self.direction[self.axis]
        plane = replace(site, centroids=c - along * self.direction[:, None, None, None])
        total = jnp.zeros(c.shape[1:])
        for k, source in enumerate(self.sources):
            total = total + self.intensities[k] * source.values(t, plane)
        return total

    def local_intensity(self, t, site: ElementSite) -> jax.Array:
        """Intensity I at every element centre (light eqs. 4-5), shape (Nx, Ny, Nz)."""
        surface = self.surface_intensity(t, site)
        if not self.attenuate:
            return surface
        area = photo.projected_area(site.cofactors, self.direction)
        tau = jnp.where(site.element_mask, self.absorbance / jnp.where(area > 0, area, 1.0), 0.0)
        return surface * photo.transmission(tau, self.axis, self.from_high)

    def fields(self, t, site: ElementSite, state) -> dict[str, jax.Array]:
        return {
            LIGHT: self.local_intensity(t, site),
            CHROMOPHORE: state,
            photo.PHOTO_CHI: photo.photo_chi(state, self.chi_sp),
        }

    def initial_state(self, site: ElementSite) -> jax.Array:
        """Dark-adapted chromophores: Z = 0 everywhere."""
        return jnp.zeros(site.region_index.shape)

    def advance(self, state, t, dt, site: ElementSite) -> jax.Array:
        """Z after the step (light eq. 3 at the intensity at ``t``, the step's end)."""
        intensity = self.local_intensity(t, site)
        return photo.advance_fraction(state, intensity, dt, self.k_light, self.k_dark)

    def with_intensities(self, intensities: Mapping[str, float]) -> Light:
        """A copy with the named sources at other intensities (the others unchanged).

        Raises
        ------
        GelbotsInputError
            On an unknown source name or an intensity that is negative or not finite.
        """
        values = np.array(self.intensities, dtype=float)
        for name, value in intensities.items():
            if name not in self.source_names:
                raise GelbotsInputError(
                    f"light source {name!r} does not exist; sources are "
                    + (", ".join(self.source_names) or "none")
                )
            values[self.source_names.index(name)] = _intensity(f"light[{name!r}]", value)
        return replace(self, intensities=values)


def _intensity(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{name} = {value!r} must be a number") from None
    if not (np.isfinite(number) and number >= 0.0):
        raise GelbotsInputError(f"{name} = {value!r} must be an intensity >= 0 and finite")
    return number


def beam_axis(direction) -> tuple[np.ndarray, int, bool]:
    """The unit direction, the lattice axis a beam mostly follows and whether it enters at the
    high end of that axis.

    Raises
    ------
    GelbotsInputError
        On a direction that is not 3 finite numbers or is zero.
    """
    try:
        d = np.asarray(direction, dtype=float)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"light direction = {direction!r} must be 3 numbers") from None
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise GelbotsInputError(f"light direction = {direction!r} must be 3 finite numbers")
    norm = float(np.linalg.norm(d))
    if norm == 0.0:
        raise GelbotsInputError("light direction = (0, 0, 0) must be a non-zero vector")
    d = d / norm
    axis = int(np.argmax(np.abs(d)))
    return d, axis, bool(d[axis] < 0.0)


def light_stimulus(
    sources: Sequence[tuple[str, Profile, float]],
    parameters: photo.PhotoParameters | None = None,
    direction=FROM_ABOVE,
    attenuate: bool = True,
) -> Light:
    """A light stimulus from named sources.

    Parameters
    ----------
    sources : sequence of (name, pattern, intensity)
        Unique names; unit-amplitude patterns (:class:`Uniform`, :class:`PhotoMask`,
        :class:`RegionPattern`, or a band or spot of :mod:`gelbots.stimuli.profiles` with
        amplitude 1); intensities >= 0.
    parameters : PhotoParameters or None
        The photo-gel constants (None: the defaults of :mod:`gelbots.physics.light`).
    direction : sequence of 3 float
        Direction of travel (normalised), non-zero.
    attenuate : bool
        Beer-Lambert attenuation (light eq. 4); off: every element gets the surface intensity.

    Returns
    -------
    Light
    """
    parameters = photo.PhotoParameters() if parameters is None else parameters
    d, axis, from_high = beam_axis(direction)
    names = tuple(str(name) for name, _, _ in sources)
    if len(set(names)) != len(names):
        raise GelbotsInputError(f"light source names {names} must be unique")
    return Light(
        sources=tuple(pattern for _, pattern, _ in sources),
        intensities=np.array(
            [_intensity(f"light[{n!r}].intensity", i) for n, (_, _, i) in zip(names, sources)],
            dtype=float,
        ).reshape(len(names)),
        direction=d,
        k_light=np.asarray(float(parameters.k_light)),
        k_dark=np.asarray(float(parameters.k_dark)),
        chi_sp=np.asarray(float(parameters.chi_sp)),
        absorbance=np.asarray(float(parameters.absorbance)),
        source_names=names,
        axis=axis,
        from_high=from_high,
        attenuate=bool(attenuate) and parameters.absorbance > 0.0,
    )


def photomask(image, lower, upper, plane_axes=(0, 1)) -> PhotoMask:
    """A photomask pattern from a 2-D array of transmissions (validated).

    Parameters
    ----------
    image : array_like (H, W)
        Values in [0, 1] (a greyscale image scaled to [0, 1]); row 0 = top edge.
    lower, upper : sequence of 2 float
        Corners of the rectangle it is stretched over, Delta0, upper > lower.
    plane_axes : (int, int)
        Lab axes of the plane coordinates.
    """
    array = np.asarray(image, dtype=float)
    if array.ndim != 2 or min(array.shape) < 1:
        raise GelbotsInputError(f"photomask must be a 2-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)) or array.min() < 0.0 or array.max() > 1.0:
        raise GelbotsInputError("photomask values must be finite and in [0, 1]")
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if lo.shape != (2,) or hi.shape != (2,) or not np.all(np.isfinite(np.r_[lo, hi])):
        raise GelbotsInputError("photomask rectangle corners must be 2 finite numbers each")
    if not np.all(hi > lo):
        raise GelbotsInputError(
            f"photomask rectangle upper {hi.tolist()} must exceed lower {lo.tolist()}"
        )
    return PhotoMask(array, lo, hi, tuple(int(a) for a in plane_axes))


def load_photomask(path: str | Path) -> np.ndarray:
    """A photomask image from a greyscale PNG (scaled to [0, 1]) or an NPY array.

    Raises
    ------
    GelbotsInputError
        On a missing or unreadable file, another suffix, or an image that is not 2-D.
    """
    path = Path(path)
    if not path.is_file():
        raise GelbotsInputError(f"photomask file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    if suffix not in (".png", ".npy"):
        raise GelbotsInputError(f"photomask file {path.name!r} must end in .png or .npy")
    try:
        if suffix == ".npy":
            array = np.asarray(np.load(path, allow_pickle=False), dtype=float)
        else:
            from PIL import Image

            with Image.open(path) as picture:
                grey = picture.convert("I;16") if picture.mode.startswith("I;16") else None
                grey = grey or picture.convert("L")
                scale = 65535.0 if grey.mode.startswith("I;16") else 255.0
                array = np.asarray(grey, dtype=float) / scale
    except (OSError, ValueError) as error:
        raise GelbotsInputError(f"cannot read photomask file {str(path)!r}: {error}") from None
    if array.ndim != 2:
        raise GelbotsInputError(
            f"photomask file {path.name!r} must hold a 2-D array, got shape {array.shape}"
        )
    return array


__all__ = [
    "CHROMOPHORE",
    "FROM_ABOVE",
    "LIGHT",
    "LIGHT_FIELDS",
    "Light",
    "PhotoMask",
    "RegionPattern",
    "Uniform",
    "beam_axis",
    "light_stimulus",
    "load_photomask",
    "photomask",
]
