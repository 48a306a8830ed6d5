"""The three-block gel bot that walks between two plates (report §II.B, Figs. 6-8; docs/model.md §8).

Geometry (docs/model.md §8.1): blocks L, M, R along x on one grid, so touching blocks share their
nodes. L and R are ``end_size`` elements (x, y, z); M is ``middle_size`` and joined to L and R at
mid-height (and centred in y). Loops (l Kuhn segments, report eq. 11) are only in the blocks
named in ``loop_blocks`` (report Fig. 8: M). The bot sits between a bottom plate z = 0 and a
top plate z = H with the gap rule

    H = h_LR [lam_LR(T_hot) + f (lam_LR(T_cold) - lam_LR(T_hot))],   f = 0.5 by default,

h_LR the reference height of L/R and lam_LR the free-swelling stretch of their material
(:mod:`gelbots.equilibrium`; the collapsed branch when hot, the swollen branch when cold), so a
swollen end block is squeezed between the plates (anchored by friction) and a shrunken one is
free. The initial state is the reference lattice scaled by lam_LR(T_hot), centred between the
plates (resting on the bottom plate when there is no top plate); the protocol's first step
("equilibrate" at T_hot) relaxes it to the exact equilibrium.

Units: lengths in Δ0 (1 Δ0 = 40 µm in the report), time in τ0, temperatures in °C.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from gelbots import analysis, engine, kinematics, lattice
from gelbots.config import (
    FrictionLaw,
    GaitTemperatures,
    NonNegativeFloat,
    PlatesConfig,
    PositiveFloat,
    Size3,
    SpecModel,
    StrandModel,
    StrictModel,
    Temperature,
    WalkingProtocol,
    rule,
)
from gelbots.contact import Plates, make_plate_hooks
from gelbots.equilibrium import free_swelling_stretch
from gelbots.io import DEFAULT_COMPRESSION, read_frames
from gelbots.memory import memory_problem
from gelbots.physics.light import PhotoParameters
from gelbots.physics.material import GelMaterial
from gelbots.protocol import (
    SETTLE_TIME,
    WALKING_REST_CHECK,
    WALKING_SPEED_TOL,
    WALKING_STEP_CAP,
    Protocol,
    step_schedule,
    walking_gait,
)
from gelbots.run.directory import run_in_directory
from gelbots.run.loop import StepRecord, cap_warnings, protocol_phases
from gelbots.run.sinks import LogSink, run_log
from gelbots.scenarios.base import (
    Built,
    RunData,
    ScenarioPlugin,
    ScenarioTable,
    WorldParts,
    chemistry_figure,
)
from gelbots.units import MICRONS_PER_UNIT, TAU0_SECONDS

if TYPE_CHECKING:
    from gelbots.plotting.walk import SideSnapshot
    from gelbots.scenarios.registry import ScenarioConfig

BLOCKS = ("L", "M", "R")
#: Name of the generated gel (``[[boundaries]] gel = "gelbot"``).
GEL_NAME = "gelbot"
#: Scenario name of a walking run directory (meta.json, checkpoints).
SCENARIO = "gelbot walk"
#: Node fields of a walking run's series besides the velocity: series name -> key of the plate
#: hooks' aux observables (:func:`gelbots.contact.make_plate_hooks`).
SERIES_NODE_AUX = MappingProxyType(
    {"plate_load": "normal_force", "on_bottom": "on_bottom", "on_top": "on_top"}
)
#: Simulated time between two checkpoints of a walking run, τ0 (about 4 per gait cycle: every
#: checkpoint flushes the series, whose atomic rewrite costs the size of the file).
CHECKPOINT_EVERY = 10000.0
#: Plate friction ξ_f of the bot, τ0/Δ0 (drag law): the default of :class:`GelBotDesign`, of
#: ``gelbots walk`` and of a gelbot scenario file whose [plates] table sets no friction. With
#: the 1e3 of docs/model.md §11 the anchors slip back (docs/walking.md).
FRICTION = 1e5


class GelBotBody(StrictModel):
    """The bot's blocks and gel, shared by the file's [scenario] table and the design."""

    end_size: Size3 = Field([4, 4, 8], description="Elements (x, y, z) of blocks L and R.")
    middle_size: Size3 = Field([12, 4, 4], description="Elements (x, y, z) of block M.")
    phi0: float = Field(0.2, gt=0, lt=1, description="As-prepared polymer fraction.")
    c0: PositiveFloat = Field(1e-3, description="Strand density c0 v0.")
    block_phi0: dict[Literal[BLOCKS], Annotated[float, Field(gt=0, lt=1)]] = Field(
        {}, description="φ0 of single blocks, e.g. { M = 0.15 }; the others take phi0."
    )
    block_c0: dict[Literal[BLOCKS], PositiveFloat] = Field(
        {}, description="c0 v0 of single blocks, e.g. { L = 2e-3 }; the others take c0."
    )
    n: float = Field(4.0, gt=1, allow_inf_nan=False, description="Kuhn segments, > 1.")
    loop_length: NonNegativeFloat = Field(4.0, description="Kuhn segments l per loop; 0 = none.")
    loop_blocks: list[Literal[BLOCKS]] = Field(["M"], description="Blocks with loops.")
    loop_slabs: dict[Literal[BLOCKS], list[bool]] = Field(
        {},
        description="Which slabs of a block of loop_blocks hold loops: the block cut along x "
        "into as many near-equal slabs as the list has entries, e.g. { M = [true, false, "
        "true] }; a block not named: all. No effect on a block without loops.",
    )
    gamma_over_b: PositiveFloat = Field(1.0, description="Bell sensitivity gamma0/b.")
    kappa: PositiveFloat = Field(1e3, description="Closure ratio k_f0/(k_r0 b^3).")
    gap_fraction: float = Field(
        0.5, gt=0, lt=1, description='f of the gap rule (plates.gap = "rule"), in (0, 1).'
    )

    @model_validator(mode="after")
    def _middle_fits(self) -> GelBotBody:
        rule(
            self.middle_size[1] <= self.end_size[1] and self.middle_size[2] <= self.end_size[2],
            f"middle_size = {self.middle_size} must not be wider (y) or taller (z) than "
            f"end_size = {self.end_size}",
        )
        rule(
            len(set(self.loop_blocks)) == len(self.loop_blocks),
            f"loop_blocks = {self.loop_blocks} names a block twice",
        )
        for block, pattern in self.loop_slabs.items():
            length = (self.middle_size if block == "M" else self.end_size)[0]
            rule(
                0 < len(pattern) <= length,
                f"loop_slabs.{block}: {len(pattern)} slabs of a block {length} elements long "
                f"(give 1 to {length})",
            )
        problem = memory_problem([self.grid_shape()])
        rule(problem is None, f"end_size, middle_size: {problem}")
        return self

    def grid_shape(self) -> tuple[int, int, int]:
        """Elements (x, y, z) of the bot's grid: L, M and R side by side along x."""
        (ex, ey, ez), mx = self.end_size, self.middle_size[0]
        return 2 * ex + mx, ey, ez


