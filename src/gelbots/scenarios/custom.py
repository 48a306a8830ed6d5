"""The ``custom`` scenario kind: everything from the file's [[gels]], [plates], [repulsion],
[[boundaries]] and [protocol]; its builder is also that of the other kinds with [[gels]]
(:mod:`.free_swelling`, :mod:`.pattern`).

Summary: the common run statistics and per-region stretch; headline ``mean_stretch`` (mean
V^(1/3) over the regions at the end), or with several gels ``contact_gap`` (the smallest gap
between their surfaces at the end). Figures: ``stretch.png``; with a solution box
``chemistry.png``. Units: lengths in Δ0.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Literal

import numpy as np

from gelbots.config import BlocksGel, BoxGel
from gelbots.scenarios.base import (
    ScenarioPlugin,
    ScenarioTable,
    WorldParts,
    chemistry_figure,
    field_figure,
    plate_contact,
    stretch_figure,
)

if TYPE_CHECKING:
    from gelbots.scenarios.registry import ScenarioConfig


class CustomScenario(ScenarioTable):
    """Everything from [[gels]], [plates] and [protocol]; summary: per-gel stretch."""

    kind: Literal["custom"] = "custom"


def _column(vector) -> np.ndarray:
    return np.asarray(vector, dtype=float)[:, None, None, None]


def build_gel(gel, materials: dict):
    """The library ``Gel`` of one [[gels]] entry.

    Parameters
    ----------
    gel : config.BoxGel, config.BlocksGel or config.PatternGel
    materials : dict of str to GelMaterial
        The file's materials under its model choices.

    Returns
    -------
    gelbots.lattice.Gel
        Reference positions start at the entry's origin, Δ0.
    """
    from gelbots import lattice

    if isinstance(gel, BoxGel):
        return lattice.box(
            gel.size, materials[gel.material], gel.origin, gel.name, gel.region or gel.name
        )
    if isinstance(gel, BlocksGel):
        parts = [
            lattice.Block(tuple(b.size), tuple(b.offset), materials[b.material], b.name)
            for b in gel.blocks
        ]
        return lattice.blocks(parts, name=gel.name, origin=gel.origin)
    bar = lattice.patterned_sections(
        materials[gel.loop_material],
        materials[gel.plain_material],
        gel.sections,
        gel.section_size,
        gel.loops_first,
        gel.name,
    )
    return replace(bar, reference_positions=bar.reference_positions + _column(gel.origin))


def build_gels(config: ScenarioConfig, protocol) -> WorldParts:
    """World, start positions and plates of a scenario with [[gels]].

    Parameters
    ----------
    config : ScenarioConfig
        Validated, defaults resolved.
    protocol : gelbots.protocol.Protocol
        The file's protocol; the world's schedule holds its first step.

    Returns
    -------
    WorldParts
        Start positions: each gel's reference positions stretched by its
        ``initial_stretch`` about its origin.
    """
    from gelbots import contact, lattice, repulsion
    from gelbots.protocol import step_schedule

    materials = {k: v.to_material(config.model) for k, v in config.materials.items()}
    gels = [build_gel(g, materials) for g in config.gels]
    positions = [
        _column(spec.origin)
        + spec.initial_stretch * (np.asarray(gel.reference_positions) - _column(spec.origin))
        for gel, spec in zip(gels, config.gels, strict=True)
    ]
    world = lattice.make_world(gels, step_schedule(next(protocol.steps()), 0.0))
    plates = None
    if config.plates is not None:
        plates = plate_contact(config.plates, config.plates.bottom, config.plates.top_z())
        velocity, project = contact.make_plate_hooks(plates)
        world = world.with_hooks(node_velocity=velocity, project=project)
    if len(gels) > 1 and config.repulsion.enabled:
        surfaces = [contact.boundary_surface(g.element_mask) for g in gels]
        params = contact.RepulsionParams(config.repulsion.cutoff, config.repulsion.strength)
        world = world.with_hooks(extra_energy=repulsion.make_repulsion_energy(surfaces, params))
    return WorldParts(world, positions, plates)


def contact_gap(gels, positions) -> float:
    """Smallest gap between the surfaces of two gels, Δ0 (negative: they overlap).

    The minimum over every pair of gels of the signed distance of the boundary nodes of one
    gel to the boundary surface of the other (:func:`gelbots.contact.signed_distance`, the
    distance the steric repulsion acts on, docs/model.md §5).

    Parameters
    ----------
    gels : sequence of Gel
        At least two.
    positions : sequence of array (3, X, Y, Z)
        Node positions of every gel, Δ0.
    """
    from itertools import permutations

    from gelbots import contact

    surfaces = [contact.boundary_surface(np.asarray(g.element_mask)) for g in gels]
    gaps = []
    for i, j in permutations(range(len(gels)), 2):
        points = np.asarray(positions[i]).reshape(3, -1)[:, surfaces[i].nodes]
        gaps.append(float(np.min(contact.signed_distance(points, positions[j], surfaces[j]))))
    return min(gaps)


def contact_metrics(config, built, data) -> dict:
    """With two or more gels: ``contact_gap`` at the start and at the end (:func:`contact_gap`)
    and the repulsion range ``repulsion_cutoff``, Δ0: gels in contact are held at a gap of
    about the range (a little less under load)."""
    if len(built.world.gels) < 2:
        return {}
    gaps = [
        contact_gap(built.world.gels, [gel.positions for gel in frame])
        for frame in (data.frames[0], data.frames[-1])
    ]
    return {
        "contact_gap_initial": gaps[0],
        "contact_gap": gaps[1],
        "repulsion_cutoff": config.repulsion.cutoff,
    }


def headline(config) -> str:
    """``contact_gap`` with several gels, else ``mean_stretch``."""
    return "contact_gap" if len(config.gels) > 1 else "mean_stretch"


PLUGIN = ScenarioPlugin(
    table=CustomScenario,
    headline=headline,
    build=build_gels,
    summarize=contact_metrics,
    figures=lambda config, built, data, summary: [
        *stretch_figure(config, built, data),
        *field_figure(config, built, data),
        *chemistry_figure(config, built, data, summary),
    ],
)

__all__ = [
    "PLUGIN",
    "CustomScenario",
    "build_gel",
    "build_gels",
    "contact_gap",
    "contact_metrics",
    "headline",
]
