"""What every scenario kind shares: the base of its ``[scenario]`` table, the plug-in record
the registry keeps, the built library objects, boundary conditions, and series readers.

A scenario kind is one module of :mod:`gelbots.scenarios` that defines

* a ``[scenario]`` table model, a subclass of :class:`ScenarioTable` with a ``kind`` literal
  (its validation hooks check the whole file for this kind);
* ``PLUGIN``, a :class:`ScenarioPlugin`: the table, the headline metric, and the build,
  summary and figure functions;

and is listed in :data:`gelbots.scenarios.registry.PLUGINS`. Units: lengths in Δ0, time in
τ0, temperatures in °C, forces in (kT/v0) Δ0².
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from gelbots.config import (
    BandField,
    BandLight,
    ClampBoundary,
    GradientField,
    MaskLight,
    OutputsConfig,
    RegionLight,
    SpotField,
    SpotLight,
    StepsProtocol,
    StrictModel,
    UniformLight,
    WalkingProtocol,
    WallBoundary,
    rule,
)
from gelbots.errors import GelbotsInputError
from gelbots.io import read_frames
from gelbots.lattice import FACES

if TYPE_CHECKING:
    from gelbots.scenarios.registry import ScenarioConfig


class ScenarioTable(StrictModel):
    """Base of the ``[scenario]`` table of every kind; the hooks default to a scenario whose
    gels are the file's ``[[gels]]``.

    The hooks take the whole validated file (``registry.ScenarioConfig``) and are called by
    its validator; a hook fails validation with :func:`gelbots.config.rule`.
    """

    #: Tables of the file the kind generates itself (left out of the resolved configuration).
    generated_tables: ClassVar[frozenset[str]] = frozenset()
    #: (TOML table, model) of the kind's nested tables, for the scenario reference.
    reference_tables: ClassVar[tuple] = ()

    def check(self, config: ScenarioConfig) -> None:
        """Cross-checks of the file for this kind: gels, materials, protocol and plates."""
        rule(bool(config.gels), "gels: give at least one [[gels]] entry")
        rule(config.protocol is not None, "protocol: give a [protocol] table")
        rule(len(config.materials) > 0, "materials: give at least one material")
        for i, gel in enumerate(config.gels):
            for name in gel.material_names():
                rule(
                    name in config.materials,
                    f"gels.{i}: unknown material {name!r}; materials are "
                    + ", ".join(repr(m) for m in config.materials),
                )
        names = [g.name for g in config.gels]
        rule(len(set(names)) == len(names), f"gels: names must be unique, got {names}")
        self._check_plates(config)

    def gel_grids(self, config: ScenarioConfig) -> list[tuple[int, int, int]]:
        """Element grid (x, y, z) of every gel the kind builds (for the memory estimate,
        :mod:`gelbots.memory`, before anything is built)."""
        return [gel.grid_shape() for gel in config.gels]

    def _check_plates(self, config: ScenarioConfig) -> None:
        plates = config.plates
        if plates is None:
            return
        rule(plates.gap != "rule", "plates.gap: 'rule' needs scenario.kind = 'gelbot'")
        top = plates.top_z()
        for i, gel in enumerate(config.gels):
            low = gel.origin[2]
            high = low + gel.height() * gel.initial_stretch
            rule(
                low >= plates.bottom and (top is None or high <= top),
                f"gels.{i}: gel {gel.name!r} spans z = {low:g} .. {high:g} but the plates leave "
                f"{plates.bottom:g} .. {top if top is not None else math.inf:g}; the plate gap "
                "must exceed the gel height",
            )

    def region_names(self, config: ScenarioConfig) -> list[str]:
        """World regions (gel regions in order; equal names are one region)."""
        return list(dict.fromkeys(r for g in config.gels for r in g.region_names()))

    def gel_names(self, config: ScenarioConfig) -> list[str]:
        """Names of the world's gels, in world order."""
        return [g.name for g in config.gels]

    def default_protocol(self) -> StepsProtocol | WalkingProtocol | None:
        """The protocol of a file without [protocol] (None: the file must give one)."""
        return None

    def protocol_regions(self, config: ScenarioConfig) -> list[tuple[str, str]]:
        """(key path, region) of every region the file's protocol names (validation checks
        that each exists)."""
        return config.resolved_protocol().region_references()

    def protocol(self, config: ScenarioConfig):
        """The library ``Protocol`` the run follows: the file's protocol over its regions."""
        return config.resolved_protocol().to_protocol(config.region_names())

    def resolved_changes(self, config: ScenarioConfig) -> dict[str, Any]:
        """Top-level tables to fill in when resolving the file's defaults (besides protocol)."""
        return {}

    def describe_gels(self, config: ScenarioConfig) -> str:
        """A few words on the gels, for ``gelbots validate``."""
        return f"{len(config.gels)} gel(s)"


