"""The ``swarm`` scenario kind: several gel bots and passive gels between one pair of plates.

Every bot of ``[[scenario.bots]]`` is the three-block bot of :mod:`.gelbot` (its own design:
block sizes, loops, gel), a gel of its own named after it, with regions ``<bot>.L``,
``<bot>.M``, ``<bot>.R``; it stands at ``position`` (x, y of its lower-left corner, Δ0), faces
``direction`` (+x or −x: a −x bot walks the mirrored gait) and walks the file's walking gait
(``gait = "walking"``) or is passive (``gait = "none"``). Every ``[[scenario.cargo]]`` entry is
a passive box of plain gel (region = its name). All gels share the plates (bottom at z = 0,
the top from [plates], ``gap = "rule"``: the gelbot's rule for the first bot) and repel each
other sterically (docs/model.md §5; the pairs pruned in the compiled step,
:mod:`gelbots.repulsion`).

Protocols: ``[protocol] gait = "walking"`` drives every walking bot in step (the gait's L, M, R
become each walking bot's blocks; its first step also sets every passive region hot); a steps
protocol addresses blocks by name (``temperatures = { "bot2.M" = 15 }``) or sets everything at
once (``temperature = 15``) with ``[[temperature_fields]]`` (a travelling warm band) doing the
driving. The start state is every gel's reference scaled by its free-swelling stretch at
``hot`` (the collapsed branch), centred in the gap, as the gelbot kind does.

Summary (:func:`swarm_metrics`): per-bot strides and trajectories, the contact force between
every pair of gels at every frame (the signals by which bots "talk"), the smallest gap
between gels over the run. Figures: ``trajectories.png``, ``contact_forces.png``,
``swarm.gif`` (top and side view). Units:
lengths in Δ0, time in τ0, temperatures in °C, forces in (kT/v0) Δ0².
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from itertools import combinations
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from gelbots.config import (
    BandField,
    BandLight,
    GaitTemperatures,
    Name,
    PlatesConfig,
    PositiveFloat,
    Size3,
    StrictModel,
    WalkingProtocol,
    rule,
)
from gelbots.scenarios.base import ScenarioPlugin, ScenarioTable, WorldParts, plate_contact
from gelbots.scenarios.gelbot import BLOCKS, FRICTION, GelBotBody, walking_defaults

if TYPE_CHECKING:
    from gelbots.scenarios.registry import ScenarioConfig

#: The largest gap between glued faces at the start, Δ0.
MAX_GLUE_GAP = 0.5
#: The shortest length over which glued faces must lie side by side at the start, Δ0.
MIN_GLUE_OVERLAP = 1.0
#: The summary keys a swarm file may choose as its headline.
HEADLINES = (
    "stride_mean",
    "speed_mean",
    "peak_contact_force",
    "min_gap",
    "last_bot_displacement",
    "cargo_displacement",
)


class SwarmBot(GelBotBody):
    """One bot of a swarm: the gelbot's blocks and gel, and where it stands and walks."""

    name: Name = Field(description="Gel name; its regions are <name>.L, <name>.M, <name>.R.")
    position: list[float] = Field(
        [0.0, 0.0],
        min_length=2,
        max_length=2,
        description="x, y of the bot's lower-left corner at the start, Δ0.",
    )
    direction: Literal["+x", "-x"] = Field("+x", description="Way it walks (-x: mirrored gait).")
    gait: Literal["walking", "none"] = Field(
        "walking", description="Walk the file's walking gait, or stay passive."
    )


class SwarmCargo(StrictModel):
    """A passive box of plain gel (a cargo block, an obstacle, a wall)."""

    name: Name = Field(description="Gel and region name.")
    size: Size3 = Field([4, 4, 4], description="Elements (x, y, z).")
    position: list[float] = Field(
        [0.0, 0.0], min_length=2, max_length=2, description="x, y of its lower-left corner, Δ0."
    )
    phi0: float = Field(0.2, gt=0, lt=1, description="As-prepared polymer fraction.")
    c0: PositiveFloat = Field(1e-3, description="Strand density c0 v0.")
    n: float = Field(4.0, gt=1, allow_inf_nan=False, description="Kuhn segments, > 1.")
    temperature: float | None = Field(
        None,
        description="Held at this temperature by the walking gait, °C (default: the gait's "
        "hot: collapsed, free of the plates; at cold it swells, presses on both plates and "
        "grips them as an anchored foot does). A steps protocol sets it as any region.",
    )