class GelBotDesign(GelBotBody, GaitTemperatures, SpecModel):
    """Every open parameter of the walking bot (validated; errors name the field).

    The blocks and gel are the fields of the file's ``[scenario] kind = "gelbot"`` table
    (:class:`GelBotBody`), ``cold`` and ``hot`` those of its walking gait
    (:class:`gelbots.config.GaitTemperatures`), and the plate fields come from [plates]
    (:meth:`GelBotScenario.design`); the same models validate them here. Sequences may be
    given as tuples.

    Defaults (see docs/walking.md): a swellable gel, so that loops unfold (docs/model.md §6.8,
    §12.7); the loop parameters make M collapse fully on heating to T_hot.

    Parameters
    ----------
    end_size, middle_size : sequence of 3 int
        Elements (x, y, z) of L and R, and of M (docs/model.md §8.1: 4x4x8 and 12x4x4). M must
        not be taller or wider (y) than the end blocks.
    phi0, c0 : float
        As-prepared polymer fraction and strand density c0 v0 of all blocks.
    block_phi0, block_c0 : mapping of str to float
        φ0 and c0 v0 of single blocks (L, M, R), overriding ``phi0`` and ``c0``.
    n : float
        Kuhn segments of the load-bearing (folded) strand (report Fig. 4: 4).
    loop_length : float
        Kuhn segments l of a loop in the loop blocks (report Fig. 8: 4); 0 = no loops.
    loop_blocks : sequence of str
        Blocks whose strands carry loops (subset of L, M, R); () = no loops.
    loop_slabs : mapping of str to sequence of bool
        Per block of ``loop_blocks``: the block cut along x into ``len`` near-equal slabs
        (:func:`numpy.array_split`), which of them hold loops; default all.
    gamma_over_b, kappa : float
        Bell sensitivity gamma0/b and closure ratio k_f0/(k_r0 b^3) of the loops (report eq. 6).
    strand_model : {"shared-end-to-end", "report-literal"}
        Unfolded-strand model (docs/model.md §6.8).
    cold, hot : float
        Swelling and collapse temperatures, °C (report: 15 and 30), cold < hot.
    plate_gap : float or None
        Distance H between the plates, Δ0; None = the gap rule with ``gap_fraction``.
    gap_fraction : float
        f of the gap rule, in (0, 1): where H lies between the hot and the cold L/R height.
    friction : float
        Plate friction: ξ_f (τ0/Δ0) for the "drag" law, μ for "coulomb". Default 1e5: with
        the 1e3 of docs/model.md §11 the plate loads of this soft gel (c0 v0 = 1e-3) are too
        small to anchor a block against the solvent drag of the block it pushes
        (docs/walking.md).
    friction_law : {"drag", "coulomb"}
        Load-proportional drag (docs/model.md §5) or regularised Coulomb friction.
    coulomb_v_eps : float
        Regularising speed of the Coulomb law, Δ0/τ0.
    bottom_plate, top_plate : bool
        Which plates exist. Without a top plate the bot rests on the bottom plate.
    light_temperature : float or None
        A light-driven gait (docs/light.md): the one temperature, °C; then "hot" is a lit
        block and "cold" a dark one at this temperature. None: a temperature gait.
    light_chi_shift : float
        chi_SP Z_ss of a lit block (light eq. 2), with ``light_temperature``.
    """

    strand_model: StrandModel = "shared-end-to-end"
    plate_gap: PositiveFloat | None = None
    friction: NonNegativeFloat = FRICTION
    friction_law: FrictionLaw = "drag"
    coulomb_v_eps: PositiveFloat = 1e-4
    bottom_plate: bool = True
    top_plate: bool = True
    light_temperature: Temperature | None = None
    light_chi_shift: float = 0.0

    @property
    def has_loops(self) -> bool:
        """Whether some block carries loops."""
        return self.loop_length > 0 and bool(self.loop_blocks)

    def material(self, block: str, looped: bool = True) -> GelMaterial:
        """Material of one block (loops only in ``loop_blocks``; none with ``looped`` false:
        its slabs without loops, ``loop_slabs``). The gap rule and the block heights use the
        block's looped material also when only some of its slabs hold loops."""
        loops = self.loop_length if looped and block in self.loop_blocks else 0.0
        return GelMaterial(
            phi0=self.block_phi0.get(block, self.phi0),
            c0=self.block_c0.get(block, self.c0),
            n=self.n,
            l=loops,
            gamma_over_b=self.gamma_over_b,
            kappa=self.kappa,
            strand_model=self.strand_model,
        )

    def to_dict(self) -> dict:
        """JSON-friendly dict of every parameter."""
        return self.model_dump(mode="json")


