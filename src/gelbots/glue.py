"""Glued interfaces between gels: stiff springs between the facing nodes of two faces.

A glued face joins face ``f`` of gel A (``"x+"``, ``"y-"``, ...: a face of its bounding box,
:func:`gelbots.lattice.face_nodes`) to the opposite face of gel B. At the start every node of
A's face is bonded to the node of B's face nearest to it across the interface (within
``tolerance`` of it in the face's plane); bond k between node i of A and node j of B holds
the offset d_k = x_j − x_i it had at the start, with the energy

    U_glue = (k_g / 2) Σ_k |x_j − x_i − d_k|²,

zero at the glued start positions and under any common translation, and the force
−k_g (x_i + d_k − x_j) on node j (its negative on node i): action equals reaction. The offset
is held as a vector, so the interface resists rotation as well as separation and shear (two
gels between plates translate along the surface). The term is the engine's ``extra_energy``
hook, summed with the steric repulsion by :func:`combine_energies`; a glued pair is left out
of the repulsion (its faces touch). Units: lengths in Δ0, k_g in (kT/v0) Δ0, energies in
(kT/v0) Δ0³.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.errors import GelbotsInputError
from gelbots.lattice import face_nodes

#: The opposite of every bounding-box face.
OPPOSITE = {"x+": "x-", "x-": "x+", "y+": "y-", "y-": "y+"}


@dataclass(frozen=True, eq=False)
class GlueBonds:
    """The bonds of every glued interface of a world.

    Attributes
    ----------
    first, second : int array (K,)
        Flat indices of the bonded nodes in the joined node list of all gels (gel after
        gel, each in C order of its (X, Y, Z) grid).
    gel_first, gel_second : int array (K,)
        The gel of every bond's first and second node.
    rest : float array (3, K)
        Start offsets d_k = x_second − x_first, Δ0.
    stiffness : float array (K,)
        k_g of every bond, (kT/v0) Δ0.
    """

    first: np.ndarray
    second: np.ndarray
    gel_first: np.ndarray
    gel_second: np.ndarray
    rest: np.ndarray
    stiffness: np.ndarray


def facing_pairs(gel_a, x_a, gel_b, x_b, face: str, tolerance: float = 0.6):
    """The node pairs of face ``face`` of gel A and the opposite face of gel B.

    Parameters
    ----------
    gel_a, gel_b : gelbots.lattice.Gel
    x_a, x_b : array (3, X, Y, Z)
        Start positions, Δ0.
    face : {"x+", "x-", "y+", "y-"}
        A's face; B's is the opposite one.
    tolerance : float
        Largest distance in the face's plane between two bonded nodes, Δ0.

    Returns
    -------
    (int array (K,), int array (K,))
        Flat node indices into A's and B's grids (every node of A's face with a node of B's
        face within ``tolerance`` of it in the plane; K may be 0).
    """
    if face not in OPPOSITE:
        raise GelbotsInputError(f"face = {face!r} is not one of {', '.join(OPPOSITE)}")
    in_plane = [k for k in range(3) if k != "xyz".index(face[0])]
    nodes_a = np.flatnonzero(face_nodes(gel_a, face))
    nodes_b = np.flatnonzero(face_nodes(gel_b, OPPOSITE[face]))
    pa = np.asarray(x_a).reshape(3, -1)[in_plane][:, nodes_a]  # (2, A)
    pb = np.asarray(x_b).reshape(3, -1)[in_plane][:, nodes_b]  # (2, B)
    distance = np.linalg.norm(pa[:, :, None] - pb[:, None, :], axis=0)  # (A, B)
    nearest = np.argmin(distance, axis=1)
    close = distance[np.arange(nodes_a.size), nearest] <= tolerance
    return nodes_a[close], nodes_b[nearest[close]]


def glue_bonds(gels, positions, interfaces) -> GlueBonds:
    """The bonds of glued interfaces between gels at their start positions.

    Parameters
    ----------
    gels : sequence of gelbots.lattice.Gel
    positions : sequence of array (3, X, Y, Z)
        Start positions of every gel, Δ0.
    interfaces : sequence of (int, int, str, float)
        (gel A, gel B, A's face, k_g > 0 in (kT/v0) Δ0) of every glued interface.

    Returns
    -------
    GlueBonds

    Raises
    ------
    GelbotsInputError
        If an interface has no facing nodes.
    """
    offsets = np.cumsum([0] + [int(np.prod(np.shape(g.node_mask))) for g in gels])
    joined = np.concatenate([np.asarray(x, dtype=float).reshape(3, -1) for x in positions], 1)
    first, second, gel_first, gel_second, stiffness = [], [], [], [], []
    for a, b, face, k in interfaces:
        if not k > 0.0:
            raise GelbotsInputError(f"glue stiffness = {k!r} must be > 0")
        ia, ib = facing_pairs(gels[a], positions[a], gels[b], positions[b], face)
        if ia.size == 0:
            raise GelbotsInputError(
                f"the {face} face of {gels[a].name!r} and the {OPPOSITE[face]} face of "
                f"{gels[b].name!r} have no facing nodes to glue"
            )
        first.append(ia + offsets[a])
        second.append(ib + offsets[b])
        gel_first.append(np.full(ia.size, a))
        gel_second.append(np.full(ia.size, b))
        stiffness.append(np.full(ia.size, float(k)))
    first, second, gel_first, gel_second = (
        np.concatenate(v).astype(np.int32) for v in (first, second, gel_first, gel_second)
    )
    rest = joined[:, second] - joined[:, first]
    return GlueBonds(first, second, gel_first, gel_second, rest, np.concatenate(stiffness))


def interface_force(bonds: GlueBonds, positions, a: int, b: int) -> np.ndarray:
    """The glue force on gel ``a`` from gel ``b``, summed over their bonds.

    Parameters
    ----------
    bonds : GlueBonds
    positions : sequence of array (3, X, Y, Z)
        Node positions of every gel, Δ0.
    a, b : int
        Gel indices.

    Returns
    -------
    ndarray, shape (3,)
        (kT/v0) Δ0²; the force on ``b`` is its negative; 0 if they share no bond.
    """
    nodes = np.concatenate([np.asarray(x, dtype=float).reshape(3, -1) for x in positions], 1)
    # the force on the first node of a bond: +k (x_second − x_first − d)
    pull = bonds.stiffness * (nodes[:, bonds.second] - nodes[:, bonds.first] - bonds.rest)
    on_first = (bonds.gel_first == a) & (bonds.gel_second == b)
    on_second = (bonds.gel_second == a) & (bonds.gel_first == b)
    return pull[:, on_first].sum(axis=1) - pull[:, on_second].sum(axis=1)


def make_glue_energy(bonds: GlueBonds) -> Callable:
    """The engine's ``extra_energy`` of glued interfaces, U_glue of the module doc.

    Parameters
    ----------
    bonds : GlueBonds

    Returns
    -------
    callable
        ``extra_energy(positions_tuple) -> scalar``, (kT/v0) Δ0³. Its attribute
        ``node_stiffness(positions_tuple)`` is 2 k_g per bond at each of its nodes (a node's
        own spring and the reaction of the other end), a tuple of (X, Y, Z) arrays, for the
        explicit step's stable time step.
    """
    first, second = jnp.asarray(bonds.first), jnp.asarray(bonds.second)
    rest, k = jnp.asarray(bonds.rest), jnp.asarray(bonds.stiffness)

    def extra_energy(positions_tuple):
        nodes = jnp.concatenate([x.reshape(3, -1) for x in positions_tuple], axis=1)
        stretch = nodes[:, second] - nodes[:, first] - rest
        return 0.5 * jnp.sum(k * stretch**2)

    def node_stiffness(positions_tuple):
        total = sum(int(np.prod(x.shape[1:])) for x in positions_tuple)
        per_node = jnp.zeros(total).at[first].add(2.0 * k).at[second].add(2.0 * k)
        return _split(per_node, positions_tuple)

    extra_energy.node_stiffness = node_stiffness
    return extra_energy


def combine_energies(terms: Sequence[Callable]) -> Callable:
    """One ``extra_energy`` hook, the sum of several (repulsion, glue), each with a
    ``node_stiffness``; its ``node_stiffness`` is the sum of theirs."""
    terms = tuple(terms)
    if len(terms) == 1:
        return terms[0]

    def extra_energy(positions_tuple):
        return sum(term(positions_tuple) for term in terms)

    def node_stiffness(positions_tuple):
        parts = [term.node_stiffness(positions_tuple) for term in terms]
        return tuple(sum(gel) for gel in zip(*parts, strict=True))

    extra_energy.node_stiffness = node_stiffness
    return extra_energy


def _split(values, positions_tuple):
    sizes = [int(np.prod(x.shape[1:])) for x in positions_tuple]
    pieces = jnp.split(jax.lax.stop_gradient(values), np.cumsum(sizes)[:-1])
    return tuple(v.reshape(x.shape[1:]) for v, x in zip(pieces, positions_tuple, strict=True))


__all__ = [
    "OPPOSITE",
    "GlueBonds",
    "combine_energies",
    "facing_pairs",
    "glue_bonds",
    "interface_force",
    "make_glue_energy",
]