class SwarmBridge(StrictModel):
    """A glued interface: a face of one gel glued to the facing face of another.

    Springs between the facing surface nodes (:mod:`gelbots.glue`); the pair does not repel.
    """

    gels: list[Name] = Field(
        min_length=2, max_length=2, description="The two gels (bot or cargo names)."
    )
    face: Literal["x+", "x-", "y+", "y-"] = Field(
        "x+", description="The first gel's face; the second's opposite face is glued to it."
    )
    stiffness: PositiveFloat = Field(
        1e-2,
        description="k_g of every bond between facing nodes, (kT/v0) Δ0 (1e-2: about a "
        "lattice element's own stiffness at c0 v0 = 1e-3).",
    )


class SwarmScenario(GaitTemperatures, ScenarioTable):
    """Several gel bots and passive boxes between shared plates (docs/swarm.md).

    Summary: per-bot strides, the contact force per pair of gels, the smallest gap.

    The gels are generated (leave [[gels]] and [materials] out). ``cold`` and ``hot`` set the
    gap rule and the start state when the protocol is not the walking gait (they are ignored
    with the walking gait, whose own temperatures are used).
    """

    kind: Literal["swarm"] = "swarm"
    bots: list[SwarmBot] = Field(min_length=1, description="The bots.")
    cargo: list[SwarmCargo] = Field([], description="Passive boxes.")
    bridges: list[SwarmBridge] = Field([], description="Glued interfaces between gels.")
    headline: Literal[HEADLINES] = Field(
        "stride_mean", description="The summary key reported as the run's headline."
    )
    generated_tables: ClassVar[frozenset[str]] = frozenset({"materials", "gels"})
    reference_tables: ClassVar[tuple] = (
        ("[[scenario.bots]]", SwarmBot),
        ("[[scenario.cargo]]", SwarmCargo),
        ("[[scenario.bridges]]", SwarmBridge),
    )

    @model_validator(mode="after")
    def _unique_names(self) -> SwarmScenario:
        names = self.gel_names(None)
        rule(len(set(names)) == len(names), f"bots, cargo: names must be unique, got {names}")
        glued = set()
        for i, bridge in enumerate(self.bridges):
            a, b = bridge.gels
            for name in (a, b):
                rule(
                    name in names,
                    f"bridges.{i}.gels: no bot or cargo {name!r} (there are {names})",
                )
            rule(a != b, f"bridges.{i}.gels: a gel cannot be glued to itself ({a!r})")
            rule(
                frozenset((a, b)) not in glued,
                f"bridges.{i}.gels: {a!r} and {b!r} are glued twice",
            )
            glued.add(frozenset((a, b)))
        return self

    def temperatures(self, config: ScenarioConfig) -> GaitTemperatures:
        """The gait's cold and hot (walking protocol), else this table's."""
        protocol = config.resolved_protocol()
        return protocol if isinstance(protocol, WalkingProtocol) else self

    def check(self, config: ScenarioConfig) -> None:
        """No [[gels]] or [materials]; the saddle/Gaussian chain models; a temperature gait;
        plates with the bottom at z = 0; bands that travel (+x); every gel between the plates
        and no two overlapping at the start."""
        rule(not config.gels, "gels: leave [[gels]] out with scenario.kind = 'swarm'")
        rule(
            "materials" not in config.model_fields_set,
            "materials: leave [materials] out with scenario.kind = 'swarm' (set the gels in "
            "[[scenario.bots]] and [[scenario.cargo]])",
        )
        rule(
            config.model.density == "saddle" and config.model.closure == "gaussian",
            "model: scenario.kind = 'swarm' uses density = 'saddle', closure = 'gaussian'",
        )
        protocol = config.resolved_protocol()
        rule(
            getattr(protocol, "driver", "temperature") == "temperature",
            "protocol.driver: a swarm walks by temperature (light gait not supported)",
        )
        for i, box in enumerate(self.cargo):
            rule(
                box.temperature is None or isinstance(protocol, WalkingProtocol),
                f"scenario.cargo.{i}.temperature: only the walking gait holds a cargo's "
                f"temperature; a steps protocol sets the region {box.name!r} itself",
            )
        bands = [
            (f"temperature_fields.{i}", field)
            for i, field in enumerate(config.temperature_fields)
            if isinstance(field, BandField)
        ]
        if config.light is not None:
            bands += [
                (f"light.sources.{i}", source)
                for i, source in enumerate(config.light.sources)
                if isinstance(source, BandLight)
            ]
        for where, band in bands:  # warm or lit: the band walks the bots it passes
            rule(
                band.speed > 0.0,
                f"{where}.speed: a swarm's band must travel along +x (speed > 0), "
                f"got {band.speed!r}",
            )
        plates = config.plates
        if plates is not None:
            rule(plates.bottom == 0.0, "plates.bottom: must be 0 for a swarm")
        layout = swarm_layout(config)
        for gel in layout.gels:
            rule(
                layout.gap is None or gel.height <= layout.gap,
                f"scenario.{gel.where}: {gel.name!r} is {gel.height:.4g} Δ0 tall at the start "
                f"but the plates are {layout.gap} Δ0 apart; it must fit between the plates",
            )
        placed = {gel.name: gel for gel in layout.gels}
        for i, bridge in enumerate(self.bridges):
            a, b = (placed[name] for name in bridge.gels)
            gap, overlap = a.facing(b, bridge.face)
            rule(
                -1e-9 <= gap <= MAX_GLUE_GAP and overlap >= MIN_GLUE_OVERLAP,
                f"scenario.bridges.{i}: the {bridge.face} face of {a.name!r} must touch "
                f"{b.name!r} at the start (gap {gap:.4g} Δ0, side by side over {overlap:.4g} "
                f"Δ0; allowed: gap 0-{MAX_GLUE_GAP}, at least {MIN_GLUE_OVERLAP} Δ0 side by side)",
            )
        for a, b in combinations(layout.gels, 2):
            rule(
                not a.overlaps(b),
                f"scenario.{b.where}: {b.name!r} overlaps {a.name!r} at the start "
                f"(x {b.x[0]:.4g}..{b.x[1]:.4g}, y {b.y[0]:.4g}..{b.y[1]:.4g} against "
                f"x {a.x[0]:.4g}..{a.x[1]:.4g}, y {a.y[0]:.4g}..{a.y[1]:.4g})",
            )

    def region_names(self, config: ScenarioConfig) -> list[str]:
        """Every bot's <name>.L, .M, .R, then every cargo's name."""
        return [f"{b.name}.{block}" for b in self.bots for block in BLOCKS] + [
            c.name for c in self.cargo
        ]

    def gel_names(self, config: ScenarioConfig | None) -> list[str]:
        """The bots, then the cargo."""
        return [b.name for b in self.bots] + [c.name for c in self.cargo]

    def gel_grids(self, config: ScenarioConfig) -> list[tuple[int, int, int]]:
        """Every bot's grid, then every box."""
        return [b.grid_shape() for b in self.bots] + [tuple(c.size) for c in self.cargo]

    def describe_gels(self, config: ScenarioConfig) -> str:
        """Bots and passive boxes."""
        return f"{len(self.bots)} generated bot(s), {len(self.cargo)} passive box(es)"

    def default_protocol(self) -> WalkingProtocol:
        """The walking gait with its defaults."""
        return WalkingProtocol()

    def resolved_changes(self, config: ScenarioConfig) -> dict[str, Any]:
        """The gelbot's defaults (:func:`gelbots.scenarios.gelbot.walking_defaults`)."""
        return walking_defaults(config)

    def protocol_regions(self, config: ScenarioConfig) -> list[tuple[str, str]]:
        """The regions a steps protocol names (the walking gait is expanded to the bots)."""
        protocol = config.resolved_protocol()
        return [] if isinstance(protocol, WalkingProtocol) else protocol.region_references()

    def protocol(self, config: ScenarioConfig):
        """A steps protocol over the regions, or the walking gait for every walking bot."""
        protocol = config.resolved_protocol()
        regions = config.region_names()
        if not isinstance(protocol, WalkingProtocol):
            return protocol.to_protocol(regions)
        return swarm_gait(protocol.to_protocol(regions), self, protocol.hot)