@dataclass(frozen=True)
class GelBotInfo:
    """What :func:`build_gelbot` derived from a design.

    Attributes
    ----------
    design : GelBotDesign
    gel : Gel
        The bot (regions L, M, R).
    layout : GelLayout
        Its mask and regions, for :mod:`gelbots.analysis`.
    stretch_hot, stretch_cold : mapping of str to float
        Free-swelling stretch of every block's material at T_hot (collapsed branch) and T_cold
        (swollen branch).
    plate_gap : float
        H, Δ0 (from the rule or the design).
    bottom_z, top_z : float or None
        Plate heights, Δ0 (None: no plate).
    initial_positions : ndarray, shape (3, Nx+1, Ny+1, Nz+1)
        Start positions (reference scaled by lam_LR(T_hot), placed between the plates), Δ0.
    """

    design: GelBotDesign
    gel: lattice.Gel
    layout: analysis.GelLayout
    stretch_hot: Mapping[str, float]
    stretch_cold: Mapping[str, float]
    plate_gap: float
    bottom_z: float | None
    top_z: float | None
    initial_positions: np.ndarray

    def heights(self, block: str) -> tuple[float, float]:
        """Free-swelling height of a block when hot and when cold, Δ0."""
        h = (self.design.middle_size if block == "M" else self.design.end_size)[2]
        return h * self.stretch_hot[block], h * self.stretch_cold[block]

    def to_dict(self) -> dict:
        """JSON-friendly summary (design, stretches, heights, plates)."""
        return {
            "design": self.design.to_dict(),
            "stretch_hot": dict(self.stretch_hot),
            "stretch_cold": dict(self.stretch_cold),
            "height_hot": {b: self.heights(b)[0] for b in BLOCKS},
            "height_cold": {b: self.heights(b)[1] for b in BLOCKS},
            "plate_gap": self.plate_gap,
            "bottom_z": self.bottom_z,
            "top_z": self.top_z,
        }


def bot_gel(design: GelBotDesign, name: str = GEL_NAME, prefix: str = "") -> lattice.Gel:
    """The L, M, R blocks on one grid (M at mid-height and centred in y), Δ0 = 1; the gel is
    ``name`` and its regions ``prefix`` + L, M, R (a swarm's ``"bot1.L"``); the slabs of
    ``loop_slabs`` without loops have the block's material without loops."""
    end, middle = tuple(design.end_size), tuple(design.middle_size)
    ex, ey, ez = end
    mx, my, mz = middle
    dy, dz = (ey - my) // 2, (ez - mz) // 2
    starts = {"L": 0, "M": ex, "R": ex + mx}
    parts = [
        lattice.Block(end, (0, 0, 0), design.material("L"), prefix + "L"),
        lattice.Block(middle, (ex, dy, dz), design.material("M"), prefix + "M"),
        lattice.Block(end, (ex + mx, 0, 0), design.material("R"), prefix + "R"),
    ]
    gel = lattice.blocks(parts, name=name)
    if not design.loop_slabs:
        return gel
    # materials 0-2: the blocks' (regions L, M, R in order); 3-5: the same without loops
    material_map = np.asarray(gel.region_id).copy()
    for block, pattern in design.loop_slabs.items():
        length = (middle if block == "M" else end)[0]
        slabs = np.array_split(np.arange(length), len(pattern))
        for slab, looped in zip(slabs, pattern, strict=True):
            if not looped:
                material_map[starts[block] + slab] += len(BLOCKS)
    materials = [design.material(b) for b in BLOCKS] + [design.material(b, False) for b in BLOCKS]
    return lattice.with_element_materials(gel, material_map, materials)


def gap_rule(design: GelBotDesign, stretch_hot: float, stretch_cold: float) -> float:
    """H = h_LR [lam_hot + f (lam_cold - lam_hot)] (docs/model.md §8.1), Δ0."""
    h = design.end_size[2]
    return h * (stretch_hot + design.gap_fraction * (stretch_cold - stretch_hot))


