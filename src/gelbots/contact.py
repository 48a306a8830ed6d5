"""Plates, wall friction and gel-gel steric repulsion (docs/model.md §5).

Two kinds of interaction live here:

* **Plates** (impenetrable planes z = bottom_z and z = top_z) act on node *velocities*: a node
  on a plate that is pushed into it gets zero normal velocity and a normal reaction N; its
  tangential velocity follows a friction law. After the position update the nodes are clipped
  back into the gap. :func:`make_plate_hooks` packs both into the engine's velocity and
  projection hooks.
* **Steric repulsion** between different gels is an extra *energy* (node-to-surface penalty),
  added to the free energy before differentiation; :func:`repulsion_energy` is the law for
  one pair, and :func:`gelbots.repulsion.make_repulsion_energy` the engine's
  ``extra_energy(positions_tuple)`` over many gels, with the pairs pruned.

Units: lengths in Δ0, time in τ0, forces in (kT/v0)·Δ0², energies in (kT/v0)·Δ0³, velocities
in Δ0/τ0. Node arrays have shape (3, X, Y, Z) with X = Nx + 1 etc.; element masks (Nx, Ny, Nz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import lru_cache, partial
from numbers import Real
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.errors import GelbotsInputError, require

FrictionLaw = Literal["drag", "coulomb"]
FRICTION_LAWS = ("drag", "coulomb")

_COULOMB_ITERATIONS = 40  # bracket halves each pass: 2**-40 relative width, Newton on top
_TINY = 1e-12  # regularises |x| at 0 (Δ0), far below any physical length
_TIE = 1e-9  # faces whose distance is within this of the minimum share the closest point (Δ0)


# ---------------------------------------------------------------------------------------------
# Plates


@dataclass(frozen=True)
class Plates:
    """Two optional impenetrable, frictional planes normal to z (validated on construction).

    A static (hashable) parameter set: the hooks close over it, so it is a compile-time constant
    of the jitted step.

    Parameters
    ----------
    bottom_z : float or None
        Height of the bottom plate (gel at z >= bottom_z), Δ0; None = no bottom plate.
    top_z : float or None
        Height of the top plate (gel at z <= top_z), Δ0; None = no top plate.
    friction : float
        Friction coefficient of the bottom plate (and of the top one unless ``top_friction`` is
        given), >= 0; 0 is frictionless. Law "drag": ξ_f in τ0/Δ0 (docs/model.md §11 suggests 1e3,
        near no-slip of loaded nodes). Law "coulomb": μ, dimensionless.
    law : {"drag", "coulomb"}
        "drag": load-proportional drag, v_t = F_t / (drag + ξ_f N) (docs/model.md §5).
        "coulomb": regularised Coulomb friction F_fric = −μ N v_t / sqrt(|v_t|² + v_eps²).
    v_eps : float
        Regularising speed of the Coulomb law, Δ0/τ0, > 0: a node below the sliding threshold
        creeps at a speed of order v_eps.
    tolerance : float
        A node is on a plate when it is within this distance of it (or beyond it), Δ0, >= 0.
    top_friction : float or None
        Friction coefficient of the top plate; None = same as ``friction`` (a frictional
        substrate under a frictionless lid: friction=ξ, top_friction=0).
    """

    bottom_z: float | None = None
    top_z: float | None = None
    friction: float = 0.0
    law: FrictionLaw = "drag"
    v_eps: float = 1e-4
    tolerance: float = 1e-6
    top_friction: float | None = None

    def __post_init__(self) -> None:
        for name in ("bottom_z", "top_z"):
            value = getattr(self, name)
            if value is not None:
                require(math.isfinite(value), name, value, "must be finite (or None: no plate)")
        if self.bottom_z is not None and self.top_z is not None:
            require(
                self.top_z > self.bottom_z,
                "top_z",
                self.top_z,
                f"must be > bottom_z = {self.bottom_z!r}",
            )
        _require_coefficient("friction", self.friction)
        if self.top_friction is not None:
            _require_coefficient("top_friction", self.top_friction)
        if self.law not in FRICTION_LAWS:
            raise GelbotsInputError(f"law = {self.law!r} is not one of {', '.join(FRICTION_LAWS)}")
        require(0.0 < self.v_eps < math.inf, "v_eps", self.v_eps, "must be > 0")
        require(0.0 <= self.tolerance < math.inf, "tolerance", self.tolerance, "must be >= 0")

    @property
    def top_coefficient(self) -> float:
        """Friction coefficient acting on the top plate."""
        return self.friction if self.top_friction is None else self.top_friction


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["on_bottom", "on_top", "normal_force", "tangential_force"],
    meta_fields=[],
)
@dataclass(frozen=True)
class PlateContact:
    """Per-node plate contact state of one gel (a JAX pytree).

    Attributes
    ----------
    on_bottom, on_top : bool array (X, Y, Z)
        Active node within ``tolerance`` of (or beyond) the bottom / top plate.
    normal_force : array (X, Y, Z)
        Magnitude N >= 0 of the normal reaction, (kT/v0)Δ0²: max(0, −F_z) on the bottom plate,
        max(0, F_z) on the top plate, 0 off the plates (docs/model.md §5). It pushes +z from the
        bottom plate and −z from the top one. N > 0 marks a loaded (anchoring) node.
    tangential_force : array (2, X, Y, Z)
        Friction force (x, y) the plates exert on the node, (kT/v0)Δ0²; opposite to the
        tangential velocity.
    """

    on_bottom: jax.Array
    on_top: jax.Array
    normal_force: jax.Array
    tangential_force: jax.Array

    def as_dict(self) -> dict[str, jax.Array]:
        """The fields as a dict (the velocity hook's aux_dict)."""
        return {name: getattr(self, name) for name in _CONTACT_FIELDS}


_CONTACT_FIELDS = tuple(f.name for f in fields(PlateContact))


@partial(jax.jit, static_argnames=("plates",))
def plate_velocities(positions, forces, drag, active_nodes, plates: Plates):
    """Node velocities of one gel constrained by the plates, with the contact state.

    A node on a plate that is pushed into it (F_z < 0 on the bottom, F_z > 0 on the top) gets
    zero normal velocity and the normal reaction N; a node on a plate that is pulled away
    leaves it freely (N = 0). Normal velocity otherwise is F_z / drag. The tangential velocity
    follows ``plates.law`` with the load N (docs/model.md §4.5, §5). Inactive nodes get zero velocity
    and no contact.

    Parameters
    ----------
    positions : array (3, X, Y, Z)
        Node positions, Δ0.
    forces : array (3, X, Y, Z)
        Total node forces (elastic, osmotic, repulsion, external), (kT/v0)Δ0².
    drag : array (X, Y, Z)
        Node drag V̄_a / Λ(φ̄_a), so that the free velocity is forces / drag; values at inactive
        nodes are ignored.
    active_nodes : bool array (X, Y, Z)
        Nodes that belong to at least one active element.
    plates : Plates
        Plate geometry and friction law.

    Returns
    -------
    velocities : array (3, X, Y, Z)
        Δ0/τ0.
    contact : PlateContact
        Per-node contact flags and forces.
    """
    drag = jnp.where(active_nodes, drag, 1.0)
    z, fz = positions[2], forces[2]
    on_bottom = _on_plate(z, plates.bottom_z, plates.tolerance, active_nodes, below=True)
    on_top = _on_plate(z, plates.top_z, plates.tolerance, active_nodes, below=False)
    load_bottom = jnp.where(on_bottom, jnp.maximum(0.0, -fz), 0.0)
    load_top = jnp.where(on_top, jnp.maximum(0.0, fz), 0.0)
    pressed = (load_bottom > 0.0) | (load_top > 0.0)
    vz = jnp.where(pressed, 0.0, fz / drag)
    friction_load = plates.friction * load_bottom + plates.top_coefficient * load_top
    if plates.law == "drag":
        vt = _drag_law(forces[:2], drag, friction_load)
    else:
        vt = _coulomb_law(forces[:2], drag, friction_load, plates.v_eps)
    velocities = jnp.where(active_nodes, jnp.concatenate([vt, vz[None]]), 0.0)
    tangential_force = jnp.where(active_nodes, drag * velocities[:2] - forces[:2], 0.0)
    contact = PlateContact(
        on_bottom=on_bottom,
        on_top=on_top,
        normal_force=load_bottom + load_top,
        tangential_force=tangential_force,
    )
    return velocities, contact


@partial(jax.jit, static_argnames=("plates",))
def project_onto_plates(positions, plates: Plates):
    """Clip node heights into [bottom_z, top_z] (impenetrability projection, docs/model.md §5).

    Parameters
    ----------
    positions : array (3, X, Y, Z)
        Node positions, Δ0.
    plates : Plates
        Plate geometry; a missing plate does not clip.

    Returns
    -------
    array (3, X, Y, Z)
        Positions with z in the gap.
    """
    z = jnp.clip(positions[2], min=plates.bottom_z, max=plates.top_z)
    return positions.at[2].set(z)


@lru_cache(maxsize=128)
def make_plate_hooks(plates: Plates):
    """The engine's (velocity hook, projection hook) pair for a set of plates.

    Both hooks take either one gel's arrays or tuples with one entry per gel (all gels between
    the same plates); with tuples they return tuples, and each aux entry is a tuple too.
    Equal plates give the same two hook objects (the call is cached), so worlds built
    separately with equal plates share compiled steps and can share a batch
    (:func:`gelbots.batch.can_batch`).

    Parameters
    ----------
    plates : Plates
        Plate geometry and friction law.

    Returns
    -------
    velocity_hook : callable
        ``velocity_hook(positions, forces, drag, active_nodes, t) -> (velocities, aux)`` with
        the arguments of :func:`plate_velocities` (t, time in τ0, is unused) and aux the
        :class:`PlateContact` fields as a dict: on_bottom, on_top, normal_force,
        tangential_force.
    projection_hook : callable
        ``projection_hook(positions) -> positions``, :func:`project_onto_plates`.
    """

    def velocity_hook(positions, forces, drag, active_nodes, t):
        del t
        if not isinstance(positions, tuple | list):
            velocities, contact = plate_velocities(positions, forces, drag, active_nodes, plates)
            return velocities, contact.as_dict()
        per_gel = [
            plate_velocities(*gel, plates)
            for gel in zip(positions, forces, drag, active_nodes, strict=True)
        ]
        aux = {key: tuple(c.as_dict()[key] for _, c in per_gel) for key in _CONTACT_FIELDS}
        return tuple(v for v, _ in per_gel), aux

    def projection_hook(positions):
        if not isinstance(positions, tuple | list):
            return project_onto_plates(positions, plates)
        return tuple(project_onto_plates(x, plates) for x in positions)

    return velocity_hook, projection_hook


def _on_plate(z, plate_z, tolerance, active_nodes, *, below: bool):
    if plate_z is None:
        return jnp.zeros_like(active_nodes, dtype=bool)
    touching = z <= plate_z + tolerance if below else z >= plate_z - tolerance
    return active_nodes & touching


def _drag_law(tangential_forces, drag, friction_load):
    """v_t = F_t / (drag + ξ_f N) (docs/model.md §5)."""
    return tangential_forces / (drag + friction_load)


def _coulomb_law(tangential_forces, drag, friction_load, v_eps):
    """Regularised Coulomb friction solved node-wise.

    Force balance drag·v_t + μN v_t / sqrt(|v_t|² + v_eps²) = F_t makes v_t parallel to F_t;
    its magnitude s solves g(s) = drag·s + μN s / sqrt(s² + v_eps²) − |F_t| = 0, with g
    increasing and concave on s >= 0 and a unique root in [max(|F_t| − μN, 0)/drag, |F_t|/drag].
    Below the threshold (|F_t| < μN) s is of order v_eps; above it s ≈ (|F_t| − μN)/drag.
    """
    f = jnp.sqrt(jnp.sum(tangential_forces**2, axis=0))
    speed = _coulomb_speed(f, drag, friction_load, v_eps)
    initial_mobility = 1.0 / (drag + friction_load / v_eps)  # lim s/f as f -> 0
    f_safe = jnp.where(f > 0.0, f, 1.0)
    mobility = jnp.where(f > 0.0, speed / f_safe, initial_mobility)
    return mobility * tangential_forces


def _coulomb_speed(f, drag, load, v_eps):
    """Root s of g(s) = drag s + load s / sqrt(s² + v_eps²) − f (see :func:`_coulomb_law`).

    Safeguarded Newton with a fixed number of passes (jit-friendly): since g is concave, a
    Newton step from a point left of the root stays left of it (``lo``); each pass also
    bisects [Newton point, hi] and keeps the half that holds the root, so the bracket at least
    halves per pass while Newton converges quadratically near the root.
    """

    def g(s):
        return drag * s + load * s / jnp.sqrt(s**2 + v_eps**2) - f

    def g_prime(s):
        return drag + load * v_eps**2 / (s**2 + v_eps**2) ** 1.5

    def one_pass(_, bracket):
        lo, hi = bracket
        newton = jnp.minimum(lo - g(lo) / g_prime(lo), hi)
        mid = 0.5 * (newton + hi)
        left_of_root = g(mid) < 0.0
        return jnp.where(left_of_root, mid, newton), jnp.where(left_of_root, hi, mid)

    lo = jnp.maximum(f - load, 0.0) / drag
    hi = f / drag
    lo, _ = jax.lax.fori_loop(0, _COULOMB_ITERATIONS, one_pass, (lo, hi))
    return lo


# ---------------------------------------------------------------------------------------------
# Gel-gel steric repulsion


@partial(jax.tree_util.register_dataclass, data_fields=["cutoff", "strength"], meta_fields=[])
@dataclass(frozen=True)
class RepulsionParams:
    """Steric repulsion law U = ε_r (1 − s/r_c)² for s < r_c (docs/model.md §5), a JAX pytree.

    Validated when built from Python numbers (inside jitted code the fields are tracers, so a
    sweep or a gradient over them needs no recompilation).

    Parameters
    ----------
    cutoff : float
        Range r_c, Δ0, > 0 (default 0.5).
    strength : float
        ε_r, (kT/v0)Δ0³, > 0; default 10 c0 Δ0³ for the default gel c0 v0 = 1e-3. The force at
        contact (s = 0) is 2 ε_r / r_c and grows linearly with the penetration depth.
    """

    cutoff: float = 0.5
    strength: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("cutoff", "strength"):
            value = getattr(self, name)
            if isinstance(value, Real):
                require(0.0 < value < math.inf, name, value, "must be > 0")


@partial(
    jax.tree_util.register_dataclass,
    data_fields=["quads", "nodes"],
    meta_fields=["grid_shape"],
)
@dataclass(frozen=True, eq=False)
class GelSurface:
    """Boundary of one gel: outward-oriented quads and the nodes on them (a JAX pytree).

    Attributes
    ----------
    quads : int array (Q, 4)
        Flat (C-order) indices into the node grid of each boundary face's corners, ordered
        counter-clockwise seen from outside, so (r1 − r0) × (r3 − r0) points out of the gel.
    nodes : int array (P,)
        Sorted flat indices of the nodes on the boundary.
    grid_shape : tuple of int
        Node grid shape (X, Y, Z) = (Nx + 1, Ny + 1, Nz + 1).
    """

    quads: np.ndarray
    nodes: np.ndarray
    grid_shape: tuple[int, int, int]


def boundary_surface(mask) -> GelSurface:
    """Boundary quads and nodes of a voxel gel.

    A face of an active element is on the boundary when the element across it is inactive or
    outside the grid.

    Parameters
    ----------
    mask : bool array (Nx, Ny, Nz)
        Active elements of the gel.

    Returns
    -------
    GelSurface
        The outward-oriented boundary quads and their nodes.
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 3:
        raise GelbotsInputError(f"mask has shape {mask.shape}; expected (Nx, Ny, Nz)")
    if not mask.any():
        raise GelbotsInputError("mask has no active element")
    grid_shape = tuple(int(n) + 1 for n in mask.shape)
    quads = np.concatenate(
        [_exposed_faces(mask, axis, side, grid_shape) for axis in range(3) for side in (0, 1)]
    )
    return GelSurface(quads=quads, nodes=np.unique(quads), grid_shape=grid_shape)


def _exposed_faces(mask, axis: int, side: int, grid_shape) -> np.ndarray:
    """Quads of the element faces normal to ``axis`` on ``side`` (0: −, 1: +) with no neighbour."""
    padded = np.pad(mask, 1)
    shift = [slice(1, -1)] * 3
    shift[axis] = slice(2, None) if side else slice(0, -2)
    elements = np.argwhere(mask & ~padded[tuple(shift)])  # (E, 3)
    b, c = (axis + 1) % 3, (axis + 2) % 3
    loop = [(0, 0), (1, 0), (1, 1), (0, 1)] if side else [(0, 0), (0, 1), (1, 1), (1, 0)]
    corners = []
    for db, dc in loop:
        offset = np.zeros(3, dtype=int)
        offset[axis], offset[b], offset[c] = side, db, dc
        corners.append(np.ravel_multi_index((elements + offset).T, grid_shape))
    return np.stack(corners, axis=1)


@jax.jit
def signed_distance(points, positions, surface: GelSurface):
    """Signed distance of points to the boundary surface of a gel (negative inside).

    Each quad is split into the triangles (0, 1, 2) and (0, 2, 3); the distance is the exact
    point-triangle distance, minimised over all triangles. Where the nearest point is inside a
    triangle the result is the height above its plane along the outward normal (smooth through
    the surface, so the gradient at contact is the normal). Where it lies on an edge or corner
    the sign is that of (p − c)·n summed over the quads sharing the nearest point c (n = unit
    quad normal from the diagonals): for a voxel surface this is the angle-weighted
    pseudo-normal test. Cost O(P·Q) in memory and time.

    Parameters
    ----------
    points : array (3, P)
        Query points, Δ0.
    positions : array (3, X, Y, Z)
        Node positions of the gel, Δ0.
    surface : GelSurface
        The gel's boundary.

    Returns
    -------
    array (P,)
        Signed distance, Δ0; continuous, with a gradient almost everywhere.
    """
    flat = positions.reshape(3, -1)
    r0, r1, r2, r3 = (
        tuple(flat[k, surface.quads[:, i]][None, :] for k in range(3)) for i in range(4)
    )
    p = tuple(points[k][:, None] for k in range(3))  # components (P, 1); corners (1, Q)
    return distance_to_quads(p, (r0, r1, r2, r3))


def distance_to_quads(p, corners):
    """Signed distance of points to sets of quads (the core of :func:`signed_distance`).

    Parameters
    ----------
    p : 3-tuple of arrays (P, 1)
        Point components, Δ0.
    corners : 4-tuple of 3-tuples of arrays (1, Q) or (P, Q)
        Components of the quad corners r0..r3 (outward counter-clockwise), one row for all
        points or one row of candidate quads per point, Δ0.

    Returns
    -------
    array (P,)
        Signed distance of every point to its quads (negative inside), Δ0.
    """
    r0, r1, r2, r3 = corners
    height_1, inside_1 = _plane_query(p, r0, r1, r2)  # (P, Q)
    height_2, inside_2 = _plane_query(p, r0, r2, r3)
    edge_point, edge_dist2 = _closest_on_segments(
        p, ((r0, r1), (r1, r2), (r2, r3), (r3, r0), (r0, r2))
    )
    plane_1 = jnp.where(inside_1, height_1**2, jnp.inf)
    plane_2 = jnp.where(inside_2, height_2**2, jnp.inf)
    use_1 = plane_1 <= jnp.minimum(plane_2, edge_dist2)
    use_2 = ~use_1 & (plane_2 <= edge_dist2)
    in_plane = use_1 | use_2
    dist2 = jnp.where(use_1, plane_1, jnp.where(use_2, plane_2, edge_dist2))  # (P, Q)
    height = jnp.where(use_1, height_1, height_2)

    is_nearest = jnp.arange(dist2.shape[1]) == jnp.argmin(dist2, axis=1)[:, None]  # (P, Q)
    nearest2 = jnp.sum(jnp.where(is_nearest, dist2, 0.0), axis=1)
    normal = _unit(_cross(_sub(r2, r0), _sub(r3, r1)))  # (1, Q) each
    side_q = jnp.where(in_plane, height, _dot(_sub(p, edge_point), normal))
    sharing = jnp.sqrt(dist2) <= jnp.sqrt(nearest2)[:, None] + _TIE
    side = jnp.sum(jnp.where(sharing, side_q, 0.0), axis=1)
    nearest = jnp.sqrt(nearest2 + _TINY**2)
    off_plane = jnp.where(side < 0.0, -nearest, nearest)
    on_plane = jnp.sum(jnp.where(is_nearest, height, 0.0), axis=1)
    use_plane = jnp.any(is_nearest & in_plane, axis=1)
    return jnp.where(use_plane, on_plane, off_plane)


def _plane_query(p, a, b, c):
    """Height of p above the plane of triangle abc (along (b − a) × (c − a)) and whether it
    projects inside the triangle; vectors are 3-tuples of broadcasting arrays."""
    ab, ac, ap = _sub(b, a), _sub(c, a), _sub(p, a)
    n = _cross(ab, ac)
    nn = _dot(n, n)
    w_c = _dot(_cross(ab, ap), n) / nn  # barycentric coordinates of the projection
    w_b = _dot(_cross(ap, ac), n) / nn
    inside = (w_b >= 0.0) & (w_c >= 0.0) & (w_b + w_c <= 1.0)
    return _dot(ap, n) / jnp.sqrt(nn), inside


def _closest_on_segments(p, segments):
    """Nearest point to p over several segments (a, b), and its squared distance."""
    best_point, best = None, None
    for a, b in segments:
        ab = _sub(b, a)
        t = jnp.clip(_dot(_sub(p, a), ab) / _dot(ab, ab), 0.0, 1.0)
        point = tuple(a_k + t * ab_k for a_k, ab_k in zip(a, ab, strict=True))
        offset = _sub(p, point)
        dist2 = _dot(offset, offset)
        if best is None:
            best_point, best = point, dist2
        else:
            closer = dist2 < best
            best_point = tuple(
                jnp.where(closer, new, old) for new, old in zip(point, best_point, strict=True)
            )
            best = jnp.minimum(dist2, best)
    return best_point, best


def _sub(u, v):
    return tuple(u_k - v_k for u_k, v_k in zip(u, v, strict=True))


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _unit(v):
    norm = jnp.sqrt(_dot(v, v))
    return tuple(v_k / norm for v_k in v)


def _surface_points(positions, surface: GelSurface):
    return positions.reshape(3, -1)[:, surface.nodes]


def repulsion_penalty(s, params: RepulsionParams):
    """ε_r (1 − s/r_c)² for s < r_c, else 0 (docs/model.md §5); keeps growing for s < 0."""
    return params.strength * jnp.maximum(0.0, 1.0 - s / params.cutoff) ** 2


@jax.jit
def repulsion_energy(
    positions_a, positions_b, surface_a: GelSurface, surface_b: GelSurface, params: RepulsionParams
):
    """Steric repulsion energy between two gels (symmetric in a and b).

    U = Σ_{nodes of A} ε_r (1 − s_B/r_c)² + Σ_{nodes of B} ε_r (1 − s_A/r_c)², over the terms
    with s < r_c, where s_B is the signed distance of a boundary node of A to the boundary of B
    (:func:`signed_distance`; negative inside B). The penalty keeps rising past the surface, so
    a node that crosses is pushed back harder the deeper it goes: a contact carrying a load F
    settles at s = r_c (1 − F r_c / (2 ε_r)), outside the other gel while F < 2 ε_r / r_c
    (0.04 (kT/v0)Δ0² by default; elastic node forces of a c0 v0 = 1e-3 gel are of order 1e-3).
    Each node feels only its nearest face, so sliding along a flat surface costs nothing.
    Pairs whose bounding boxes are r_c or more apart are skipped (``lax.cond``) before the
    O(P·Q) all-pairs evaluation (P boundary nodes, Q boundary quads). Edge-edge crossings
    without a node inside are not detected.

    Parameters
    ----------
    positions_a, positions_b : array (3, X, Y, Z)
        Node positions of the two gels (own grids), Δ0.
    surface_a, surface_b : GelSurface
        Their boundaries (:func:`boundary_surface`).
    params : RepulsionParams
        Range and strength.

    Returns
    -------
    scalar
        Energy, (kT/v0)Δ0³.
    """
    points_a = _surface_points(positions_a, surface_a)
    points_b = _surface_points(positions_b, surface_b)
    gap = jnp.max(
        jnp.maximum(
            jnp.min(points_a, axis=1) - jnp.max(points_b, axis=1),
            jnp.min(points_b, axis=1) - jnp.max(points_a, axis=1),
        )
    )

    def near():
        s_ab = signed_distance(points_a, positions_b, surface_b)
        s_ba = signed_distance(points_b, positions_a, surface_a)
        return jnp.sum(repulsion_penalty(s_ab, params)) + jnp.sum(repulsion_penalty(s_ba, params))

    return jax.lax.cond(gap < params.cutoff, near, lambda: jnp.zeros((), points_a.dtype))


def _require_coefficient(name: str, value: float) -> None:
    require(0.0 <= value < math.inf, name, value, "must be >= 0 (0 = frictionless)")