def swarm_gait(gait, table: SwarmScenario, hot: float):
    """The walking gait (regions L, M, R) for every walking bot of a swarm.

    Each step's L, M, R temperatures go to every walking bot's blocks (L <-> R for a bot
    facing −x); the first step also sets every passive region (passive bots, cargo) to
    ``hot`` (a cargo to its own ``temperature`` when it has one), where they stay.

    Parameters
    ----------
    gait : gelbots.protocol.Protocol
        :func:`gelbots.protocol.walking_gait` (possibly mirrored).
    table : SwarmScenario
    hot : float
        Temperature of the passive regions, °C.

    Returns
    -------
    gelbots.protocol.Protocol
        Regions: every bot's blocks, then the cargo.
    """
    from gelbots.protocol import Protocol

    mirror = {"L": "R", "M": "M", "R": "L"}
    walking = [b for b in table.bots if b.gait == "walking"]
    regions = tuple(table.region_names(None))
    passive = [r for r in regions if not any(r.startswith(f"{b.name}.") for b in walking)]
    held = dict.fromkeys(passive, hot)
    held.update({c.name: c.temperature for c in table.cargo if c.temperature is not None})

    def for_bots(step, first: bool):
        temperatures = {
            f"{bot.name}.{block if bot.direction == '+x' else mirror[block]}": value
            for bot in walking
            for block, value in step.temperatures.items()
        }
        if first:
            temperatures.update(held)
        return replace(step, temperatures=temperatures)

    initial = tuple(for_bots(s, i == 0) for i, s in enumerate(gait.initial))
    cycle = tuple(for_bots(s, False) for s in gait.cycle)
    return Protocol(regions=regions, initial=initial, cycle=cycle, cycles=gait.cycles)