@dataclass(frozen=True)
class WorldParts:
    """What a kind's builder makes from a file (before boundary conditions are applied).

    Attributes
    ----------
    world : gelbots.lattice.World
        Gels, hooks (plates, repulsion) and regions; its schedule holds the first step.
    positions : list of ndarray, shape (3, Nx+1, Ny+1, Nz+1) each
        Start node positions per gel, Δ0.
    plates : gelbots.contact.Plates or None
    info : object
        Kind-specific derived data (e.g. ``scenarios.gelbot.GelBotInfo``), or None.
    """

    world: Any
    positions: list
    plates: Any
    info: Any = None


@dataclass(frozen=True)
class Built:
    """The library objects of a validated scenario (``registry.build``).

    Attributes
    ----------
    world : gelbots.lattice.World
        Gels, hooks, regions and boundary conditions.
    state : gelbots.engine.State
        Initial state.
    protocol : gelbots.protocol.Protocol
    numerics : gelbots.engine.Numerics
    outputs : OutputsConfig
    plates : gelbots.contact.Plates or None
    info : object
        Kind-specific derived data (:attr:`WorldParts.info`).
    """

    world: Any
    state: Any
    protocol: Any
    numerics: Any
    outputs: OutputsConfig
    plates: Any
    info: Any = None


@dataclass(frozen=True)
class RunData:
    """A finished run as the summary and figure hooks read it.

    Attributes
    ----------
    times : ndarray, shape (F,)
        Series frame times, τ0.
    frames : list of list of GelFrame
        Per frame, the frame of every gel (:func:`gelbots.io.read_frames`).
    steps : list of tuple
        Protocol steps as run, ``(t_start, t_end, name, temperatures, cycle)``.
    run_dir : pathlib.Path
    """

    times: np.ndarray
    frames: list
    steps: list
    run_dir: Path


@dataclass(frozen=True)
class ScenarioPlugin:
    """One scenario kind, as the registry keeps it.

    Attributes
    ----------
    table : type of ScenarioTable
        The ``[scenario]`` table model (its ``kind`` literal names the kind).
    headline : str or callable
        The summary.json key that ``gelbots run`` prints and sweeps use by default, or
        ``headline(config) -> str`` when it depends on the file (:meth:`headline_of`).
    build : callable
        ``build(config, protocol) -> WorldParts``: gels, start positions, plates.
    summarize : callable
        ``summarize(config, built, data) -> dict``: the kind's metrics (merged into the
        summary, which must then hold ``headline``).
    figures : callable
        ``figures(config, built, data, summary) -> list of Path``: figures written into
        ``data.run_dir``.
    """

    table: type[ScenarioTable]
    headline: str | Callable[..., str]
    build: Callable[..., WorldParts]
    summarize: Callable[..., dict]
    figures: Callable[..., list]

    def headline_of(self, config: ScenarioConfig) -> str:
        """The headline key of one validated scenario."""
        return self.headline if isinstance(self.headline, str) else self.headline(config)

    @property
    def kind(self) -> str:
        """The kind's name (the default of the table's ``kind`` field)."""
        return self.table.model_fields["kind"].default


# ---------------------------------------------------------------------------------------------
# Boundary conditions


