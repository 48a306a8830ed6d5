"""Element kinematics of the gLSM by corner slicing (docs/model.md §4.2), and node assembly.

Node positions are a structure of arrays ``r`` of shape (3, Nx+1, Ny+1, Nz+1); element
(i, j, k) has the corners r[:, i+a, j+b, k+c], a, b, c in {0, 1}, reached by slicing (no
gather). Lengths are in undeformed element edges (Delta0 = V0 = 1).

With the sign vector s = (2a-1, 2b-1, 2c-1) of corner p, the trilinear map of an element is

    r_p = r_c + (1/2) sum_k s_k a_k + (1/4) sum_{k<l} s_k s_l h_kl + (1/8) s_x s_y s_z g

so that a_k = (1/4) sum_p s_k(p) r_p is the average edge vector along k (docs/model.md §4.2),
h_kl = (1/2) sum_p s_k s_l r_p and g = sum_p s_x s_y s_z r_p are the bilinear and trilinear
("hourglass") modes. In this basis

* volume (default of docs/model.md §4.2, exact for parallelepipeds): V = a_x . (a_y x a_z);
* FE-consistent first invariant (docs/model.md §4.2: (1/V0) sum K_pq r_p.r_q, equal to the spring
  form (1/12) sum over the 12 face and 4 body diagonals |r_p - r_q|^2):
      I1 = |a_x|^2 + |a_y|^2 + |a_z|^2 + (|h_xy|^2 + |h_xz|^2 + |h_yz|^2)/6 + |g|^2/48,
  exact for affine maps (3 lambda^2 for a dilation, 3 + gamma^2 for a simple shear);
* derivatives: dV/dr_p = (1/4) sum_k s_k cof_k with cof_x = a_y x a_z, cof_y = a_z x a_x,
  cof_z = a_x x a_y (docs/model.md eq. 4.2), and
  dI1/dr_p = (1/2) sum_k s_k a_k + (1/6) sum_{k<l} s_k s_l h_kl + (1/24) s_x s_y s_z g.

The transform corners -> (a, h, g) and back is a 2x2x2 Walsh-Hadamard butterfly.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

# Walsh patterns (ix, iy, iz): 1 where the pattern carries the sign s of that axis.
PATTERNS = ((1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1), (0, 1, 1), (1, 1, 1))
CORNERS = tuple((a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1))


def element_shape(positions) -> tuple[int, int, int]:
    """(Nx, Ny, Nz) of a node array of shape (3, Nx+1, Ny+1, Nz+1)."""
    return tuple(int(s) - 1 for s in positions.shape[-3:])


def corner(positions, a: int, b: int, c: int):
    """Corner (a, b, c) of every element.

    Parameters
    ----------
    positions : array, shape (..., Nx+1, Ny+1, Nz+1)
        Node field (leading axes, e.g. the 3 components, are kept).
    a, b, c : {0, 1}
        Local corner.

    Returns
    -------
    array, shape (..., Nx, Ny, Nz)
    """
    X, Y, Z = element_shape(positions)
    return positions[..., a : a + X, b : b + Y, c : c + Z]


def _butterfly(low, high, forward: bool):
    """One axis of the Walsh transform: (sum, difference) or its inverse (no 1/2)."""
    if forward:
        return high + low, high - low
    return low - high, low + high


def walsh_modes(positions) -> dict:
    """Walsh sums m[(ix, iy, iz)] = sum_p s_x^ix s_y^iy s_z^iz r_p over the 8 corners.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)

    Returns
    -------
    dict (ix, iy, iz) -> array (3, Nx, Ny, Nz)
        All 8 patterns, (0, 0, 0) being the corner sum (8 x centroid).
    """
    values = {p: corner(positions, *p) for p in CORNERS}
    for axis in range(3):
        out = {}
        for key, value in values.items():
            if key[axis] == 1:
                continue
            other = key[:axis] + (1,) + key[axis + 1 :]
            total, difference = _butterfly(value, values[other], forward=True)
            out[key] = total
            out[other] = difference
        values = out
    return values


def corners_from_modes(coefficients: dict) -> dict:
    """Corner values f_p = sum_patterns coefficient * s_x^ix s_y^iy s_z^iz (inverse Walsh).

    Parameters
    ----------
    coefficients : dict (ix, iy, iz) -> array
        Coefficient of each sign pattern; missing patterns count as zero.

    Returns
    -------
    dict (a, b, c) -> array
        Value at every local corner.
    """
    values = dict(coefficients)
    for axis in range(3):
        out = {}
        for key in CORNERS:
            if key[axis] == 1:
                continue
            other = key[:axis] + (1,) + key[axis + 1 :]
            low, high = values.get(key), values.get(other)
            if low is None and high is None:
                continue
            if high is None:
                out[key], out[other] = low, low
            elif low is None:
                out[key], out[other] = -high, high
            else:
                out[key], out[other] = _butterfly(low, high, forward=False)
        values = out
    return values


def assemble_corners(corner_values: dict):
    """Sum element corner values into nodes: F_node = sum_{m, p: node(m, p) = node} f_p(m).

    Parameters
    ----------
    corner_values : dict (a, b, c) -> array, shape (..., Nx, Ny, Nz)

    Returns
    -------
    array, shape (..., Nx+1, Ny+1, Nz+1)
    """
    total = None
    for (a, b, c), value in corner_values.items():
        pad = [(0, 0)] * (value.ndim - 3) + [(a, 1 - a), (b, 1 - b), (c, 1 - c)]
        padded = jnp.pad(value, pad)
        total = padded if total is None else total + padded
    return total


def assemble_uniform(element_values):
    """Sum an element field into the 8 corner nodes of every element.

    Parameters
    ----------
    element_values : array, shape (..., Nx, Ny, Nz)

    Returns
    -------
    array, shape (..., Nx+1, Ny+1, Nz+1)
        sum over the elements m containing each node of element_values[m] (one pass: the
        8 shifted copies are summed in one loop).
    """
    return assemble_corners(dict.fromkeys(CORNERS, element_values))


def cross(u, v):
    """Cross product of (3, ...) arrays along axis 0."""
    return jnp.stack(
        [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    )


def dot(u, v):
    """Dot product of (3, ...) arrays along axis 0."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ElementKinematics:
    """Kinematic quantities of every element (docs/model.md §4.2), arrays over (Nx, Ny, Nz).

    Attributes
    ----------
    edges : tuple of 3 arrays (3, Nx, Ny, Nz)
        Average edge vectors a_x, a_y, a_z (columns of the mean deformation gradient).
    shear_modes : tuple of 3 arrays (3, Nx, Ny, Nz)
        Bilinear modes h_xy, h_xz, h_yz.
    twist_mode : array (3, Nx, Ny, Nz)
        Trilinear mode g.
    cofactors : tuple of 3 arrays (3, Nx, Ny, Nz)
        a_y x a_z, a_z x a_x, a_x x a_y (dV/da_k).
    volume : array (Nx, Ny, Nz)
        V = a_x . (a_y x a_z), in Delta0^3 (J = V).
    i1 : array (Nx, Ny, Nz)
        FE-consistent first invariant I1.
    """

    edges: tuple
    shear_modes: tuple
    twist_mode: jax.Array
    cofactors: tuple
    volume: jax.Array
    i1: jax.Array


