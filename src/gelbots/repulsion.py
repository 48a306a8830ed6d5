"""Steric repulsion between many gels with the pairs pruned inside the compiled step.

The law is that of :func:`gelbots.contact.repulsion_energy` (docs/model.md §5): every boundary
node of gel A within the range r_c of the boundary of gel B adds ε_r (1 − s/r_c)², s its signed
distance to B's surface. Evaluating it for every pair of gels and every node against every
face costs O(G² P Q) per step (G gels, P boundary nodes, Q boundary quads each). Here, with
static sizes (so the step compiles once and stays vmappable and free of host callbacks):

1. **Gel pairs**: the axis-aligned bounding boxes of the gels' boundary nodes, inflated by r_c,
   give the ordered pairs (A, B) that can interact; at most ``max_pairs`` of them (∝ G) are
   kept in slots (``jnp.nonzero`` with a fixed size; unused slots are masked).
2. **Nodes and faces of a pair** (every slot at once, ``vmap``; no gradient flows here): the
   boundary nodes of A within r_c of B's box (only they can feel B; at most ``pair_points``),
   the faces of B whose centres are near enough to A's box to be the nearest face of such a
   node (at most ``pair_quads``), and for every such node the face whose centre is nearest.
3. **Contacts**: the (slot, node) entries that can feel the other gel, compacted over all slots
   into ``contacts`` (∝ G) entries. For each, the signed distance is the exact one
   (:func:`gelbots.contact.distance_to_quads`) to the nearest-centred face and the faces that
   share a corner with it (8 on a flat face, at most 9 on a bot): on a voxel surface they hold
   the nearest point and every face sharing it (a flat face, a vertex, a convex edge or corner,
   a concave edge).

So a step costs O(G) whatever the number of pairs in contact, and the exact distances, the
only part the force gradient flows through, are computed for the close nodes only.
The sizes bound the work per step, not the result, while they hold every close node, face and
pair; :func:`pair_budget_overflow` checks a configuration after the fact (a run's frames).
Units: lengths in Δ0, energies in (kT/v0)Δ0³.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import permutations

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.contact import (
    GelSurface,
    RepulsionParams,
    distance_to_quads,
    repulsion_penalty,
)
from gelbots.errors import GelbotsInputError

#: Interacting neighbours per gel that the pair slots hold (ordered slots = this × gels).
MAX_NEIGHBOURS = 4
#: Boundary nodes of one gel within r_c of another's box (a bot's end face has 45).
PAIR_POINTS = 96
#: Boundary faces of the other gel that can be the nearest face of those nodes (a bot's end
#: face and the first ring of its sides: 56).
PAIR_QUADS = 80
#: Close nodes per gel, summed over its neighbours (a bot between two others: 2 x 45).
CONTACTS_PER_GEL = 96
_FAR = 1e6  # offset of padding faces, Δ0


@dataclass(frozen=True, eq=False)
class PairBudget:
    """The static sizes of the pruned repulsion (see the module doc).

    Attributes
    ----------
    max_pairs : int
        Ordered gel pairs evaluated per step.
    pair_points, pair_quads : int
        Nodes of A and faces of B per pair.
    contacts : int
        Close nodes over all pairs.
    """

    max_pairs: int
    pair_points: int
    pair_quads: int
    contacts: int


def pair_budget(surfaces: Sequence[GelSurface], max_neighbours: int = MAX_NEIGHBOURS):
    """The sizes of :func:`make_repulsion_energy` for a set of gel surfaces."""
    n = len(surfaces)
    points = max(s.nodes.size for s in surfaces)
    quads = max(s.quads.shape[0] for s in surfaces)
    return PairBudget(
        max_pairs=min(n * (n - 1), max_neighbours * n),
        pair_points=min(points, PAIR_POINTS),
        pair_quads=min(quads, PAIR_QUADS),
        contacts=min(n * points, CONTACTS_PER_GEL * n),
    )


def corner_neighbours(surface: GelSurface) -> list[np.ndarray]:
    """The other boundary quads that share a corner with each boundary quad (sorted)."""
    owners: dict[int, set[int]] = {}
    for q, quad in enumerate(surface.quads):
        for node in quad:
            owners.setdefault(int(node), set()).add(q)
    return [
        np.array(sorted(set().union(*(owners[int(n)] for n in quad)) - {q}), dtype=np.int32)
        for q, quad in enumerate(surface.quads)
    ]


def _padded_surfaces(surfaces: Sequence[GelSurface]):
    """Node and quad-corner indices of every gel padded to common sizes, with validity masks,
    and every quad's corner neighbours (-1 pads): node_index (G, P), node_valid (G, P),
    quad_index (G, Q, 4), quad_valid (G, Q), neighbours (G, Q, V)."""
    points = max(s.nodes.size for s in surfaces)
    quads = max(s.quads.shape[0] for s in surfaces)
    around = [corner_neighbours(s) for s in surfaces]
    width = max(len(n) for gel in around for n in gel)
    node_index = np.zeros((len(surfaces), points), dtype=np.int32)
    quad_index = np.zeros((len(surfaces), quads, 4), dtype=np.int32)
    node_valid = np.zeros((len(surfaces), points), dtype=bool)
    quad_valid = np.zeros((len(surfaces), quads), dtype=bool)
    neighbours = np.full((len(surfaces), quads, width), -1, dtype=np.int32)
    for g, (s, gel_around) in enumerate(zip(surfaces, around, strict=True)):
        node_index[g, : s.nodes.size] = s.nodes
        quad_index[g, : s.quads.shape[0]] = s.quads
        node_valid[g, : s.nodes.size] = True
        quad_valid[g, : s.quads.shape[0]] = True
        for q, others in enumerate(gel_around):
            neighbours[g, q, : others.size] = others
    return node_index, node_valid, quad_index, quad_valid, neighbours


def _box_distance(points, lo, hi):
    """Euclidean distance of points (3, N) to the box [lo, hi] (3,), 0 inside; shape (N,).

    Written per component: XLA on CPU reduces a short leading axis slowly."""
    squared = 0.0
    for k in range(3):
        squared = squared + jnp.maximum(jnp.maximum(lo[k] - points[k], points[k] - hi[k]), 0.0) ** 2
    return jnp.sqrt(squared)


def _first(mask, count: int):
    """Indices of the first ``count`` True entries of ``mask`` (padded with 0) and whether
    each slot holds one."""
    (index,) = jnp.nonzero(mask, size=count, fill_value=0)
    return index, jnp.arange(count) < jnp.sum(mask)


def _pair_candidates(points, point_valid, centres, quad_valid, box_b, reach, budget):
    """Stage 2 for one slot (A, B): the nodes of A within r_c of B's box, and the faces of B
    near enough to them to be the nearest face of one.

    points (3, P), point_valid (P,) of A; centres (3, Q), quad_valid (Q,) of B's faces; box_b
    = (lo, hi) of B inflated by r_c, each (3,); reach: how far from those nodes the nearest
    face's centre can be, Δ0. Returns chosen (Pk,) node indices, feels (Pk,) bool (a node is
    there), faces (Qk,) face indices, face_used (Qk,) bool.
    """
    chosen, feels = _first(point_valid & (_box_distance(points, *box_b) <= 0.0), budget.pair_points)
    close = points[:, chosen]
    lo = jnp.min(jnp.where(feels, close, jnp.inf), axis=1) - reach
    hi = jnp.max(jnp.where(feels, close, -jnp.inf), axis=1) + reach
    faces, face_used = _first(
        quad_valid & (_box_distance(centres, lo, hi) <= 0.0), budget.pair_quads
    )
    return chosen, feels, faces, face_used


def make_repulsion_energy(
    gel_surfaces: Sequence[GelSurface],
    params: RepulsionParams | None = None,
    max_neighbours: int = MAX_NEIGHBOURS,
    excluded: frozenset = frozenset(),
):
    """The engine's ``extra_energy``: steric repulsion between every pair of gels, pruned.

    Parameters
    ----------
    gel_surfaces : sequence of GelSurface
        Boundary of each gel (:func:`gelbots.contact.boundary_surface`), in the order of the
        positions tuple.
    params : RepulsionParams, optional
        Range and strength; defaults to ``RepulsionParams()``.
    max_neighbours : int
        Interacting neighbours per gel the pair slots hold (:func:`pair_budget`).
    excluded : frozenset of (int, int)
        Gel pairs (either order) that do not repel: glued ones (:mod:`gelbots.glue`).

    Returns
    -------
    callable
        ``extra_energy(positions_tuple) -> scalar``, (kT/v0)Δ0³; positions_tuple[i] has shape
        (3, X_i, Y_i, Z_i). Equal to the sum of :func:`gelbots.contact.repulsion_energy` over
        all pairs while the budget holds every close node, face and pair. Its attribute
        ``node_stiffness(positions_tuple)`` estimates the stiffness per node (the engine's
        stable time step includes it: the penalty is far stiffer than a soft gel), and
        ``contact_report(positions_tuple)`` gives the force between every pair and the
        smallest gap (a run's summary).
    """
    surfaces = tuple(gel_surfaces)
    params = RepulsionParams() if params is None else params
    budget = pair_budget(surfaces, max_neighbours)
    node_index, node_valid, quad_index, quad_valid, neighbours = _padded_surfaces(surfaces)
    offsets = np.cumsum([0] + [int(np.prod(s.grid_shape)) for s in surfaces])[:-1]
    global_nodes = jnp.asarray(node_index + offsets[:, None])  # (G, P) into the joined nodes
    global_quads = jnp.asarray(quad_index + offsets[:, None, None])  # (G, Q, 4)
    node_valid, quad_valid, neighbours = (
        jnp.asarray(a) for a in (node_valid, quad_valid, neighbours)
    )
    pairs = jnp.asarray(np.array(repelling_pairs(len(surfaces), excluded), np.int32).reshape(-1, 2))
    node_gel = jnp.asarray(  # the gel of every joined node
        np.repeat(np.arange(len(surfaces)), [int(np.prod(s.grid_shape)) for s in surfaces])
    )

    def extra_energy(positions_tuple):
        if len(positions_tuple) != len(surfaces):
            raise GelbotsInputError(
                f"positions_tuple has {len(positions_tuple)} gels; expected {len(surfaces)}"
            )
        if pairs.shape[0] == 0:
            return jnp.zeros(())
        nodes = jnp.concatenate([x.reshape(3, -1) for x in positions_tuple], axis=1)  # (3, N)
        points = nodes[:, global_nodes]  # (3, G, P)
        corners = nodes[:, global_quads]  # (3, G, Q, 4)
        slots, used, box = _slots(jax.lax.stop_gradient(points))
        # no pair close (unbatched: the rest is skipped)
        return jax.lax.cond(
            jnp.any(used),
            lambda: _close_pairs_energy(nodes, points, corners, slots, used, box),
            lambda: jnp.zeros((), nodes.dtype),
        )

    def _close_pairs_energy(nodes, points, corners, slots, used, box):
        p, quad_corners, live, _, _ = _close_terms(nodes, points, corners, slots, used, box)
        s = distance_to_quads(p, quad_corners)
        return jnp.sum(jnp.where(live, repulsion_penalty(s, params), 0.0))

    def _close_terms(nodes, points, corners, slots, used, box):
        """Stage 3's inputs: every contact entry's node p (3-tuple of (C, 1)), the corners
        of its candidate faces (4-tuple of 3-tuples of (C, 1 + V)), whether it holds a node
        (C,), the gel of the node and the gel of the faces (C,) each."""
        points_a, faces, face_used, face_gel, live = _contacts(
            jax.lax.stop_gradient(points), jax.lax.stop_gradient(corners), slots, used, box
        )
        p = tuple(nodes[k][points_a][:, None] for k in range(3))  # (C, 1) each
        # the nearest-centred face of each contact node, among its slot's faces (no gradient)
        centres = jax.lax.stop_gradient(0.25 * jnp.sum(corners, axis=3))  # (3, G, Q)
        offset2 = sum(
            (jax.lax.stop_gradient(p[k]) - centres[k][face_gel[:, None], faces]) ** 2
            for k in range(3)
        )  # (C, Qk)
        nearest = jnp.argmin(jnp.where(face_used, offset2, jnp.inf), axis=1)
        face = jnp.take_along_axis(faces, nearest[:, None], axis=1)[:, 0]  # (C,)
        candidates = jnp.concatenate([face[:, None], neighbours[face_gel, face]], axis=1)
        pad = jnp.where(candidates >= 0, 0.0, _FAR)  # padding faces: never the nearest
        corner_nodes = global_quads[face_gel[:, None], jnp.maximum(candidates, 0)]  # (C, 1+V, 4)
        quad_corners = tuple(
            tuple(nodes[k][corner_nodes[..., i]] + pad for k in range(3)) for i in range(4)
        )
        return p, quad_corners, live, node_gel[points_a], face_gel

    def _slots(points):
        """Stage 1 from points (3, G, P): the slots (K,) of the close ordered pairs, whether
        each is used, and the gels' boxes (lo, hi), (G, 3) each."""
        valid = node_valid[None, :, :]
        lo = jnp.min(jnp.where(valid, points, jnp.inf), axis=2).T  # (G, 3)
        hi = jnp.max(jnp.where(valid, points, -jnp.inf), axis=2).T
        a, b = pairs[:, 0], pairs[:, 1]
        gap = jnp.max(jnp.maximum(lo[a] - hi[b], lo[b] - hi[a]), axis=1)
        slots, used = _first(gap < params.cutoff, budget.max_pairs)
        return slots, used, (lo, hi)

    def _contacts(points, corners, slots, used, box):
        """Stages 2-3 without a gradient, from points (3, G, P) and corners (3, G, Q, 4):
        for every contact entry (C,) its node (an index into the joined nodes), the faces of
        the other gel it is tested against (C, Qk) and which are there, that gel, and whether
        the entry holds a node."""
        points = jnp.moveaxis(points, 0, 1)  # (G, 3, P)
        lo, hi = box
        i, j = pairs[slots, 0], pairs[slots, 1]
        centres = jnp.moveaxis(0.25 * jnp.sum(corners, axis=3), 0, 1)  # (G, 3, Q)
        diagonal2 = sum((corners[k, :, :, 2] - corners[k, :, :, 0]) ** 2 for k in range(3))
        half_diagonal = 0.5 * jnp.sqrt(jnp.max(jnp.where(quad_valid, diagonal2, 0.0), axis=1))
        # the nearest face of a node within r_c of B has its centre within r_c + half a
        # diagonal of it
        reach = params.cutoff + half_diagonal[j]  # (K,)
        chosen, feels, faces, face_used = jax.vmap(
            _pair_candidates, in_axes=(0, 0, 0, 0, 0, 0, None)
        )(
            points[i],
            node_valid[i],
            centres[j],
            quad_valid[j],
            (lo[j] - params.cutoff, hi[j] + params.cutoff),
            reach,
            budget,
        )
        entry, live = _first((feels & used[:, None]).reshape(-1), budget.contacts)
        slot, column = entry // budget.pair_points, entry % budget.pair_points
        points_a = global_nodes[i[slot], chosen[slot, column]]
        return points_a, faces[slot], face_used[slot], j[slot], live

    def node_stiffness(positions_tuple):
        """An estimate of the repulsion's stiffness at every node, for the explicit step's
        stability bound (the engine adds it to the elastic one): 2 x the penalty's curvature
        2 ε_r / r_c² (a node's own term and the reaction of the facing node) for every other
        gel within r_c of whose box the node lies; a tuple of (X, Y, Z) arrays,
        (kT/v0) Δ0. No gradient flows through it."""
        nodes = jax.lax.stop_gradient(
            jnp.concatenate([x.reshape(3, -1) for x in positions_tuple], axis=1)
        )
        count = jnp.zeros(nodes.shape[1])
        if pairs.shape[0] > 0:
            points = nodes[:, global_nodes]
            slots, used, (lo, hi) = _slots(points)
            i, j = pairs[slots, 0], pairs[slots, 1]
            near = jax.vmap(_box_distance, in_axes=(1, 0, 0))(
                points[:, i], lo[j] - params.cutoff, hi[j] + params.cutoff
            )  # (K, P)
            felt = (near <= 0.0) & node_valid[i] & used[:, None]
            count = count.at[global_nodes[i]].add(felt.astype(count.dtype))
        stiffness = 4.0 * params.strength / params.cutoff**2 * count
        sizes = [int(np.prod(x.shape[1:])) for x in positions_tuple]
        pieces = jnp.split(stiffness, np.cumsum(sizes)[:-1])
        return tuple(k.reshape(x.shape[1:]) for k, x in zip(pieces, positions_tuple, strict=True))

    def contact_report(positions_tuple):
        """The force between every pair of gels and the smallest gap, for a run's summary.

        Returns ``forces`` (G, G, 3), the force on gel a from gel b summed over the nodes
        of a (−∂U_ab/∂x_a; forces[b, a] = −forces[a, b]; 0 for pairs out of range and for
        excluded ones), (kT/v0) Δ0², and ``gap`` (scalar), the smallest signed distance
        of a boundary node to another gel's surface (negative: a node inside), Δ0; at least
        r_c where no node is within r_c of another gel (the gap of the nearest pair's boxes,
        or r_c itself when boxes are within range but no node is); inf without repelling
        pairs. Exact while the budget holds (as the energy). Entry k (a node of gel a
        against faces of gel b) contributes −∂E_k/∂p_k to forces[a, b] and its negative to
        forces[b, a] (E_k is translation-invariant: its gradient over the faces' corners
        sums to −∂E_k/∂p_k). Not differentiable; vmappable over frames.
        """
        count = len(surfaces)
        forces = jnp.zeros((count, count, 3))
        if pairs.shape[0] == 0:
            return forces, jnp.asarray(jnp.inf)
        nodes = jax.lax.stop_gradient(
            jnp.concatenate([x.reshape(3, -1) for x in positions_tuple], axis=1)
        )
        points, corners = nodes[:, global_nodes], nodes[:, global_quads]
        slots, used, box = _slots(points)
        p, quad_corners, live, gel_a, gel_b = _close_terms(nodes, points, corners, slots, used, box)

        def entry_energy(p):
            s = distance_to_quads(p, quad_corners)
            return jnp.sum(jnp.where(live, repulsion_penalty(s, params), 0.0)), s

        gradient, s = jax.grad(entry_energy, has_aux=True)(p)
        on_node = -jnp.where(live[:, None], jnp.concatenate(gradient, axis=1), 0.0)  # (C, 3)
        forces = forces.at[gel_a, gel_b].add(on_node).at[gel_b, gel_a].add(-on_node)
        lo, hi = box
        a, b = pairs[:, 0], pairs[:, 1]
        box_gap = jnp.min(jnp.max(jnp.maximum(lo[a] - hi[b], lo[b] - hi[a]), axis=1))
        close = jnp.min(jnp.where(live, s, jnp.inf))
        return forces, jnp.minimum(close, jnp.maximum(box_gap, params.cutoff))

    extra_energy.node_stiffness = node_stiffness
    extra_energy.contact_report = contact_report
    return extra_energy


def repelling_pairs(gels: int, excluded: frozenset = frozenset()) -> list[tuple[int, int]]:
    """The ordered gel pairs (A, B), A != B, of ``gels`` gels that repel: all but the
    ``excluded`` ones (either order)."""
    return [
        (a, b)
        for a, b in permutations(range(gels), 2)
        if (a, b) not in excluded and (b, a) not in excluded
    ]


def smallest_box_gap(gel_surfaces, positions, excluded=frozenset()) -> float:
    """The smallest gap between the bounding boxes of two repelling gels' boundary nodes
    over a stack of frames: what stage 1 compares with r_c (pairs farther apart than r_c
    do not interact).

    Parameters
    ----------
    gel_surfaces : sequence of GelSurface
    positions : sequence of array (F, 3, X, Y, Z)
        Node positions of every gel at F frames, Δ0.
    excluded : frozenset of (int, int)
        Gel pairs that do not repel (:func:`make_repulsion_energy`).

    Returns
    -------
    float
        The largest per-axis separation of the two boxes (negative when they overlap),
        minimised over the repelling pairs and the frames, Δ0; inf without repelling pairs.
    """
    boxes = []
    for x, surface in zip(positions, gel_surfaces, strict=True):
        points = np.asarray(x).reshape(len(x), 3, -1)[:, :, surface.nodes]  # (F, 3, P)
        boxes.append((points.min(axis=2), points.max(axis=2)))  # (F, 3) each
    gaps = [
        np.max(np.maximum(boxes[a][0] - boxes[b][1], boxes[b][0] - boxes[a][1]), axis=1)
        for a, b in repelling_pairs(len(boxes), excluded)
        if a < b
    ]
    return float(np.min(gaps)) if gaps else np.inf


def pair_budget_overflow(
    gel_surfaces, positions, params: RepulsionParams | None = None, excluded=frozenset()
):
    """Whether a configuration needs more than the budget of :func:`make_repulsion_energy`.

    Parameters
    ----------
    gel_surfaces : sequence of GelSurface
    positions : sequence of array (3, X, Y, Z)
        Node positions of every gel, Δ0.
    params : RepulsionParams, optional
    excluded : frozenset of (int, int)
        Gel pairs that do not repel (:func:`make_repulsion_energy`).

    Returns
    -------
    str or None
        One line naming what overflowed (close pairs, or close nodes of one pair), or None.
    """
    params = RepulsionParams() if params is None else params
    budget = pair_budget(gel_surfaces)
    points = [
        np.asarray(x).reshape(3, -1)[:, s.nodes]
        for x, s in zip(positions, gel_surfaces, strict=True)
    ]
    boxes = [(p.min(axis=1) - params.cutoff, p.max(axis=1) + params.cutoff) for p in points]
    close = 0
    for i, j in repelling_pairs(len(points), excluded):
        lo, hi = boxes[j]
        inside = np.all((points[i] > lo[:, None]) & (points[i] < hi[:, None]), axis=0)
        if inside.any():
            close += 1
        if inside.sum() > budget.pair_points:
            return (
                f"{int(inside.sum())} nodes of gel {i} are near gel {j}; the repulsion tests "
                f"{budget.pair_points}"
            )
    if close > budget.max_pairs:
        return f"{close} ordered gel pairs are close; the repulsion evaluates {budget.max_pairs}"
    return None


__all__ = [
    "MAX_NEIGHBOURS",
    "PAIR_POINTS",
    "PAIR_QUADS",
    "PairBudget",
    "corner_neighbours",
    "make_repulsion_energy",
    "pair_budget",
    "pair_budget_overflow",
    "repelling_pairs",
    "smallest_box_gap",
]