def check_boundaries(config: ScenarioConfig) -> None:
    """Validation of ``[[boundaries]]``: known gels, and no load on a clamped face."""
    names = config.scenario.gel_names(config)
    clamped, loaded = set(), {}
    for i, entry in enumerate(config.boundaries):
        if entry.gel is None:
            rule(
                len(names) == 1,
                f"boundaries.{i}.gel: give the gel (one of {', '.join(map(repr, names))})",
            )
        else:
            rule(
                entry.gel in names,
                f"boundaries.{i}.gel: unknown gel {entry.gel!r}; gels are "
                + ", ".join(map(repr, names)),
            )
        gel = entry.gel or names[0]
        for face in entry.faces:
            if isinstance(entry, ClampBoundary):
                clamped.add((gel, face))
            elif not isinstance(entry, WallBoundary):
                loaded[(gel, face)] = i
    for (gel, face), i in loaded.items():
        rule(
            (gel, face) not in clamped,
            f"boundaries.{i}: face {face} of gel {gel!r} is clamped; a load there does nothing",
        )


def apply_boundaries(world, boundaries: Sequence[Any]):
    """The world with the file's boundary conditions (clamps, walls, tractions, forces).

    Parameters
    ----------
    world : gelbots.lattice.World
    boundaries : sequence of config.BoundaryConfig
        Validated entries (:func:`check_boundaries`).

    Returns
    -------
    gelbots.lattice.World
    """
    from gelbots.lattice import face_area_weights

    index = {gel.name: g for g, gel in enumerate(world.gels)}
    for entry in boundaries:
        g = index[entry.gel] if entry.gel is not None else 0
        for face in entry.faces:
            if isinstance(entry, ClampBoundary):
                world = world.clamp(g, face)
            elif isinstance(entry, WallBoundary):
                world = world.frictionless_wall(g, face)
            else:
                area = float(face_area_weights(world.gels[g], face).sum())
                world = world.apply_traction(g, face, entry.traction_on(area))
    return world


def anchor_field_files(data: dict, base: Path) -> dict:
    """Raw scenario data with the relative ``file`` of every ``[[temperature_fields]]`` and
    ``[[light.sources]]`` entry made absolute against ``base`` (the scenario file's folder), so that a run directory's
    resolved configuration finds them from anywhere."""
    light = data.get("light")
    sources = light.get("sources") if isinstance(light, dict) else None
    for entries in (data.get("temperature_fields"), sources):
        if isinstance(entries, list):
            for entry in entries:
                if isinstance(entry, dict) and isinstance(entry.get("file"), str):
                    entry["file"] = str((base / entry["file"]).resolve())
    return data


def apply_temperature_fields(world, fields: Sequence[Any]):
    """The world with the file's temperature fields added to its temperature stimulus.

    Parameters
    ----------
    world : gelbots.lattice.World
    fields : sequence of config.TemperatureFieldConfig
        Validated entries.

    Returns
    -------
    gelbots.lattice.World

    Raises
    ------
    GelbotsInputError
        If an array file cannot be read or does not match the gels' element shapes.
    """
    from gelbots.stimuli import profiles

    if not fields:
        return world
    built = []
    for entry in fields:
        if isinstance(entry, GradientField):
            profile = profiles.gradient(entry.gradient, entry.origin)
        elif isinstance(entry, BandField):
            profile = profiles.band(
                entry.axis,
                entry.position,
                entry.speed,
                entry.width,
                entry.amplitude,
                entry.edge,
                None if entry.bounds is None else tuple(entry.bounds),
                entry.motion,
            )
        elif isinstance(entry, SpotField):
            profile = profiles.spot(
                entry.centre,
                entry.velocity,
                entry.radius,
                entry.amplitude,
                entry.edge,
                None if entry.bounds is None else tuple(entry.bounds),
                entry.motion,
            )
        else:
            arrays = profiles.load_element_arrays(entry.file, [g.name for g in world.gels])
            profile = profiles.element_array(arrays, [g.shape for g in world.gels])
        built.append(profiles.timed(profile, entry.start, entry.ramp, entry.stop))
    temperature = world.temperature
    return world.with_stimulus(
        "temperature", temperature.with_profiles((*temperature.profiles, *built))
    )