def block_stretches(design: GelBotDesign) -> tuple[dict, dict]:
    """Collapsed ("hot": hot, or lit) and swollen ("cold": cold, or dark) free stretch of
    every block."""
    hot, cold = {}, {}
    lit = design.light_temperature
    for block in BLOCKS:
        material = design.material(block)
        if lit is None:
            hot[block] = free_swelling_stretch(material, design.hot, branch="collapsed")
            cold[block] = free_swelling_stretch(material, design.cold, branch="swollen")
        else:
            hot[block] = free_swelling_stretch(
                material, lit, branch="collapsed", chi_shift=design.light_chi_shift
            )
            cold[block] = free_swelling_stretch(material, lit, branch="swollen")
    return hot, cold


def initial_positions(gel, scale: float, bottom_z, top_z, gap: float) -> np.ndarray:
    """Reference positions scaled by ``scale`` about the left face, centred in the gap."""
    x = np.array(gel.reference_positions, dtype=float) * scale
    z = x[2]
    if top_z is None:
        floor = 0.0 if bottom_z is None else bottom_z
        x[2] = z - z.min() + floor
    else:
        bottom = 0.0 if bottom_z is None else bottom_z
        middle = bottom + 0.5 * gap if bottom_z is not None else top_z - 0.5 * gap
        x[2] = z - 0.5 * (z.min() + z.max()) + middle
    return x


def build_gelbot(design: GelBotDesign) -> tuple[lattice.World, Plates, GelBotInfo]:
    """World, plates and derived data of a gel bot design.

    Parameters
    ----------
    design : GelBotDesign

    Returns
    -------
    world : World
        One gel (regions L, M, R) with the plate hooks; its schedule holds T_hot everywhere,
        in the two-row form of :func:`gelbots.protocol.step_schedule` (no recompilation later).
    plates : Plates
        Bottom plate at z = 0 and top plate at z = H (either may be absent).
    info : GelBotInfo
    """
    gel = bot_gel(design)
    hot, cold = block_stretches(design)
    gap = design.plate_gap
    if gap is None:
        gap = gap_rule(design, hot["L"], cold["L"])
    bottom_z = 0.0 if design.bottom_plate else None
    top_z = gap if design.top_plate else None
    plates = Plates(
        bottom_z=bottom_z,
        top_z=top_z,
        friction=design.friction,
        law=design.friction_law,
        v_eps=design.coulomb_v_eps,
    )
    velocity_hook, projection_hook = make_plate_hooks(plates)
    first = next(walking_gait(design.cold, design.hot, cycles=0).steps())
    world = lattice.make_world(
        gel,
        temperature=step_schedule(first, 0.0),
        node_velocity=velocity_hook,
        project=projection_hook,
    )
    layout = analysis.GelLayout(
        np.asarray(gel.element_mask), np.asarray(gel.region_id), gel.region_names
    )
    info = GelBotInfo(
        design=design,
        gel=gel,
        layout=layout,
        stretch_hot=MappingProxyType(hot),
        stretch_cold=MappingProxyType(cold),
        plate_gap=float(gap),
        bottom_z=bottom_z,
        top_z=top_z,
        initial_positions=initial_positions(gel, hot["L"], bottom_z, top_z, gap),
    )
    return world, plates, info


def default_protocol(
    design: GelBotDesign,
    cycles: int = 4,
    speed_tol: float = WALKING_SPEED_TOL,
    step_cap: float = WALKING_STEP_CAP,
    reverse: bool = False,
) -> Protocol:
    """The walking gait (docs/model.md §8.2) with until-rest steps, for a design's temperatures.

    Parameters
    ----------
    design : GelBotDesign
        Gives T_cold and T_hot.
    cycles : int
        Repetitions of report steps 2-6.
    speed_tol : float
        Rest criterion max |v| < speed_tol, Δ0/τ0.
    step_cap : float
        Longest step, τ0 (a free end block is dragged through the solvent with a
        relaxation time of about 5000 τ0, docs/walking.md).
    reverse : bool
        Mirror the gait (L <-> R): the bot walks towards -x.

    Returns
    -------
    Protocol
    """
    gait = walking_gait(
        design.cold,
        design.hot,
        cycles=cycles,
        step_time=step_cap,
        until_rest=True,
        speed_tol=speed_tol,
    )
    return gait.mirrored() if reverse else gait


# ---------------------------------------------------------------------------------------------
# The gelbot kind of scenario files


def walking_defaults(config: ScenarioConfig) -> dict[str, Any]:
    """Defaults of a scenario of walking bots (the gelbot and swarm kinds): plates with the gap
    rule when the file has none, the bot's :data:`FRICTION` when [plates] sets none, and the
    walking gait's rest-check grid when [numerics] sets none
    (:data:`gelbots.protocol.WALKING_REST_CHECK`).

    Returns
    -------
    dict
        The changed top-level tables of ``config`` (``plates``, ``numerics``), by name.
    """
    changes: dict[str, Any] = {}
    if config.plates is None:
        changes["plates"] = PlatesConfig(gap="rule", friction=FRICTION)
    elif "friction" not in config.plates.model_fields_set:
        changes["plates"] = config.plates.model_copy(update={"friction": FRICTION})
    if config.numerics.rest_check_every is None:
        changes["numerics"] = config.numerics.model_copy(
            update={"rest_check_every": WALKING_REST_CHECK}
        )
    return changes