# ---------------------------------------------------------------------------------------------
# Geometry at the start (validation and building share it)


@dataclass(frozen=True)
class PlacedGel:
    """One gel of a swarm at the start: its footprint and height.

    Attributes
    ----------
    name : str
    where : str
        Its key path in [scenario] ("bots.0", "cargo.1").
    x, y : tuple of float
        Extent (low, high) of its footprint, Δ0.
    height : float
        Its height, Δ0.
    stretch : float
        Start stretch (free-swelling at hot, collapsed branch; the end blocks' for a bot).
    """

    name: str
    where: str
    x: tuple[float, float]
    y: tuple[float, float]
    height: float
    stretch: float

    def facing(self, other: PlacedGel, face: str) -> tuple[float, float]:
        """The gap from this gel's ``face`` (``"x+"``, ...) to ``other`` along the face's
        axis, and the length over which the two footprints lie side by side across it, Δ0."""
        along, across = (self.x, other.x), (self.y, other.y)
        if face[0] == "y":
            along, across = across, along
        (lo, hi), (other_lo, other_hi) = along
        gap = other_lo - hi if face[1] == "+" else lo - other_hi
        overlap = min(across[0][1], across[1][1]) - max(across[0][0], across[1][0])
        return gap, overlap

    def overlaps(self, other: PlacedGel) -> bool:
        """Whether the two footprints share area."""
        return (
            self.x[0] < other.x[1]
            and other.x[0] < self.x[1]
            and self.y[0] < other.y[1]
            and other.y[0] < self.y[1]
        )


@dataclass(frozen=True)
class SwarmLayout:
    """The designs, start stretches and plate gap of a swarm file.

    Attributes
    ----------
    designs : list of GelBotDesign
        One per bot.
    stretch_hot : list of dict
        Free-swelling stretch of every block of every bot at hot.
    gels : list of PlacedGel
        Bots, then cargo.
    gap : float or None
        Plate gap H, Δ0 (None: no top plate).
    """

    designs: list
    stretch_hot: list
    gels: list
    gap: float | None