def check_light(config: ScenarioConfig) -> None:
    """Cross-checks of the ``[light]`` table: the sources protocol steps set exist, region
    sources name regions, and patterns lie in the plane the light crosses."""
    light = config.light
    names = light.source_names() if light is not None else []
    for path, source in config.resolved_protocol().light_references():
        rule(light is not None, f"{path}: the file has no [light] table with sources")
        rule(
            source in names,
            f"{path}: unknown light source {source!r}; sources are " + ", ".join(names),
        )
    if light is None:
        return
    regions = config.region_names()
    beam = int(np.argmax(np.abs(light.direction)))
    for i, source in enumerate(light.sources):
        where = f"light.sources.{i}"
        if isinstance(source, RegionLight):
            for region in source.regions:
                rule(
                    region in regions,
                    f"{where}.regions: unknown region {region!r}; regions are "
                    + ", ".join(regions),
                )
        elif isinstance(source, BandLight):
            rule(
                "xyz".index(source.axis) != beam,
                f"{where}.axis = {source.axis!r} runs along the light; use an axis of the "
                "plane it crosses",
            )
        elif isinstance(source, SpotLight):
            rule(beam == 2, f"{where}: a light spot moves in the x-y plane: light along z only")


def check_chemistry(config: ScenarioConfig) -> None:
    """Cross-checks of the ``[chemistry]`` table: catalyst, feed and signal regions exist, the
    faces whose reagent protocol steps switch hold a value (not "no_flux"), and the regions
    protocol steps feed exist."""
    chemistry = config.chemistry
    protocol = config.resolved_protocol()
    regions = config.region_names()
    for path, face in protocol.reagent_references():
        rule(chemistry is not None, f"{path}: the file has no [chemistry] table")
        rule(
            chemistry.face(face).reagent != "no_flux",
            f"{path}: face {face!r} lets no reagent through (chemistry.faces.{face}.reagent = "
            '"no_flux"); give it a held value to switch',
        )
    for path, region in protocol.feed_references():
        rule(chemistry is not None, f"{path}: the file has no [chemistry] table to feed")
        rule(
            region in regions,
            f"{path}: unknown region {region!r}; regions are "
            + ", ".join(repr(r) for r in regions),
        )
    if chemistry is None:
        return
    named = [("catalyst", chemistry.catalyst), ("feed", chemistry.feed)]
    if chemistry.signal is not None:
        named.append(("signal.release", chemistry.signal.release))
    for key, table in named:
        for region in table:
            rule(
                region in regions,
                f"chemistry.{key}: unknown region {region!r}; regions are "
                + ", ".join(repr(r) for r in regions),
            )


def _transfer(value) -> tuple[float, float]:
    """(outside value, resistance) of a reagent or signal face: a held value, or no flux."""
    return (0.0, math.inf) if value == "no_flux" else (float(value), 0.0)


def _heat_transfer(heat) -> tuple[float, float]:
    """(theta outside, resistance) of a heat face: bath, insulated or a transfer coefficient."""
    if heat == "bath":
        return 0.0, 0.0
    if heat == "insulated":
        return 0.0, math.inf
    return 0.0, 1.0 / float(heat)


def _check_gels_in_box(world, positions, chemistry) -> None:
    lower, upper, spacing = chemistry.lower, chemistry.upper, chemistry.spacing()
    for gel, x in zip(world.gels, positions, strict=True):
        nodes = np.asarray(x)[:, np.asarray(gel.node_mask)]
        low, high = nodes.min(axis=1), nodes.max(axis=1)
        for axis, name in enumerate("xyz"):
            if low[axis] < lower[axis] or high[axis] > upper[axis]:
                raise GelbotsInputError(
                    f"chemistry: gel {gel.name!r} spans {name} = [{low[axis]:g}, "
                    f"{high[axis]:g}] Δ0, outside the box [{lower[axis]:g}, {upper[axis]:g}]"
                )
            if high[axis] - low[axis] < 2.0 * spacing[axis]:
                raise GelbotsInputError(
                    f"chemistry: cells of {spacing[axis]:g} Δ0 along {name} are too coarse "
                    f"for gel {gel.name!r} ({high[axis] - low[axis]:g} Δ0 across): use at "
                    "least 2 cells across every gel"
                )


def _per_region(world, table: dict, default: float) -> list:
    """Per gel, the value of every element's region in ``table`` (``default`` elsewhere)."""
    values = np.array([table.get(name, default) for name in world.region_names], dtype=float)
    return [values[np.asarray(index)] for index in world.region_index]