class GelBotScenario(GelBotBody, ScenarioTable):
    """The three-block walking bot of ``scenarios.gelbot`` (docs/model.md §8); summary: strides.

    The bot is generated (leave [[gels]] and [materials] out): blocks L, M, R with the
    material below (loops only in ``loop_blocks``), between a bottom plate at z = 0 and the top
    plate of [plates] (``gap = "rule"`` and friction :data:`FRICTION` = 1e5 unless set), under
    the walking gait of [protocol] (its cold and hot temperatures set the gap rule; its step
    defaults are those of ``gelbots walk``), or under explicit protocol steps, e.g. a switched
    reagent supply of [chemistry] (examples/fuel_bot.toml; then ``plates.gap`` is a number and
    the summary's hot and cold stretches are those of the default 15/30 °C gait).
    [[boundaries]] name the gel "gelbot".
    """

    kind: Literal["gelbot"] = "gelbot"
    generated_tables: ClassVar[frozenset[str]] = frozenset({"materials", "gels"})

    def check(self, config: ScenarioConfig) -> None:
        """No [[gels]] or [materials], a walking gait or explicit steps with a numeric plate
        gap, the saddle/Gaussian chain models, and plates with the bottom at z = 0 and one
        friction."""
        rule(not config.gels, "gels: leave [[gels]] out with scenario.kind = 'gelbot'")
        rule(
            "materials" not in config.model_fields_set,
            "materials: leave [materials] out with scenario.kind = 'gelbot' (set phi0, c0, n, "
            "loop_length, ... in [scenario])",
        )
        rule(
            isinstance(config.resolved_protocol(), WalkingProtocol)
            or (config.plates is not None and config.plates.top_z() is not None),
            "plates.gap: the gap rule of scenario.kind = 'gelbot' needs gait = 'walking' (its "
            "temperatures); with explicit protocol steps give plates.gap or plates.top in Δ0",
        )
        rule(
            config.model.density == "saddle" and config.model.closure == "gaussian",
            "model: scenario.kind = 'gelbot' uses density = 'saddle', closure = 'gaussian'",
        )
        plates = config.plates
        if plates is not None:
            rule(plates.bottom == 0.0, "plates.bottom: must be 0 for the gelbot")
            rule(plates.top_friction is None, "plates.top_friction: not used by the gelbot")

    def region_names(self, config: ScenarioConfig) -> list[str]:
        """The blocks L, M, R."""
        return list(BLOCKS)

    def gel_names(self, config: ScenarioConfig) -> list[str]:
        """The one generated gel, "gelbot"."""
        return [GEL_NAME]

    def default_protocol(self) -> WalkingProtocol:
        """The walking gait with its defaults."""
        return WalkingProtocol()

    def resolved_changes(self, config: ScenarioConfig) -> dict[str, Any]:
        """:func:`walking_defaults`."""
        return walking_defaults(config)

    def describe_gels(self, config: ScenarioConfig) -> str:
        """The bot is generated."""
        return "generated bot"

    def gel_grids(self, config: ScenarioConfig) -> list[tuple[int, int, int]]:
        """The one generated gel."""
        return [self.grid_shape()]

    def design(
        self, gait: GaitTemperatures, plates: PlatesConfig, strand_model: str, light=None
    ) -> GelBotDesign:
        """The :class:`GelBotDesign` of this table (:func:`file_design`)."""
        return file_design(self.model_dump(exclude={"kind"}), gait, plates, strand_model, light)


def file_design(
    body: dict, gait: GaitTemperatures, plates: PlatesConfig, strand_model: str, light=None
) -> GelBotDesign:
    """The :class:`GelBotDesign` of a file's bot: the :class:`GelBotBody` fields ``body``, the
    gait's temperatures and the plates (all validated already, so the design is assembled
    without validating again); a light-driven gait takes its lit chi shift from ``light``
    (config.LightConfig)."""
    top = plates.top_z()
    by_light = getattr(gait, "driver", "temperature") == "light"
    shift = 0.0
    if by_light:
        parameters = PhotoParameters(light.k_light, light.k_dark, light.chi_sp, 0.0)
        shift = float(parameters.steady_chi_shift(gait.intensity))
    return GelBotDesign.model_construct(
        **body,
        strand_model=strand_model,
        cold=gait.cold,
        hot=gait.hot,
        plate_gap=None if plates.gap == "rule" else top,
        friction=plates.friction,
        friction_law=plates.law,
        coulomb_v_eps=plates.v_eps,
        bottom_plate=True,
        top_plate=plates.gap is not None or plates.top is not None,
        light_temperature=gait.temperature if by_light else None,
        light_chi_shift=shift,
    )


def build_file_bot(config: ScenarioConfig, protocol: Protocol) -> WorldParts:
    """World, start positions, plates and :class:`GelBotInfo` of a gelbot scenario file (with
    explicit protocol steps, the default gait temperatures for the summary's stretches)."""
    gait = config.resolved_protocol()
    if not isinstance(gait, WalkingProtocol):
        gait = GaitTemperatures()
    design = config.scenario.design(gait, config.plates, config.model.strand, config.light)
    world, plates, info = build_gelbot(design)
    return WorldParts(world, [info.initial_positions], plates, info)