def element_kinematics(positions) -> ElementKinematics:
    """All element kinematics from node positions (docs/model.md §4.2).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions in Delta0.

    Returns
    -------
    ElementKinematics
    """
    m = walsh_modes(positions)
    a_x, a_y, a_z = (m[p] / 4.0 for p in PATTERNS[:3])
    h_xy, h_xz, h_yz = (m[p] / 2.0 for p in PATTERNS[3:6])
    g = m[(1, 1, 1)]
    cof = (cross(a_y, a_z), cross(a_z, a_x), cross(a_x, a_y))
    volume = dot(a_x, cof[0])
    i1 = (
        dot(a_x, a_x)
        + dot(a_y, a_y)
        + dot(a_z, a_z)
        + (dot(h_xy, h_xy) + dot(h_xz, h_xz) + dot(h_yz, h_yz)) / 6.0
        + dot(g, g) / 48.0
    )
    return ElementKinematics((a_x, a_y, a_z), (h_xy, h_xz, h_yz), g, cof, volume, i1)


def edge_vectors(positions):
    """Average edge vectors a_x, a_y, a_z of every element (docs/model.md §4.2).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)

    Returns
    -------
    array, shape (3, 3, Nx, Ny, Nz)
        ``[k, component]``: a_k, the mean of the 4 element edges along k.
    """
    m = walsh_modes(positions)
    return jnp.stack([m[p] / 4.0 for p in PATTERNS[:3]])


def volume(positions):
    """Element volume V = a_x . (a_y x a_z) in Delta0^3 (docs/model.md §4.2), shape (Nx, Ny, Nz)."""
    return element_kinematics(positions).volume


def first_invariant(positions):
    """FE-consistent first invariant I1 of every element (docs/model.md §4.2), shape (Nx, Ny, Nz)."""
    return element_kinematics(positions).i1


def mean_stretch(i1):
    """Mean chain stretch lambda_bar = sqrt(I1/3) (docs/model.md §4.2, 8-chain), same shape."""
    return jnp.sqrt(i1 / 3.0)


def polymer_fraction(phi0, element_volume):
    """phi = phi0 V0 / V (docs/model.md §4.2; V0 = 1), broadcast shape."""
    return phi0 / element_volume


def principal_stretches(positions):
    """Principal stretches of the mean deformation gradient F = [a_x a_y a_z] (diagnostics).

    lambda_i^2 are the eigenvalues of B = F F^T = sum_k a_k a_k^T (docs/model.md §4.2).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)

    Returns
    -------
    array, shape (3, Nx, Ny, Nz)
        Principal stretches in ascending order.
    """
    a = edge_vectors(positions)  # (k, component, ...)
    b = jnp.einsum("ki...,kj...->...ij", a, a)
    eigenvalues = jnp.linalg.eigvalsh(b)
    return jnp.moveaxis(jnp.sqrt(jnp.clip(eigenvalues, 0.0)), -1, 0)


def element_centroids(positions):
    """Mean of the 8 corner positions of every element, shape (3, Nx, Ny, Nz)."""
    return walsh_modes(positions)[(0, 0, 0)] / 8.0