def apply_chemistry(world, chemistry, positions):
    """The world with the ``[chemistry]`` table's stimulus (unchanged without one).

    Parameters
    ----------
    world : gelbots.lattice.World
    chemistry : config.ChemistryConfig or None
    positions : sequence of arrays (3, Nx+1, Ny+1, Nz+1)
        Start node positions per gel, Δ0 (checked to lie in the box).

    Raises
    ------
    GelbotsInputError
        If a gel reaches outside the box or spans fewer than 2 cells along an axis.
    """
    import jax.numpy as jnp

    from gelbots.solution import SolutionBox
    from gelbots.stimuli.chemistry import CHEMISTRY, chemistry_stimulus, face_conditions

    if chemistry is None:
        return world
    _check_gels_in_box(world, positions, chemistry)
    box = SolutionBox(
        jnp.asarray(chemistry.lower, dtype=float),
        jnp.asarray(chemistry.spacing(), dtype=float),
        tuple(chemistry.cells),
    )
    faces = [chemistry.face(name) for name in FACES]
    signal = chemistry.signal
    stimulus = chemistry_stimulus(
        box,
        world,
        reagent_faces=face_conditions([_transfer(f.reagent) for f in faces]),
        heat_faces=face_conditions([_heat_transfer(f.heat) for f in faces]),
        signal_faces=face_conditions([_transfer(f.signal) for f in faces]),
        loading=_per_region(world, chemistry.catalyst, 1.0),
        release=None if signal is None else _per_region(world, signal.release, 0.0),
        feed=chemistry.feed,
        diffusivity=chemistry.diffusivity,
        thermal_diffusivity=chemistry.thermal_diffusivity,
        rate=chemistry.rate,
        activation_energy=chemistry.activation_energy,
        reference_temperature=chemistry.reference_temperature,
        heat_rise=chemistry.heat_rise,
        signal_diffusivity=chemistry.diffusivity if signal is None else signal.diffusivity,
        signal_decay=0.0 if signal is None else signal.decay,
        chi_signal=0.0 if signal is None else signal.chi,
        initial_reagent=chemistry.initial_reagent,
        interval=chemistry.interval,
        max_interval=chemistry.max_interval,
        change_tol=chemistry.change_tol,
    )
    return world.with_stimulus(CHEMISTRY, stimulus)


def plate_contact(plates, bottom_z: float, top_z: float | None):
    """The plates of a ``[plates]`` table at the given heights (its friction and contact band).

    Parameters
    ----------
    plates : config.PlatesConfig
    bottom_z, top_z : float, float or None
        Heights of the bottom and top plate, Δ0 (top None: no top plate).

    Returns
    -------
    gelbots.contact.Plates
    """
    from gelbots import contact

    return contact.Plates(
        bottom_z=bottom_z,
        top_z=top_z,
        friction=plates.friction,
        law=plates.law,
        v_eps=plates.v_eps,
        tolerance=plates.tolerance,
        top_friction=plates.top_friction,
    )


def apply_light(world, light):
    """The world with the ``[light]`` table's light stimulus (unchanged without one).

    Parameters
    ----------
    world : gelbots.lattice.World
    light : config.LightConfig or None

    Returns
    -------
    gelbots.lattice.World

    Raises
    ------
    GelbotsInputError
        If a photomask file is missing, unreadable or not 2-D.
    """
    from gelbots.physics.light import PhotoParameters
    from gelbots.stimuli import profiles
    from gelbots.stimuli.light import (
        LIGHT,
        RegionPattern,
        Uniform,
        beam_axis,
        light_stimulus,
        load_photomask,
        photomask,
    )

    if light is None:
        return world
    _, beam, _ = beam_axis(light.direction)
    plane = tuple(a for a in range(3) if a != beam)
    built = []
    for name, entry in zip(light.source_names(), light.sources, strict=True):
        if isinstance(entry, UniformLight):
            pattern = Uniform()
        elif isinstance(entry, MaskLight):
            image = load_photomask(entry.file)
            pattern = photomask(image, entry.lower, entry.upper, plane)
        elif isinstance(entry, BandLight):
            bounds = None if entry.bounds is None else tuple(entry.bounds)
            pattern = profiles.band(
                entry.axis,
                entry.position,
                entry.speed,
                entry.width,
                1.0,
                entry.edge,
                bounds,
                entry.motion,
            )
        elif isinstance(entry, SpotLight):
            bounds = None if entry.bounds is None else tuple(entry.bounds)
            pattern = profiles.spot(
                entry.centre, entry.velocity, entry.radius, 1.0, entry.edge, bounds, entry.motion
            )
        else:
            pattern = RegionPattern(tuple(world.region_names.index(r) for r in entry.regions))
        timed = profiles.timed(pattern, entry.start, entry.ramp, entry.stop)
        built.append((name, timed, entry.intensity))
    parameters = PhotoParameters(light.k_light, light.k_dark, light.chi_sp, light.absorbance)
    stimulus = light_stimulus(built, parameters, light.direction, light.attenuation)
    return world.with_stimulus(LIGHT, stimulus)