def swarm_layout(config: ScenarioConfig) -> SwarmLayout:
    """Designs, start stretches and footprints of a swarm file's gels, and the plate gap."""
    from gelbots.equilibrium import free_swelling_stretch
    from gelbots.physics.material import GelMaterial
    from gelbots.scenarios.gelbot import block_stretches, file_design, gap_rule

    table: SwarmScenario = config.scenario
    gait = table.temperatures(config)
    plates = config.plates or PlatesConfig(gap="rule", friction=FRICTION)
    designs, hot_stretches, gels = [], [], []
    for i, bot in enumerate(table.bots):
        body = bot.model_dump(exclude={"name", "position", "direction", "gait"})
        design = file_design(body, gait, plates, config.model.strand)
        hot, cold = block_stretches(design)
        designs.append(design)
        hot_stretches.append(hot)
        if i == 0:
            first = (design, hot["L"], cold["L"])
        size = np.asarray(bot.grid_shape(), dtype=float) * hot["L"]
        gels.append(_placed(bot.name, f"bots.{i}", bot.position, size, hot["L"]))
    for i, box in enumerate(table.cargo):
        material = GelMaterial(phi0=box.phi0, c0=box.c0, n=box.n, strand_model=config.model.strand)
        stretch = free_swelling_stretch(material, gait.hot, branch="collapsed")
        size = np.asarray(box.size, dtype=float) * stretch
        gels.append(_placed(box.name, f"cargo.{i}", box.position, size, stretch))
    if plates.gap == "rule":
        gap = gap_rule(*first)
    else:
        top = plates.top_z()
        gap = None if top is None else top - plates.bottom
    return SwarmLayout(designs, hot_stretches, gels, gap)


def _placed(name, where, position, size, stretch) -> PlacedGel:
    x0, y0 = (float(v) for v in position)
    return PlacedGel(
        name, where, (x0, x0 + size[0]), (y0, y0 + size[1]), float(size[2]), float(stretch)
    )


# ---------------------------------------------------------------------------------------------
# Building


@dataclass(frozen=True)
class SwarmInfo:
    """What :func:`build_swarm` derived (for the metrics and figures).

    Attributes
    ----------
    names : tuple of str
        Gel names (bots, then cargo), world order.
    bots : tuple of int
        World index of every bot.
    walking : tuple of bool
        Whether each bot walks the gait.
    layouts : tuple of GelLayout
        Every gel's mask and regions (a bot's L, M, R; a box's one), world order, for
        :mod:`gelbots.analysis`.
    surfaces : tuple of GelSurface
        Every gel's boundary (contact forces and gaps).
    repulsion : RepulsionParams or None
        The law between gels (None: repulsion disabled).
    glued : frozenset of (int, int)
        World indices (a < b) of the glued pairs (they do not repel).
    bonds : GlueBonds or None
        The glue between them (:mod:`gelbots.glue`; None without bridges).
    bottom_z, top_z : float or None
        Plate heights, Δ0.
    """

    names: tuple
    bots: tuple
    walking: tuple
    layouts: tuple
    surfaces: tuple
    repulsion: Any
    glued: frozenset
    bonds: Any
    bottom_z: float | None
    top_z: float | None