def _bot_positions(data: RunData) -> np.ndarray:
    return np.nan_to_num(np.stack([f[0].positions for f in data.frames]))


def max_element_stretch(positions: np.ndarray, element_mask) -> float:
    """Largest principal stretch of any active element in any frame, against the as-prepared
    lattice (Δ0 = 1; :func:`gelbots.kinematics.principal_stretches`).

    Parameters
    ----------
    positions : ndarray, shape (F, 3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0 (finite at the active nodes).
    element_mask : bool array, shape (Nx, Ny, Nz)
    """
    import jax

    stretches = np.asarray(jax.vmap(kinematics.principal_stretches)(positions))
    return float(stretches[:, -1][:, np.asarray(element_mask)].max())


def file_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict[str, Any]:
    """The bot's derived data and walk metrics (:func:`gelbots.analysis.walk_metrics`),
    headline ``stride_mean``; ``max_stretch`` (:func:`max_element_stretch`) and
    ``plates_held`` (:func:`gelbots.analysis.plates_held`; None without a top plate), both
    at the series frames."""
    info = built.info
    positions = _bot_positions(data)
    metrics = analysis.walk_metrics(
        data.times,
        positions,
        info.layout,
        data.steps,
        seconds_per_tau0=config.outputs.seconds_per_tau0,
        microns_per_unit=config.outputs.microns_per_unit,
    )
    held = None
    if info.top_z is not None and info.bottom_z is not None:
        held = analysis.plates_held(
            data.times, positions, info.layout, data.steps, info.bottom_z, info.top_z
        )
    return {
        "gelbot": info.to_dict(),
        **metrics.to_dict(),
        "max_stretch": max_element_stretch(positions, info.gel.element_mask),
        "plates_held": held,
    }


def file_figures(config: ScenarioConfig, built: Built, data: RunData, summary) -> list:
    """``walk.png``: the bot centroid against time with the gait steps; with a solution box
    also ``chemistry.png`` (the centroid over every block's heating and stretch)."""
    from gelbots.plotting.walk import WalkRun, plot_walk

    x = analysis.bot_centroid(_bot_positions(data), built.info.layout)[:, 0]
    run = WalkRun(config.title, data.times, x, tuple(data.steps))
    return [
        plot_walk(data.run_dir / "walk.png", [run]),
        *chemistry_figure(config, built, data, summary, centroid=x),
    ]


PLUGIN = ScenarioPlugin(
    table=GelBotScenario,
    headline="stride_mean",
    build=build_file_bot,
    summarize=file_metrics,
    figures=file_figures,
)


# ---------------------------------------------------------------------------------------------
# Running