# ---------------------------------------------------------------------------------------------
# Series readers and the stretch figure


def read_series(series_path: Path) -> tuple[np.ndarray, list]:
    """Frame times (τ0) and, per frame, the frame of every gel of a series file."""
    frames = read_frames(series_path)
    return np.array([frame.time for frame in frames]), [frame.gels for frame in frames]


def mean_stretch(volume, mask) -> float:
    """Mean V^(1/3) over the active elements of one gel frame."""
    return float(np.mean(np.cbrt(np.asarray(volume)[np.asarray(mask)])))


def region_means(world, gel_frames, value) -> dict[str, float]:
    """Mean over the elements of every world region in one frame of ``value(frame)`` (an
    element array (Nx, Ny, Nz) of a gel's frame)."""
    out = {}
    for name_index, name in enumerate(world.region_names):
        values = [
            value(frame)[frame.mask & (np.asarray(index) == name_index)]
            for frame, index in zip(gel_frames, world.region_index, strict=True)
        ]
        out[name] = float(np.mean(np.concatenate(values)))
    return out


def region_stretch(world, gel_frames) -> dict[str, float]:
    """Mean V^(1/3) of every world region in one frame."""
    return region_means(world, gel_frames, lambda frame: np.cbrt(frame.element_fields["volume"]))