def build_swarm(config: ScenarioConfig, protocol) -> WorldParts:
    """World, start positions, plates and :class:`SwarmInfo` of a swarm file."""
    from gelbots import contact, glue, lattice, repulsion
    from gelbots.physics.material import GelMaterial
    from gelbots.protocol import step_schedule
    from gelbots.scenarios.gelbot import bot_gel, initial_positions

    table: SwarmScenario = config.scenario
    layout = swarm_layout(config)
    bottom_z = 0.0
    top_z = None if layout.gap is None else bottom_z + layout.gap
    gap = layout.gap if layout.gap is not None else 0.0
    gels, positions, layouts = [], [], []
    for bot, design, placed in zip(table.bots, layout.designs, layout.gels, strict=False):
        gel = bot_gel(design, name=bot.name, prefix=f"{bot.name}.")
        gels.append(gel)
        layouts.append(_layout(gel, BLOCKS))
        positions.append(
            _shifted(initial_positions(gel, placed.stretch, bottom_z, top_z, gap), placed)
        )
    for box, placed in zip(table.cargo, layout.gels[len(table.bots) :], strict=True):
        material = GelMaterial(phi0=box.phi0, c0=box.c0, n=box.n, strand_model=config.model.strand)
        gel = lattice.box(tuple(box.size), material, (0.0, 0.0, 0.0), box.name, box.name)
        gels.append(gel)
        layouts.append(_layout(gel, (box.name,)))
        positions.append(
            _shifted(initial_positions(gel, placed.stretch, bottom_z, top_z, gap), placed)
        )
    plates = plate_contact(config.plates, bottom_z, top_z)
    velocity, project = contact.make_plate_hooks(plates)
    world = lattice.make_world(
        gels,
        step_schedule(next(protocol.steps()), 0.0),
        node_velocity=velocity,
        project=project,
    )
    surfaces = tuple(contact.boundary_surface(np.asarray(g.element_mask)) for g in gels)
    index = {g.name: i for i, g in enumerate(gels)}
    interfaces = [
        (index[bridge.gels[0]], index[bridge.gels[1]], bridge.face, bridge.stiffness)
        for bridge in table.bridges
    ]
    glued = frozenset((min(a, b), max(a, b)) for a, b, _, _ in interfaces)
    terms, params, bonds = [], None, None
    if len(gels) > 1 and config.repulsion.enabled:
        params = contact.RepulsionParams(config.repulsion.cutoff, config.repulsion.strength)
        terms.append(repulsion.make_repulsion_energy(surfaces, params, excluded=glued))
    if interfaces:
        bonds = glue.glue_bonds(gels, positions, interfaces)
        terms.append(glue.make_glue_energy(bonds))
    if terms:
        world = world.with_hooks(extra_energy=glue.combine_energies(terms))
    info = SwarmInfo(
        names=tuple(g.name for g in gels),
        bots=tuple(range(len(table.bots))),
        walking=tuple(b.gait == "walking" for b in table.bots),
        layouts=tuple(layouts),
        surfaces=surfaces,
        repulsion=params,
        glued=glued,
        bonds=bonds,
        bottom_z=bottom_z,
        top_z=top_z,
    )
    return WorldParts(world, positions, plates, info)


def _layout(gel, regions):
    from gelbots import analysis

    return analysis.GelLayout(np.asarray(gel.element_mask), np.asarray(gel.region_id), regions)


def _shifted(positions: np.ndarray, placed: PlacedGel) -> np.ndarray:
    """Start positions moved so that the footprint starts at the gel's position."""
    x = np.array(positions, dtype=float)
    x[0] += placed.x[0] - x[0].min()
    x[1] += placed.y[0] - x[1].min()
    return x


# ---------------------------------------------------------------------------------------------
# Metrics and figures


def _gel_positions(data, g: int) -> np.ndarray:
    return np.nan_to_num(np.stack([frame[g].positions for frame in data.frames]))


def gel_trajectories(built, data) -> np.ndarray:
    """Centroid x of every gel (bots, then cargo) at every frame, shape (G, F), Δ0."""
    from gelbots import analysis

    info: SwarmInfo = built.info
    return np.stack(
        [
            analysis.bot_centroid(_gel_positions(data, g), layout)[:, 0]
            for g, layout in enumerate(info.layouts)
        ]
    )


def bot_trajectories(built, data) -> np.ndarray:
    """Centroid x of every bot at every frame, shape (B, F), Δ0."""
    return gel_trajectories(built, data)[list(built.info.bots)]


#: Frames evaluated at once by :func:`contact_series` (vmapped; the rest in sequence).
CONTACT_FRAMES_PER_BATCH = 16