@dataclass(frozen=True, eq=False)
class WalkResult:
    """Time series of a walking run, the frames of its series (F frames: the initial state,
    every observation time, the end of every settle time and every step end).

    Attributes
    ----------
    info : GelBotInfo
        Design, gel, layout, plates.
    records : tuple of StepRecord
        The protocol steps as run.
    times : ndarray, shape (F,)
        Frame times, τ0.
    positions : ndarray, shape (F, 3, Nx+1, Ny+1, Nz+1)
        Node positions, Δ0 (nodes outside the bot keep their initial positions).
    on_bottom, on_top : bool ndarray, shape (F, Nx+1, Ny+1, Nz+1)
        Node on the bottom / top plate.
    normal_force : ndarray, shape (F, Nx+1, Ny+1, Nz+1)
        Plate reaction N on every node, (kT/v0) Δ0² (0 outside the bot).
    phi, p_u, temperature : ndarray, shape (F, Nx, Ny, Nz)
        Polymer fraction, unfolded fraction of the looped strands, temperature (°C); 0 outside
        the bot.
    state : State
        Final state.
    run_dir : pathlib.Path
        The run directory (series.h5/.xdmf, checkpoints/, meta.json, run.log).
    wall_time : float
        Seconds spent in :func:`run_gelbot`.
    """

    info: GelBotInfo
    records: tuple[StepRecord, ...]
    times: np.ndarray
    positions: np.ndarray
    on_bottom: np.ndarray
    on_top: np.ndarray
    normal_force: np.ndarray
    phi: np.ndarray
    p_u: np.ndarray
    temperature: np.ndarray
    state: engine.State
    run_dir: Path
    wall_time: float

    @property
    def steps(self) -> tuple[tuple, ...]:
        """Steps as ``(t_start, t_end, name, temperatures, cycle)`` (analysis format)."""
        return tuple(r.interval() for r in self.records)

    @property
    def step_end_frames(self) -> np.ndarray:
        """Frame index at the end of every step, shape (S,)."""
        return analysis.step_frames(self.times, self.steps)[:, 1]

    @property
    def centroid(self) -> np.ndarray:
        """Bot centroid per frame, shape (F, 3), Δ0."""
        return analysis.bot_centroid(self.positions, self.info.layout)

    @property
    def block_centroids(self) -> np.ndarray:
        """Centroid of L, M, R per frame, shape (F, 3, 3) (frame, block, xyz), Δ0."""
        return analysis.region_centroids(self.positions, self.info.layout)

    def metrics(self, seconds_per_tau0: float | None = TAU0_SECONDS) -> analysis.WalkMetrics:
        """Strides, per-step displacements, slip and anchoring (:func:`analysis.walk_metrics`)."""
        return analysis.walk_metrics(
            self.times,
            self.positions,
            self.info.layout,
            self.steps,
            on_bottom=self.on_bottom,
            on_top=self.on_top,
            seconds_per_tau0=seconds_per_tau0,
            microns_per_unit=MICRONS_PER_UNIT,
        )

    @property
    def strides(self) -> np.ndarray:
        """Stride of every cycle (bot centroid), shape (C,), Δ0."""
        return analysis.stride_per_cycle(self.times, self.centroid[:, 0], self.steps)

    @property
    def stride_mean(self) -> float:
        """Mean stride of cycles 2.. (cycle 1 alone for one cycle;
        :func:`gelbots.analysis.mean_stride`), Δ0."""
        return analysis.mean_stride(self.strides)

    def warnings(self, metrics: analysis.WalkMetrics | None = None) -> list[str]:
        """One line per step that ran to its cap without coming to rest (its result is not
        converged) and one if an anchor slid (:func:`gelbots.analysis.anchor_slip_warning`).

        Parameters
        ----------
        metrics : WalkMetrics, optional
            :meth:`metrics` if already computed.
        """
        metrics = self.metrics() if metrics is None else metrics
        slip = analysis.anchor_slip_warning(metrics)
        return cap_warnings(self.records) + ([slip] if slip else [])

    def block_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Whether each block touches the bottom / top plate at every step end, (S, 3) each."""
        return analysis.plate_contacts(
            self.on_bottom, self.on_top, self.info.layout, self.step_end_frames
        )

    def snapshots(self, cycle: int = 0) -> list[SideSnapshot]:
        """Side views after the initial steps and after every step of one cycle (Figs. 7-8)."""
        from gelbots.plotting.walk import gait_snapshots

        shading = self.p_u if self.info.design.has_loops else None
        return gait_snapshots(
            self.times,
            self.positions,
            self.info.layout,
            self.steps,
            bottom_z=self.info.bottom_z,
            top_z=self.info.top_z,
            shading=shading,
            cycle=cycle,
        )


#: The per-frame arrays of a :class:`WalkResult`, in the order of :class:`_Frames` rows.
FRAME_FIELDS = (
    "times",
    "positions",
    "on_bottom",
    "on_top",
    "normal_force",
    "phi",
    "p_u",
    "temperature",
)


class _Frames:
    """The frames of a :class:`WalkResult`, as rows of :data:`FRAME_FIELDS`.

    A row is masked alike whether it comes from a sink call (:meth:`__call__`, during the
    run) or from the series file (:meth:`read`, after a resume): nodes outside the bot keep
    their initial positions, fields outside it are 0. The series holds the same float64 and
    boolean values as the observables, so both give the same arrays.
    """

    def __init__(self, info: GelBotInfo) -> None:
        self.start = np.asarray(info.initial_positions)
        self.nodes = np.asarray(info.gel.node_mask)
        self.elements = np.asarray(info.gel.element_mask)
        self.rows: list[tuple] = []

    def _add(self, t, positions, on_bottom, on_top, load, phi, p_u, temperature) -> None:
        if self.rows and float(t) <= self.rows[-1][0]:
            return  # as the series: one frame per time
        nodes, elements = self.nodes, self.elements
        self.rows.append(
            (
                float(t),
                np.where(nodes, np.asarray(positions), self.start),
                np.where(nodes, np.asarray(on_bottom), 0).astype(bool),
                np.where(nodes, np.asarray(on_top), 0).astype(bool),
                np.where(nodes, np.asarray(load), 0.0),
                np.where(elements, np.asarray(phi), 0.0),
                np.where(elements, np.asarray(p_u), 0.0),
                np.where(elements, np.asarray(temperature), 0.0),
            )
        )

    def __call__(self, t: float, state: engine.State, observables: Mapping[str, Any]) -> None:
        """Sink: keep the frame of an observation."""
        gel, aux = observables["gels"][0], observables["aux"]
        self._add(
            t,
            state.positions[0],
            aux["on_bottom"][0],
            aux["on_top"][0],
            aux["normal_force"][0],
            gel["phi"],
            gel["p_u"],
            gel["temperature"],
        )

    def read(self, series_path: Path) -> None:
        """Replace the rows by every frame of a walking run's series (:data:`SERIES_NODE_AUX`)."""
        self.rows = []
        for frame in read_frames(series_path, ("phi", "p_u", "temperature", *SERIES_NODE_AUX)):
            gel = frame.gels[0]
            node, cell = gel.node_fields, gel.element_fields
            self._add(
                frame.time,
                gel.positions,
                node["on_bottom"],
                node["on_top"],
                node["plate_load"],
                cell["phi"],
                cell["p_u"],
                cell["temperature"],
            )

    def arrays(self) -> dict[str, np.ndarray]:
        """:data:`FRAME_FIELDS` as stacked arrays (F, ...)."""
        return {name: np.asarray(column) for name, column in zip(FRAME_FIELDS, zip(*self.rows))}


