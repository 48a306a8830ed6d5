"""Voxel gels on a structured grid, their materials, and the world that holds them.

A :class:`Gel` is a set of active cubic elements (an element mask (Nx, Ny, Nz)) on a structured
grid of nodes (3, Nx+1, Ny+1, Nz+1) with undeformed edge Delta0 = 1 (docs/model.md §4.1). Every
element carries its material as float fields (:class:`ElementFields`, each (Nx, Ny, Nz)) and a
region id; blocks that touch share their nodes. A :class:`World` holds several gels (disjoint
node sets, docs/model.md §4.1 "several gels = several disjoint meshes"), the temperature schedule,
the kinematic constraints (clamped nodes, frictionless walls; docs/model.md §5) and the hooks through
which contact and steric repulsion plug into the engine.

Node index (i, j, k) <-> reference position origin + (i, j, k) Delta0. Element (i, j, k) has the
corner nodes (i+a, j+b, k+c), a, b, c in {0, 1} (docs/model.md §4.1).

All containers are frozen dataclasses registered as JAX pytrees: arrays are leaves, names,
materials, model choices and hooks are static. Builders validate their input and raise
:class:`~gelbots.errors.GelbotsInputError` naming the problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import jax
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.physics.langevin import zeta
from gelbots.physics.material import GelMaterial
from gelbots.stimuli.base import Stimulus
from gelbots.stimuli.temperature import TEMPERATURE, Temperature, temperature_stimulus

FACES = ("x-", "x+", "y-", "y+", "z-", "z+")


def _static(default=None):
    return field(default=default, metadata={"static": True})


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ElementFields:
    """Material of every element, as float64 arrays of shape (Nx, Ny, Nz).

    Inactive elements hold the values of the gel's first region (safe values: every formula
    is finite there; their contributions are masked out).

    Attributes
    ----------
    phi0, c0 : array
        As-prepared polymer fraction and elastic strand density c0 v0.
    n : array
        Kuhn segments of the load-bearing (folded) strand; inf = neo-Hookean (Gaussian).
    l : array
        Kuhn segments in a loop (0: no loops).
    loop_fraction : array
        f_L, fraction of strands with a loop (docs/model.md §6.1).
    n_plain : array
        Segments of the loop-free strands (default n + l).
    gamma_over_b, kappa : array
        Bell sensitivity gamma0/b and closure ratio k_f0/(k_r0 b^3) (report eqs. 2, 6).
    chi1 : array
        Concentration coefficient of chi (docs/model.md eq. 3.1).
    zeta0_folded, zeta0_unfolded, zeta0_plain : array
        zeta of each strand population at the reference state, the factor of its Flory
        ln J term: zeta(n^-1/2); zeta((n+l)^-1/2) (report-literal) or zeta(n^-1/2)
        (shared-end-to-end); zeta(n_plain^-1/2) (docs/model.md §6.8-6.9). 1 for neo-Hookean.
    """

    phi0: jax.Array
    c0: jax.Array
    n: jax.Array
    l: jax.Array
    loop_fraction: jax.Array
    n_plain: jax.Array
    gamma_over_b: jax.Array
    kappa: jax.Array
    chi1: jax.Array
    zeta0_folded: jax.Array
    zeta0_unfolded: jax.Array
    zeta0_plain: jax.Array


def _zeta0(segments: float) -> float:
    return 1.0 if math.isinf(segments) else float(zeta(1.0 / math.sqrt(segments)))


def _material_row(material: GelMaterial) -> tuple[float, ...]:
    """The ElementFields values of one material, in field order."""
    n, l = material.n, material.l
    n_plain = material.plain_segments
    if material.strand_model == "report-literal":
        zeta0_unfolded = _zeta0(n + l)
    else:
        zeta0_unfolded = _zeta0(n)
    return (
        material.phi0,
        material.c0,
        n,
        l,
        material.loop_fraction,
        n_plain,
        material.gamma_over_b,
        material.kappa,
        material.chi1,
        _zeta0(n),
        zeta0_unfolded,
        _zeta0(n_plain),
    )


def element_fields(region_id: np.ndarray, materials: Sequence[GelMaterial]) -> ElementFields:
    """Element material fields from a region id array and one material per region.

    Parameters
    ----------
    region_id : int array, shape (Nx, Ny, Nz)
        Region of every element, 0 <= id < len(materials).
    materials : sequence of GelMaterial
        Material of each region.

    Returns
    -------
    ElementFields
        float64 arrays of shape (Nx, Ny, Nz).
    """
    table = np.array([_material_row(m) for m in materials], dtype=float)  # (R, n_fields)
    values = table[np.asarray(region_id)]  # (Nx, Ny, Nz, n_fields)
    return ElementFields(*(values[..., k] for k in range(table.shape[1])))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Gel:
    """One gel: active elements on a structured grid, with their materials.

    Build it with :func:`box`, :func:`blocks`, :func:`from_voxels` or
    :func:`patterned_sections`.

    Attributes
    ----------
    element_mask : bool array, shape (Nx, Ny, Nz)
        Active elements.
    reference_positions : float array, shape (3, Nx+1, Ny+1, Nz+1)
        Undeformed node positions (origin + index, Delta0 = 1).
    region_id : int array, shape (Nx, Ny, Nz)
        Local region of every element (index into ``region_names``; 0 for inactive ones).
    fields : ElementFields
        Material per element.
    node_mask : bool array, shape (Nx+1, Ny+1, Nz+1)
        Nodes touching at least one active element.
    node_element_count : float array, shape (Nx+1, Ny+1, Nz+1)
        Number of active elements touching each node (0 for inactive nodes).
    name : str
        Name of the gel (used in messages).
    region_names : tuple of str
        Names of the local regions.
    materials : tuple of GelMaterial
        Material of each local region (the materials its elements use after
        :func:`with_element_materials`).
    """

    element_mask: jax.Array
    reference_positions: jax.Array
    region_id: jax.Array
    fields: ElementFields
    node_mask: jax.Array
    node_element_count: jax.Array
    name: str = _static("gel")
    region_names: tuple[str, ...] = _static(())
    materials: tuple[GelMaterial, ...] = _static(())

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid size (Nx, Ny, Nz) in elements."""
        return tuple(int(s) for s in np.shape(self.element_mask))

    @property
    def n_elements(self) -> int:
        """Number of active elements."""
        return int(np.count_nonzero(np.asarray(self.element_mask)))