def contact_series(built, data) -> tuple[list[tuple[int, int]], np.ndarray, float | None]:
    """The force between every pair of gels at every frame and the smallest gap of the run.

    One compiled evaluation over all frames (:meth:`contact_report` of the run's pruned
    repulsion, :mod:`gelbots.repulsion`, batched over frames), skipped (nothing compiled)
    when no two repelling gels' bounding boxes came within the range at any frame (then every
    force is 0 and the gap is that of the boxes, as the report gives); a glued pair's force
    is the glue's (:func:`gelbots.glue.interface_force`).

    Returns
    -------
    pairs : list of (int, int)
        World indices (a, b), a < b.
    forces : ndarray, shape (pairs, F, 3)
        −∂U_ab/∂x_a summed over the nodes of a (x, y, z), (kT/v0) Δ0²; the force on b is
        its negative. 0 where unglued gels are farther apart than the range, and for every
        unglued pair with the repulsion disabled.
    min_gap : float or None
        The smallest signed distance of a boundary node of one gel to another gel's surface
        over every frame, Δ0 (negative: a node inside another gel); at least the range where
        no node came within it (then the gap of the nearest pair's bounding boxes, or the
        range); glued pairs are left out (with the repulsion disabled, the default range
        0.5 Δ0). None with one gel or only glued pairs.
    """
    from gelbots.contact import RepulsionParams
    from gelbots.glue import interface_force
    from gelbots.repulsion import smallest_box_gap

    info: SwarmInfo = built.info
    n = len(info.names)
    pairs = list(combinations(range(n), 2))
    frames = [[np.nan_to_num(gel.positions) for gel in frame] for frame in data.frames]
    params = info.repulsion if info.repulsion is not None else RepulsionParams()
    # padded with the last frame to whole batches: lax.map compiles no remainder batch
    padding = [frames[-1]] * (-len(frames) % CONTACT_FRAMES_PER_BATCH)
    stacked = tuple(np.stack([frame[g] for frame in frames + padding]) for g in range(n))
    forces = np.zeros((len(pairs), len(frames), 3))
    smallest = smallest_box_gap(info.surfaces, stacked, info.glued)
    if smallest < params.cutoff:
        report = _contact_report(tuple(_mask_key(built, g) for g in range(n)), params, info.glued)
        matrix, gaps = (np.asarray(v)[: len(frames)] for v in report(stacked))
        smallest = float(np.min(gaps))
        a, b = (np.array([pair[k] for pair in pairs], dtype=int) for k in (0, 1))
        if info.repulsion is not None and pairs:
            forces = np.moveaxis(matrix[:, a, b], 0, 1)
    for p, pair in enumerate(pairs):
        if pair in info.glued:
            forces[p] = [interface_force(info.bonds, frame, *pair) for frame in frames]
    return pairs, forces, None if np.isinf(smallest) else smallest


def _mask_key(built, g: int) -> tuple:
    mask = np.asarray(built.world.gels[g].element_mask, dtype=bool)
    return mask.shape, mask.tobytes()


@lru_cache(maxsize=16)
def _contact_report(keys: tuple, params, glued: frozenset):
    """The compiled contact report (forces per pair, smallest gap) over a stack of frames, for
    gels given by their element masks ((shape, bytes) keys), shared by the metrics and
    figures of a run and by later runs of the same gels."""
    import jax

    from gelbots.contact import boundary_surface
    from gelbots.repulsion import make_repulsion_energy

    surfaces = tuple(
        boundary_surface(np.frombuffer(data, dtype=bool).reshape(shape)) for shape, data in keys
    )
    report = make_repulsion_energy(surfaces, params, excluded=glued).contact_report
    return jax.jit(lambda frames: jax.lax.map(report, frames, batch_size=CONTACT_FRAMES_PER_BATCH))