def heating_history(world, frames) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The reaction's heating theta (K) over a run's frames: the mean over every active
    element (F,) and per region (F,) (:data:`gelbots.physics.chemistry.HEATING`)."""
    from gelbots.physics.chemistry import HEATING

    mean = np.array(
        [
            np.mean(np.concatenate([f.element_fields[HEATING][f.mask] for f in gel_frames]))
            for gel_frames in frames
        ]
    )
    regions = [region_means(world, g, lambda f: f.element_fields[HEATING]) for g in frames]
    return mean, {name: np.array([r[name] for r in regions]) for name in world.region_names}


#: Smallest swing of theta that counts as a reversal in the summary's classification, K.
HEATING_SWING = 0.1


def chemistry_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict:
    """With a [chemistry] box: ``heating``, what the gels' mean heating theta(t) did
    (:func:`gelbots.analysis.heating_behaviour` with reversals of :data:`HEATING_SWING` K and
    two full cycles for an oscillation) and theta of every region at the end (``regions``,
    K), and ``heating_final`` (the mean theta at the end, K); {} without a box. The
    classification is that of a free response: under protocol steps that switch a supply,
    theta follows the steps."""
    from gelbots.analysis import heating_behaviour

    if config.chemistry is None or not data.frames:
        return {}
    mean, regions = heating_history(built.world, data.frames)
    behaviour = heating_behaviour(data.times, mean, amplitude=HEATING_SWING)
    behaviour["regions"] = {name: float(curve[-1]) for name, curve in regions.items()}
    return {"heating": behaviour, "heating_final": behaviour["final"]}


def chemistry_figure(config: ScenarioConfig, built: Built, data: RunData, summary, centroid=None):
    """``chemistry.png`` (:func:`gelbots.plotting.chemistry.plot_chemistry`): theta and stretch
    of every region against time over the steps (``centroid``: a bot's centroid x per frame,
    a panel on top), titled with what theta(t) did in a run of one step; [] without a box."""
    from gelbots.plotting.chemistry import plot_chemistry

    if config.chemistry is None or not data.frames:
        return []
    _, heating = heating_history(built.world, data.frames)
    stretch = [region_stretch(built.world, g) for g in data.frames]
    behaviour = summary["heating"]
    note = None  # with several steps theta follows the protocol (e.g. a switched supply)
    if len(data.steps) == 1:
        note = (
            f"mean θ: {behaviour['behaviour']}, {behaviour['final']:.3g} K at the end "
            f"({behaviour['cycles']} cycles of ≥ {HEATING_SWING:g} K)"
        )
    return [
        plot_chemistry(
            data.run_dir / "chemistry.png",
            data.times,
            heating,
            {name: np.array([s[name] for s in stretch]) for name in built.world.region_names},
            centroid_x=centroid,
            steps=data.steps,
            title=config.title,
            note=note,
        )
    ]


def stretch_figure(config: ScenarioConfig, built: Built, data: RunData, references=None):
    """``stretch.png``: mean V^(1/3) of every region against time (``references``: dashed
    levels by label)."""
    from gelbots.plotting.timeseries import plot_stretch_history

    curves = {name: [] for name in built.world.region_names}
    for gel_frames in data.frames:
        for name, value in region_stretch(built.world, gel_frames).items():
            curves[name].append(value)
    return [
        plot_stretch_history(
            data.run_dir / "stretch.png",
            data.times,
            {name: np.asarray(v) for name, v in curves.items()},
            references=references or {},
            seconds_per_tau0=config.outputs.seconds_per_tau0,
            title=config.title,
        )
    ]


def field_figure(config: ScenarioConfig, built: Built, data: RunData, frames: int = 5):
    """``fields.png``: element temperature (and light intensity, with [light]) and stretch
    against position along the first band's axis (else x), at ``frames`` times spread over the
    run; [] without temperature fields or light."""
    from gelbots.plotting.fields import FieldProfile, plot_field_profiles

    if not (config.temperature_fields or config.light) or not data.frames:
        return []
    bands = [f for f in config.temperature_fields if isinstance(f, BandField)]
    if config.light is not None:
        bands += [s for s in config.light.sources if isinstance(s, BandLight)]
    axis = bands[0].axis if bands else "x"
    index = "xyz".index(axis)
    chosen = np.unique(np.linspace(0, len(data.frames) - 1, frames).round().astype(int))
    profiles = []
    for k in chosen:
        position, temperature, stretch, light = [], [], [], []
        for frame in data.frames[k]:
            x = frame.positions[index]
            centre = (
                sum(
                    x[a : x.shape[0] - 1 + a, b : x.shape[1] - 1 + b, c : x.shape[2] - 1 + c]
                    for a in (0, 1)
                    for b in (0, 1)
                    for c in (0, 1)
                )
                / 8.0
            )
            position.append(centre[frame.mask])
            temperature.append(frame.element_fields["temperature"][frame.mask])
            stretch.append(np.cbrt(frame.element_fields["volume"][frame.mask]))
            if "light" in frame.element_fields:
                light.append(frame.element_fields["light"][frame.mask])
        profiles.append(
            FieldProfile(
                float(data.times[k]),
                np.concatenate(position),
                np.concatenate(temperature),
                np.concatenate(stretch),
                np.concatenate(light) if light else None,
            )
        )
    path = data.run_dir / "fields.png"
    return [plot_field_profiles(path, profiles, axis=axis, title=config.title)]


__all__ = [
    "anchor_field_files",
    "apply_chemistry",
    "apply_light",
    "apply_temperature_fields",
    "check_chemistry",
    "chemistry_figure",
    "chemistry_metrics",
    "check_light",
    "field_figure",
    "Built",
    "RunData",
    "ScenarioPlugin",
    "ScenarioTable",
    "WorldParts",
    "apply_boundaries",
    "check_boundaries",
    "mean_stretch",
    "read_series",
    "heating_history",
    "region_means",
    "region_stretch",
    "stretch_figure",
]