def _node_counts(mask: np.ndarray) -> np.ndarray:
    """Active elements touching each node, shape (Nx+1, Ny+1, Nz+1)."""
    m = np.asarray(mask, dtype=float)
    counts = np.zeros(tuple(s + 1 for s in m.shape))
    X, Y, Z = m.shape
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                counts[a : a + X, b : b + Y, c : c + Z] += m
    return counts


def _check_models(materials: Sequence[GelMaterial], where: str) -> None:
    """Reject materials that mix the per-world model choices."""
    for attribute in ("strand_model", "density_model", "closure_model"):
        values = sorted({getattr(m, attribute) for m in materials})
        if len(values) > 1:
            raise GelbotsInputError(
                f"{attribute} must be the same for all materials of {where}, got {values}"
            )


def from_voxels(
    mask,
    region_map=None,
    materials: Mapping[int, GelMaterial] | GelMaterial | None = None,
    region_names: Mapping[int, str] | None = None,
    origin=(0.0, 0.0, 0.0),
    name: str = "gel",
) -> Gel:
    """A gel from a voxel mask and a region map.

    Parameters
    ----------
    mask : bool array_like, shape (Nx, Ny, Nz)
        Active elements (at least one).
    region_map : int array_like, shape (Nx, Ny, Nz), optional
        Region id of every element (any integers; only active elements count). Default: all 0.
    materials : mapping region id -> GelMaterial, or one GelMaterial for all regions
        Material of every region present in the active elements.
    region_names : mapping region id -> str, optional
        Names of the regions (default ``"region<id>"``; a single region 0 is ``"gel"``).
    origin : sequence of 3 floats
        Reference position of node (0, 0, 0).
    name : str
        Name of the gel.

    Returns
    -------
    Gel

    Raises
    ------
    GelbotsInputError
        On a mask that is not 3-D or empty, a region map of another shape, a region without
        material, or materials that mix model choices.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 3 or min(mask.shape) < 1:
        raise GelbotsInputError(f"mask must be a 3-D array of elements, got shape {mask.shape}")
    if not mask.any():
        raise GelbotsInputError(f"gel {name!r}: mask has no active element")
    if region_map is None:
        region_map = np.zeros(mask.shape, dtype=int)
    region_map = np.asarray(region_map)
    if region_map.shape != mask.shape or not np.issubdtype(region_map.dtype, np.integer):
        raise GelbotsInputError(
            f"gel {name!r}: region_map must be an integer array of shape {mask.shape}, "
            f"got {region_map.dtype} {region_map.shape}"
        )
    ids = sorted(int(i) for i in np.unique(region_map[mask]))
    if materials is None:
        raise GelbotsInputError(f"gel {name!r}: materials are required")
    if isinstance(materials, GelMaterial):
        materials = dict.fromkeys(ids, materials)
    missing = [i for i in ids if i not in materials]
    if missing:
        raise GelbotsInputError(f"gel {name!r}: no material for region id(s) {missing}")
    for i in ids:
        if not isinstance(materials[i], GelMaterial):
            raise GelbotsInputError(f"gel {name!r}: material of region {i} is not a GelMaterial")
    region_names = dict(region_names or {})
    default_names = {0: "gel"} if ids == [0] else {}
    names = tuple(str(region_names.get(i, default_names.get(i, f"region{i}"))) for i in ids)
    if len(set(names)) != len(names):
        raise GelbotsInputError(f"gel {name!r}: region names must be unique, got {names}")
    local_materials = tuple(materials[i] for i in ids)
    _check_models(local_materials, f"gel {name!r}")
    local = np.zeros(mask.shape, dtype=np.int32)
    for k, i in enumerate(ids):
        local[(region_map == i) & mask] = k
    origin = np.asarray(origin, dtype=float)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise GelbotsInputError(f"origin must be 3 finite numbers, got {origin.tolist()}")
    grids = np.meshgrid(*(np.arange(s + 1, dtype=float) for s in mask.shape), indexing="ij")
    reference = np.stack(grids) + origin[:, None, None, None]
    counts = _node_counts(mask)
    return Gel(
        element_mask=mask,
        reference_positions=reference,
        region_id=local,
        fields=element_fields(local, local_materials),
        node_mask=counts > 0,
        node_element_count=counts,
        name=name,
        region_names=names,
        materials=local_materials,
    )


def with_element_materials(gel: Gel, material_map, materials: Sequence[GelMaterial]) -> Gel:
    """The gel with every element's material chosen by a map, its regions kept.

    A region (what a temperature schedule addresses) may so mix materials, e.g. slabs of a
    block with and without loops; :attr:`Gel.materials` becomes the materials its elements use.

    Parameters
    ----------
    gel : Gel
    material_map : int array_like, shape (Nx, Ny, Nz)
        Index into ``materials`` of every element (only active elements count).
    materials : sequence of GelMaterial

    Returns
    -------
    Gel

    Raises
    ------
    GelbotsInputError
        On a map of another shape, an index outside ``materials``, or materials that mix
        model choices.
    """
    mask = np.asarray(gel.element_mask)
    ids = np.asarray(material_map)
    if ids.shape != mask.shape or not np.issubdtype(ids.dtype, np.integer):
        raise GelbotsInputError(
            f"gel {gel.name!r}: material_map must be an integer array of shape {mask.shape}, "
            f"got {ids.dtype} {ids.shape}"
        )
    used = sorted(int(i) for i in np.unique(ids[mask]))
    if used[0] < 0 or used[-1] >= len(materials):
        raise GelbotsInputError(
            f"gel {gel.name!r}: material_map indices {used} outside the {len(materials)} materials"
        )
    chosen = tuple(materials[i] for i in used)
    _check_models(chosen, f"gel {gel.name!r}")
    local = np.zeros(mask.shape, dtype=np.int32)
    for k, i in enumerate(used):
        local[(ids == i) & mask] = k
    return replace(gel, fields=element_fields(local, chosen), materials=chosen)


def _shape3(shape, what: str) -> tuple[int, int, int]:
    try:
        values = tuple(int(s) for s in shape)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{what} must be 3 positive integers, got {shape!r}") from None
    if len(values) != 3 or min(values) < 1 or any(int(s) != s for s in shape):
        raise GelbotsInputError(f"{what} must be 3 positive integers, got {shape!r}")
    return values


def box(
    shape,
    material: GelMaterial,
    origin=(0.0, 0.0, 0.0),
    name: str = "gel",
    region: str = "gel",
) -> Gel:
    """A rectangular gel of ``shape`` elements of one material.

    Parameters
    ----------
    shape : sequence of 3 int
        Elements along x, y, z (each >= 1).
    material : GelMaterial
        Material of all elements.
    origin : sequence of 3 floats
        Reference position of the corner node (0, 0, 0).
    name : str
        Name of the gel.
    region : str
        Name of its single region.

    Returns
    -------
    Gel
    """
    shape = _shape3(shape, "shape")
    return from_voxels(
        np.ones(shape, dtype=bool), None, {0: material}, {0: region}, origin=origin, name=name
    )


@dataclass(frozen=True)
class Block:
    """A rectangular block of elements, placed on a shared grid (for :func:`blocks`).

    Attributes
    ----------
    shape : tuple of 3 int
        Elements along x, y, z.
    offset : tuple of 3 int
        Grid index of the block's first element (may be negative; the grid is shifted).
    material : GelMaterial
        Material of the block.
    region : str
        Region name; blocks with the same name form one region and need the same material.
    """

    shape: tuple[int, int, int]
    offset: tuple[int, int, int]
    material: GelMaterial
    region: str


def blocks(parts: Sequence[Block], name: str = "gel", origin=(0.0, 0.0, 0.0)) -> Gel:
    """A gel made of rectangular blocks on one grid; touching blocks share their nodes.

    Parameters
    ----------
    parts : sequence of Block
        The blocks; they must not overlap.
    name : str
        Name of the gel.
    origin : sequence of 3 floats
        Reference position of the grid node at the smallest block offset.

    Returns
    -------
    Gel

    Raises
    ------
    GelbotsInputError
        On an empty list, overlapping blocks, or one region name with two materials.
    """
    if len(parts) == 0:
        raise GelbotsInputError(f"gel {name!r}: blocks needs at least one block")
    shapes = [_shape3(p.shape, f"block {p.region!r} shape") for p in parts]
    offsets = []
    for p in parts:
        off = np.asarray(p.offset)
        if off.shape != (3,) or not np.issubdtype(off.dtype, np.integer):
            raise GelbotsInputError(f"block {p.region!r}: offset must be 3 integers")
        offsets.append(off.astype(int))
    low = np.min(offsets, axis=0)
    high = np.max([o + np.array(s) for o, s in zip(offsets, shapes, strict=True)], axis=0)
    grid = tuple(int(v) for v in high - low)
    region_map = np.full(grid, -1, dtype=int)
    names: list[str] = []
    materials: dict[int, GelMaterial] = {}
    for p, off, s in zip(parts, offsets, shapes, strict=True):
        if p.region not in names:
            names.append(p.region)
            materials[len(names) - 1] = p.material
        rid = names.index(p.region)
        if materials[rid] != p.material:
            raise GelbotsInputError(
                f"gel {name!r}: region {p.region!r} is given two different materials"
            )
        start = off - low
        view = region_map[
            start[0] : start[0] + s[0], start[1] : start[1] + s[1], start[2] : start[2] + s[2]
        ]
        if np.any(view >= 0):
            other = names[int(view[view >= 0][0])]
            raise GelbotsInputError(f"gel {name!r}: block {p.region!r} overlaps block {other!r}")
        view[...] = rid
    mask = region_map >= 0
    return from_voxels(
        mask,
        np.where(mask, region_map, 0),
        materials,
        dict(enumerate(names)),
        origin=origin,
        name=name,
    )


def patterned_sections(
    loop_material: GelMaterial,
    plain_material: GelMaterial,
    n_sections: int = 8,
    section_shape=(3, 3, 3),
    loops_first: bool = False,
    name: str = "patterned",
) -> Gel:
    """A bar of sections along x with loops in alternate sections (report Fig. 1).

    Parameters
    ----------
    loop_material : GelMaterial
        Material of the sections with loops.
    plain_material : GelMaterial
        Material of the sections without loops.
    n_sections : int
        Number of sections (report: 8).
    section_shape : sequence of 3 int
        Elements of one section along x, y, z.
    loops_first : bool
        Whether section 0 carries loops (then sections 0, 2, 4, ...; else 1, 3, 5, ...).
    name : str
        Name of the gel.

    Returns
    -------
    Gel
        Regions ``"section0"`` ... ``"section<n-1>"`` along x.
    """
    if int(n_sections) != n_sections or n_sections < 1:
        raise GelbotsInputError(f"n_sections = {n_sections!r} must be a positive integer")
    sx, sy, sz = _shape3(section_shape, "section_shape")
    parts = []
    for k in range(int(n_sections)):
        with_loops = (k % 2 == 0) == loops_first
        material = loop_material if with_loops else plain_material
        parts.append(Block((sx, sy, sz), (k * sx, 0, 0), material, f"section{k}"))
    return blocks(parts, name=name)


def face_nodes(gel: Gel, face: str) -> np.ndarray:
    """Active nodes on one face of the gel's bounding box (reference configuration).

    Parameters
    ----------
    gel : Gel
        The gel.
    face : {"x-", "x+", "y-", "y+", "z-", "z+"}
        Which face: the smallest or largest reference coordinate along an axis.

    Returns
    -------
    bool array, shape (Nx+1, Ny+1, Nz+1)
    """
    if face not in FACES:
        raise GelbotsInputError(f"face = {face!r} is not one of {', '.join(FACES)}")
    axis = "xyz".index(face[0])
    active = np.asarray(gel.node_mask)
    index = np.indices(active.shape)[axis]
    target = index[active].min() if face[1] == "-" else index[active].max()
    return active & (index == target)


def face_area_weights(gel: Gel, face: str) -> np.ndarray:
    """Reference area of one face of the gel carried by each of its nodes (tributary areas).

    Every active element with a side on the face (:func:`face_nodes`) gives a quarter of that
    side's reference area (1 Δ0²) to each of the side's four corner nodes, so a uniform
    traction t on the face is the nodal force ``t * weights`` and ``weights.sum()`` is the
    face's reference area.

    Parameters
    ----------
    gel : Gel
        The gel.
    face : {"x-", "x+", "y-", "y+", "z-", "z+"}
        Which face (see :func:`face_nodes`).

    Returns
    -------
    float array, shape (Nx+1, Ny+1, Nz+1)
        Area per node, Δ0².
    """
    nodes = face_nodes(gel, face)
    axis = "xyz".index(face[0])
    plane = int(np.nonzero(np.any(nodes, axis=tuple(a for a in range(3) if a != axis)))[0][0])
    layer = plane if face[1] == "-" else plane - 1
    sides = np.take(np.asarray(gel.element_mask), layer, axis=axis).astype(float) / 4.0
    weights_plane = np.zeros([n + 1 for n in sides.shape])
    for da in (0, 1):
        for db in (0, 1):
            weights_plane[da : da + sides.shape[0], db : db + sides.shape[1]] += sides
    weights = np.zeros(np.shape(gel.node_mask))
    index = [slice(None)] * 3
    index[axis] = plane
    weights[tuple(index)] = weights_plane
    return weights


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class World:
    """Several gels, their stimuli, constraints and engine hooks.

    Build it with :func:`make_world`.

    Attributes
    ----------
    gels : tuple of Gel
        The gels; each has its own node set.
    stimuli : dict of str to Stimulus
        The inputs acting on the gels, by name (:mod:`gelbots.stimuli`); always holds
        ``"temperature"`` (a :class:`~gelbots.stimuli.temperature.Temperature` whose schedule
        columns follow ``region_names``).
    region_index : tuple of int arrays, shape (Nx, Ny, Nz) per gel
        World region of every element (column of per-region tables).
    fixed : tuple of bool arrays, shape (3, Nx+1, Ny+1, Nz+1) per gel
        Velocity components held at zero (clamped nodes: all three; a frictionless wall: the
        wall-normal component; docs/model.md §5).
    external_forces : tuple of float arrays, shape (3, Nx+1, Ny+1, Nz+1) per gel, or None
        Constant (dead-load) force on every node, (kT/v0) Δ0², added to the node forces
        (applied tractions, :meth:`apply_traction`); None = no external force.
    region_names : tuple of str
        World regions: the union of the gels' region names (equal names are one region).
    strand_model, density_model, closure_model : str
        Model choices shared by all materials (docs/model.md §6.4-6.8); static.
    node_velocity : callable or None
        ``node_velocity(positions, forces, drag, active_nodes, t) -> (velocities, aux)``; all
        but ``t`` are tuples over gels of node arrays ((3, ...) for positions, forces and
        velocities; (Nx+1, Ny+1, Nz+1) for drag and the bool ``active_nodes``). ``aux`` is a
        dict of arrays (diagnostics, e.g. contact forces). Default: v = F/drag.
    project : callable or None
        ``project(positions) -> positions`` (tuples over gels), applied after every position
        update (impenetrability). Default: identity.
    extra_energy : callable or None
        ``extra_energy(positions) -> scalar``, added to the free energy before the force
        gradient (steric repulsion between gels). Default: 0. If it has an attribute
        ``node_stiffness(positions) -> tuple of (X, Y, Z) arrays``, the explicit step's stable
        time step adds that stiffness to the elastic one at every node.
    """

    gels: tuple[Gel, ...]
    stimuli: dict[str, Stimulus]
    region_index: tuple[jax.Array, ...]
    fixed: tuple[jax.Array, ...]
    external_forces: tuple[jax.Array, ...] | None = None
    region_names: tuple[str, ...] = _static(())
    strand_model: str = _static("shared-end-to-end")
    density_model: str = _static("saddle")
    closure_model: str = _static("gaussian")
    node_velocity: Callable | None = _static(None)
    project: Callable | None = _static(None)
    extra_energy: Callable | None = _static(None)

    @property
    def materials(self) -> tuple[GelMaterial, ...]:
        """All materials of all gels."""
        return tuple(m for g in self.gels for m in g.materials)

    @property
    def has_gaussian(self) -> bool:
        """Whether any element has neo-Hookean (Gaussian) strands."""
        return any(math.isinf(m.n) for m in self.materials)

    @property
    def has_fjc(self) -> bool:
        """Whether any element has finitely extensible (FJC) strands."""
        return any(math.isfinite(m.n) for m in self.materials)

    @property
    def has_loops(self) -> bool:
        """Whether any element has strands with loops."""
        return any(m.has_loops for m in self.materials)

    @property
    def exact_segments(self) -> tuple[int, int] | None:
        """(n, l) of the loop materials when an "exact" density or closure model is used."""
        if "exact" not in (self.density_model, self.closure_model) or not self.has_loops:
            return None
        pairs = {(m.n, m.l) for m in self.materials if m.has_loops}
        (n, l) = next(iter(pairs))
        return int(n), int(l)

    @property
    def temperature(self) -> Temperature:
        """The temperature stimulus."""
        return self.stimuli[TEMPERATURE]

    def with_schedule(self, temperature) -> World:
        """A copy whose temperature stimulus has another region schedule (or a constant
        temperature in °C); its spatial profiles are kept."""
        stimulus = self.temperature.with_schedule(temperature, self.region_names)
        return self.with_stimulus(TEMPERATURE, stimulus)

    def with_stimulus(self, name: str, stimulus: Stimulus) -> World:
        """A copy with the stimulus ``name`` added or replaced.

        Parameters
        ----------
        name : str
            Its name (the temperature stimulus must be a Temperature).
        stimulus : Stimulus
        """
        if not isinstance(stimulus, Stimulus):
            raise GelbotsInputError(f"stimulus {name!r} must be a Stimulus, got {stimulus!r}")
        if name == TEMPERATURE and not isinstance(stimulus, Temperature):
            raise GelbotsInputError(f"the {TEMPERATURE!r} stimulus must be a Temperature")
        return replace(self, stimuli={**self.stimuli, name: stimulus})

    def with_fixed(self, gel_index: int, components) -> World:
        """A copy with more velocity components held at zero on one gel.

        Parameters
        ----------
        gel_index : int
            Which gel.
        components : bool array_like, shape (3, Nx+1, Ny+1, Nz+1)
            Components to hold (OR-ed with the existing ones).
        """
        gel = self.gels[gel_index]
        components = np.asarray(components, dtype=bool)
        expected = (3, *np.shape(gel.node_mask))
        if components.shape != expected:
            raise GelbotsInputError(
                f"fixed components of gel {gel.name!r} must have shape {expected}, "
                f"got {components.shape}"
            )
        fixed = list(self.fixed)
        fixed[gel_index] = np.asarray(fixed[gel_index]) | components
        return replace(self, fixed=tuple(fixed))

    def clamp(self, gel_index: int, nodes) -> World:
        """A copy with the given nodes of one gel clamped (v = 0; docs/model.md §5).

        Parameters
        ----------
        gel_index : int
            Which gel.
        nodes : bool array_like, shape (Nx+1, Ny+1, Nz+1), or a face name
            Nodes to clamp, or ``"x-"`` ... ``"z+"`` for a whole face.
        """
        if isinstance(nodes, str):
            nodes = face_nodes(self.gels[gel_index], nodes)
        nodes = np.asarray(nodes, dtype=bool)
        return self.with_fixed(gel_index, np.broadcast_to(nodes, (3, *nodes.shape)))

    def frictionless_wall(self, gel_index: int, face: str) -> World:
        """A copy with a frictionless wall on one face: its normal velocity is zero (§5).

        Parameters
        ----------
        gel_index : int
            Which gel.
        face : {"x-", "x+", "y-", "y+", "z-", "z+"}
            The face of the gel's bounding box that slides on the wall.
        """
        nodes = face_nodes(self.gels[gel_index], face)
        components = np.zeros((3, *nodes.shape), dtype=bool)
        components["xyz".index(face[0])] = nodes
        return self.with_fixed(gel_index, components)

    def apply_traction(self, gel_index: int, face: str, traction) -> World:
        """A copy with a constant traction on one face of one gel (a dead load; §9.3).

        The traction is distributed to the face's nodes by their tributary reference areas
        (:func:`face_area_weights`) and added to :attr:`external_forces`.

        Parameters
        ----------
        gel_index : int
            Which gel.
        face : {"x-", "x+", "y-", "y+", "z-", "z+"}
            The face of the gel's bounding box.
        traction : array_like, shape (3,)
            Force per reference area, kT/v0 (its direction is fixed, it does not follow the
            face as the gel deforms).
        """
        gel = self.gels[gel_index]
        traction = np.asarray(traction, dtype=float)
        if traction.shape != (3,) or not np.all(np.isfinite(traction)):
            raise GelbotsInputError(f"traction = {traction.tolist()!r} must be 3 finite numbers")
        added = traction[:, None, None, None] * face_area_weights(gel, face)[None]
        current = self.external_forces or tuple(
            np.zeros((3, *np.shape(g.node_mask))) for g in self.gels
        )
        forces = list(current)
        forces[gel_index] = np.asarray(forces[gel_index]) + added
        return replace(self, external_forces=tuple(forces))

    def with_hooks(self, node_velocity=None, project=None, extra_energy=None) -> World:
        """A copy with engine hooks set (None keeps the current one); see the class doc."""
        return replace(
            self,
            node_velocity=node_velocity or self.node_velocity,
            project=project or self.project,
            extra_energy=extra_energy or self.extra_energy,
        )


def make_world(
    gels: Gel | Sequence[Gel],
    temperature=20.0,
    node_velocity: Callable | None = None,
    project: Callable | None = None,
    extra_energy: Callable | None = None,
) -> World:
    """Assemble a world from gels.

    Parameters
    ----------
    gels : Gel or sequence of Gel
        The gels (names must be unique).
    temperature : float, TemperatureSchedule or Temperature
        Constant temperature in °C, a schedule (uniform, per world region in world order,
        or with named columns), or a whole temperature stimulus (schedule and profiles).
    node_velocity, project, extra_energy : callable, optional
        Engine hooks (see :class:`World`).

    Returns
    -------
    World

    Raises
    ------
    GelbotsInputError
        On no gels, duplicate gel names, mixed model choices, exact chain models with
        several (n, l) pairs, or a schedule that does not match the regions.
    """
    gels = (gels,) if isinstance(gels, Gel) else tuple(gels)
    if not gels:
        raise GelbotsInputError("a world needs at least one gel")
    names = [g.name for g in gels]
    if len(set(names)) != len(names):
        raise GelbotsInputError(f"gel names must be unique, got {names}")
    materials = [m for g in gels for m in g.materials]
    _check_models(materials, "a world")
    first = materials[0]
    if "exact" in (first.density_model, first.closure_model):
        pairs = {(m.n, m.l) for m in materials if m.has_loops}
        if len(pairs) > 1 or any(
            not (float(n).is_integer() and float(l).is_integer()) for n, l in pairs
        ):
            raise GelbotsInputError(
                "exact density/closure models need one integer (n, l) pair for all looped "
                f"materials, got {sorted(pairs)}"
            )
    region_names: list[str] = []
    for g in gels:
        for r in g.region_names:
            if r not in region_names:
                region_names.append(r)
    region_index = tuple(
        np.asarray([region_names.index(r) for r in g.region_names], dtype=np.int32)[
            np.asarray(g.region_id)
        ]
        for g in gels
    )
    fixed = tuple(np.zeros((3, *np.shape(g.node_mask)), dtype=bool) for g in gels)
    return World(
        gels=gels,
        stimuli={TEMPERATURE: _temperature(temperature, region_names)},
        region_index=region_index,
        fixed=fixed,
        region_names=tuple(region_names),
        strand_model=first.strand_model,
        density_model=first.density_model,
        closure_model=first.closure_model,
        node_velocity=node_velocity,
        project=project,
        extra_energy=extra_energy,
    )


def _temperature(temperature, region_names) -> Temperature:
    if isinstance(temperature, Temperature):
        return temperature.with_schedule(temperature.schedule, region_names)
    return temperature_stimulus(temperature, region_names)