def swarm_metrics(config: ScenarioConfig, built, data) -> dict[str, Any]:
    """Per-bot strides and displacement, contact forces per pair, the smallest gap.

    Keys: ``bots`` (per bot: name, walking, stride_per_cycle, stride_mean, speed (the mean
    stride over the mean duration of the cycles it averages, Δ0/τ0; 0 without cycles),
    displacement), ``stride_mean`` and ``speed_mean`` (means over the walking bots), ``last_bot_displacement`` (of the last
    bot), ``cargo`` (per box: name, displacement of its centroid along x),
    ``cargo_displacement`` (their mean; 0 without cargo), ``contact_pairs`` (names "a|b"), ``peak_contact_force`` (largest |F_x| of any pair
    over the run), ``contact_force_peak`` per pair, ``min_gap`` (:func:`contact_series`), and a
    ``warnings`` line when the pruned repulsion's budget overflowed at some frame.
    """
    from gelbots import analysis
    from gelbots.repulsion import pair_budget_overflow

    info: SwarmInfo = built.info
    x = gel_trajectories(built, data)
    durations = analysis.cycle_durations(data.steps)
    used = [c - 1 for c in analysis.mean_stride_cycles(durations.size)]
    cycle_time = float(np.mean(durations[used])) if used else np.inf
    bots = []
    for k, g in enumerate(info.bots):
        strides = analysis.stride_per_cycle(data.times, x[k], data.steps)
        stride = analysis.mean_stride(strides) if len(strides) else 0.0
        bots.append(
            {
                "name": info.names[g],
                "walking": info.walking[k],
                "stride_per_cycle": [float(v) for v in strides],
                "stride_mean": stride,
                "speed": stride / cycle_time,
                "displacement": float(x[k, -1] - x[k, 0]),
            }
        )
    walking = [b for b in bots if b["walking"]]
    cargo = [
        {"name": info.names[g], "displacement": float(x[g, -1] - x[g, 0])}
        for g in range(len(info.bots), len(info.names))
    ]
    pairs, forces, smallest = contact_series(built, data)
    peaks = np.abs(forces[..., 0]).max(axis=1) if forces.size else np.zeros(len(pairs))
    warnings = []
    if info.repulsion is not None:
        for frame in (data.frames[0], data.frames[-1]):
            message = pair_budget_overflow(
                info.surfaces, [gel.positions for gel in frame], info.repulsion, info.glued
            )
            if message:
                warnings.append(f"repulsion budget: {message}")
                break
    return {
        "bots": bots,
        "stride_mean": float(np.mean([b["stride_mean"] for b in walking])) if walking else 0.0,
        "speed_mean": float(np.mean([b["speed"] for b in walking])) if walking else 0.0,
        "last_bot_displacement": bots[-1]["displacement"],
        "cargo": cargo,
        "cargo_displacement": float(np.mean([c["displacement"] for c in cargo])) if cargo else 0.0,
        "contact_pairs": [f"{info.names[a]}|{info.names[b]}" for a, b in pairs],
        "contact_force_peak": [float(v) for v in peaks],
        "peak_contact_force": float(peaks.max()) if peaks.size else 0.0,
        "min_gap": smallest,
        "warnings": warnings,
    }


def swarm_figures(config: ScenarioConfig, built, data, summary) -> list:
    """``trajectories.png`` (every bot's centroid x against time), ``contact_forces.png``
    (|F_x| of every pair against time, a heat map) and ``swarm.gif`` (every gel from above
    and from the side)."""
    from gelbots.plotting.swarm import plot_contact_map, plot_trajectories, write_swarm_animation

    info: SwarmInfo = built.info
    names = [info.names[g] for g in info.bots]
    pairs, forces, _ = contact_series(built, data)
    labels = [f"{info.names[a]}|{info.names[b]}" for a, b in pairs]
    return [
        plot_trajectories(
            data.run_dir / "trajectories.png",
            data.times,
            bot_trajectories(built, data),
            names,
            data.steps,
            config.title,
        ),
        plot_contact_map(
            data.run_dir / "contact_forces.png",
            data.times,
            np.abs(forces[..., 0]),
            labels,
            config.title,
        ),
        write_swarm_animation(
            data.run_dir / "swarm.gif",
            data.times,
            [_gel_positions(data, g) for g in range(len(info.names))],
            info.layouts,
            info.names,
            data.steps,
            info.bottom_z,
            info.top_z,
        ),
    ]


PLUGIN = ScenarioPlugin(
    table=SwarmScenario,
    headline=lambda config: config.scenario.headline,
    build=build_swarm,
    summarize=swarm_metrics,
    figures=swarm_figures,
)

__all__ = [
    "HEADLINES",
    "PLUGIN",
    "PlacedGel",
    "SwarmBot",
    "SwarmCargo",
    "SwarmInfo",
    "SwarmLayout",
    "SwarmScenario",
    "bot_trajectories",
    "build_swarm",
    "contact_series",
    "gel_trajectories",
    "swarm_gait",
    "swarm_layout",
    "swarm_metrics",
]