def run_gelbot(
    design: GelBotDesign,
    run_dir: str | Path,
    protocol: Protocol | None = None,
    numerics: engine.Numerics | None = None,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    observe_every: float | None = 10.0,
    checkpoint_every: float = CHECKPOINT_EVERY,
    settle_time: float = SETTLE_TIME,
    on_step_end: Callable[[StepRecord, engine.State], Any] | None = None,
    compression: str | None = DEFAULT_COMPRESSION,
    rest_check_every: float | None = WALKING_REST_CHECK,
) -> WalkResult:
    """Build a bot, run a protocol on it in a run directory, and return its time series.

    The run is the run-directory program (:func:`gelbots.run.directory.run_in_directory`):
    ``meta.json``, ``series.h5``/``.xdmf`` (the series of :class:`~gelbots.run.sinks.SeriesSink`
    plus the node fields of :data:`SERIES_NODE_AUX`), ``checkpoints/`` and ``run.log``. Every
    protocol step is one phase (:func:`gelbots.run.loop.protocol_phases`). The frames of the
    result are kept by a sink during the run; a resumed run reads them back from the series,
    which holds the same values, so it gives the same result as an uninterrupted one.

    Parameters
    ----------
    design : GelBotDesign
    run_dir : path-like
        The run directory (new, or the one to resume).
    protocol : Protocol, optional
        Default: :func:`default_protocol` (4 cycles, until rest).
    numerics : Numerics, optional
        Default: :func:`default_numerics`.
    sinks : sequence of callables
        Extra ``sink(t, state, observables)`` (e.g. a progress display).
    stop : callable, optional
        Stop flag (:func:`gelbots.run.signals.interrupt_on_signals`).
    resume : bool
        Continue the run in ``run_dir`` from its newest checkpoint (same design, protocol
        and numerics); a complete run is not run again.
    overwrite : bool
        Replace a previous run in ``run_dir`` (new runs only).
    observe_every : float or None
        Observation (frame) interval within a step, τ0; None: frames at step ends (and at the
        end of every settle time) only.
    checkpoint_every : float
        Simulated time between checkpoints, τ0.
    settle_time : float
        Time an until-rest step runs before its first rest check, τ0.
    on_step_end : callable, optional
        ``on_step_end(record, state)`` after every step run by this call.
    compression : {"gzip", "lzf", None}
        HDF5 filter of the series frames (:class:`gelbots.io.SeriesWriter`).
    rest_check_every : float or None
        Rest-check grid of the until-rest steps, τ0 (:class:`gelbots.run.loop.Phase`): with
        it the strides do not depend on ``observe_every`` (but for the landing of time steps
        on the frame times); None: after every compiled chunk.

    Returns
    -------
    WalkResult

    Raises
    ------
    gelbots.run.signals.RunInterrupted
        On a stop request (checkpoint and series written).
    StepFailure
        If the time step collapses (checkpoint of the last good state written).
    GelbotsInputError
        On a run directory that cannot be used.
    """
    started = time.perf_counter()
    protocol = default_protocol(design) if protocol is None else protocol
    numerics = default_numerics() if numerics is None else numerics
    world, _, info = build_gelbot(design)
    state = engine.init_state(world, numerics, positions=[info.initial_positions])
    plan = protocol_phases(world, protocol, observe_every, settle_time, rest_check_every)
    frames = _Frames(info)
    if not resume:
        frames(float(state.t), state, engine.observe(plan.phases[0].world, state))
    with run_log(run_dir) as logger:  # run.log is opened at the first line, in the new run_dir
        outcome = run_in_directory(
            run_dir,
            SCENARIO,
            {"design": design.to_dict(), "protocol": protocol.to_dict()},
            plan.phases,
            state,
            numerics,
            sinks=(frames, LogSink(logger), *sinks),
            stop=stop,
            resume=resume,
            overwrite=overwrite,
            checkpoint_every=checkpoint_every,
            keep=2,
            node_aux=SERIES_NODE_AUX,
            on_step_end=on_step_end,
            compression=compression,
        )
    if resume:  # the frames before the checkpoint are in the series only
        frames.read(outcome.series_path)
    return WalkResult(
        info=info,
        records=tuple(outcome.records),
        state=outcome.state,
        run_dir=outcome.run_dir,
        wall_time=time.perf_counter() - started,
        **frames.arrays(),
    )


def default_numerics() -> engine.Numerics:
    """Time stepping of the walking runs.

    dt up to 4 τ0 (docs/model.md §11: forward Euler stable up to about 4 τ0 at c0 v0 = 1e-3) and at
    most twice the conservative stability estimate of docs/model.md §4.6. dt_max = 8 τ0 is unstable
    (rejected steps, a different stride).
    """
    return engine.Numerics(dt=0.5, dt_max=4.0, safety=2.0)


__all__ = [
    "BLOCKS",
    "CHECKPOINT_EVERY",
    "FRAME_FIELDS",
    "FRICTION",
    "GEL_NAME",
    "PLUGIN",
    "SCENARIO",
    "SERIES_NODE_AUX",
    "GelBotBody",
    "GelBotDesign",
    "GelBotInfo",
    "GelBotScenario",
    "WalkResult",
    "block_stretches",
    "bot_gel",
    "build_gelbot",
    "default_numerics",
    "default_protocol",
    "file_design",
    "gap_rule",
    "initial_positions",
    "max_element_stretch",
    "run_gelbot",
    "walking_defaults",
]
