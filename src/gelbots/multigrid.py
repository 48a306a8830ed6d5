"""Geometric multigrid preconditioner for the implicit gLSM step (docs/model.md §4.5-4.6).

A backward-Euler step solves G(r) = r - r_n - dt v(r) = 0 with v = F/D (docs/model.md eq. 4.3:
node drag D, forces F = -dU/dr). With the drag and p_U held fixed its Jacobian is

    dG/dr ~ I + dt D^-1 H = dt D^-1 A,   A = D/dt + H,

H being the Hessian of the free energy, so dG/dr^-1 ~ A^-1 (D/dt). The preconditioner applies
one multigrid V-cycle for A to (D/dt) r.

Fine level (matrix-free). The element energy is U_e = W(I1) + eta(V) (docs/model.md §4.3), so

    H_e w = W' d2I1 w + W'' (dI1 . w) dI1 + eta' d2V w + eta'' (dV . w) dV,

W' = dW/dI1 (the element stiffness), eta' = -P_eff and eta'' = (dP_eff/dphi) phi/V; d2I1 is
constant and d2V w is the derivative of the cofactors (:mod:`gelbots.kinematics`). The prestress
term eta' d2V is indefinite, and under a large swelling pressure it makes H indefinite too; A
uses the positive semi-definite part H+ (that term left out, W'' and eta'' clipped at 0), so A
is positive definite.

Coarse levels (assembled, Galerkin). Every axis with more than one element is coarsened by two
(an odd count is first padded with an empty element). Prolongation P is trilinear and
restriction its transpose; the coarse operator is exactly P^T A P, assembled element by
element: a coarse element's 24 x 24 matrix is the sum over its fine children c of
Q_c^T K_c Q_c, Q_c being the trilinear weights from the coarse corners to the child's corners.
The drag enters as a diagonal element-corner term (each node's D/dt split equally among its
elements), so it coarsens exactly too. The coarsest level is one element, inverted by a
pseudo-inverse (the rigid-body modes of a free gel are nearly singular when dt is large).

Smoother: damped block Jacobi over nodes (3 x 3 diagonal blocks of A), symmetric (the same
sweeps before and after the coarse correction), so the V-cycle is a symmetric preconditioner.

Clamped and wall components (``World.fixed``) and inactive nodes are Dirichlet: their rows of
dG/dr are the identity, and the preconditioner returns the residual there. The coarse operators
do not see them (a standard approximation near constrained boundaries).

Lengths in Delta0, times in tau0, energies in (kT/v0) Delta0^3.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from gelbots import forces as frc
from gelbots import kinematics as kin

#: Damping of the block-Jacobi smoother, as a fraction of 2 / lambda_max(B^-1 A).
SMOOTHER_DAMPING = 0.6
#: Power iterations that estimate lambda_max(B^-1 A) on every level.
POWER_ITERATIONS = 6
#: Smoothing sweeps before and after each coarse correction.
SMOOTHING_SWEEPS = 2
#: Floating-point type of the hierarchy and the V-cycle (the Krylov solve stays float64): on
#: CPU single precision runs the V-cycle about 2-3x faster, and a preconditioner needs no more.
PRECISION = jnp.float32
#: Eigenvalues below this fraction of the largest are dropped by the coarsest solve (above the
#: single-precision round-off of the Galerkin products; the rigid-body modes of a free gel,
#: whose eigenvalue is D/dt, stay resolved while D/dt exceeds ~1e-6 of the stiffness).
COARSE_CUTOFF = 1e-6

#: d2I1/dr_p dr_q of an element (the factor of the 3 x 3 identity), (8, 8): from the spring form
#: I1 = (1/12) sum over the 12 face and 4 body diagonals |r_p - r_q|^2 (docs/model.md §4.2).
I1_HESSIAN = np.array(
    [
        [(4.0 if p == q else -float(q in frc.diagonal_neighbours(p))) / 6.0 for q in kin.CORNERS]
        for p in kin.CORNERS
    ]
)


# ---------------------------------------------------------------------------------------------
# Fine-level element Hessian


def materialised(tree):
    """``tree`` computed once, as its own stage.

    XLA on CPU fuses a per-element stage into every corner of a node assembly that reads it and
    recomputes it there (here about 15x slower); the branches of a conditional are not fused
    across. A non-finite value turns every value NaN (it would poison the result anyway).
    """
    leaves = jax.tree_util.tree_leaves(tree)
    finite = jnp.all(jnp.stack([jnp.isfinite(jnp.sum(leaf)) for leaf in leaves]))
    return jax.lax.cond(
        finite,
        lambda t: t,
        lambda t: jax.tree_util.tree_map(lambda leaf: jnp.full_like(leaf, jnp.nan), t),
        tree,
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Linearisation:
    """Element gradients of the fine level at the linearisation positions, and its coefficients.

    Attributes
    ----------
    i1_gradient, volume_gradient : dict corner -> array (3, Nx, Ny, Nz)
        dI1/dr_p and dV/dr_p of every element corner p.
    coefficients : tuple of 3 arrays (Nx, Ny, Nz)
        W', W'', eta'' (0 in inactive elements), see the module doc. (Separate arrays: slicing
        one stacked array inside the Hessian product made it several times slower.)
    """

    i1_gradient: dict
    volume_gradient: dict
    coefficients: tuple


def linearise(positions, coefficients) -> Linearisation:
    """The :class:`Linearisation` of the fine level at ``positions`` (3, Nx+1, Ny+1, Nz+1).

    dI1/dr_p = (1/6) sum over the 4 diagonal neighbours q of (r_p - r_q) and
    dV/dr_p = (1/4) sum_k s_k cof_k (docs/model.md §4.2, eq. 4.2).
    """
    corners = {p: kin.corner(positions, *p) for p in kin.CORNERS}
    cofactors = kin.element_kinematics(positions).cofactors
    i1_gradient = {
        p: sum(corners[p] - corners[q] for q in frc.diagonal_neighbours(p)) / 6.0
        for p in kin.CORNERS
    }
    volume_gradient = {
        p: 0.25 * sum(c if bit else -c for bit, c in zip(p, cofactors, strict=True))
        for p in kin.CORNERS
    }
    return Linearisation(i1_gradient, volume_gradient, tuple(coefficients))


def _coefficients_and_state(positions, gel, p_u, environment, model):
    """(W', W'', eta''), V and phi of every element at active ``positions``."""
    kinematics = kin.element_kinematics(positions)
    response = frc.element_response(kinematics, gel, p_u, environment, model)
    mask = gel.element_mask
    i1 = jnp.where(mask, kinematics.i1, 3.0)
    _, curvature = jax.jvp(
        lambda s: frc.strand_stiffness(s, gel.fields, p_u, model), (i1,), (jnp.ones_like(i1),)
    )
    bulk = frc.pressure_derivative(response, gel, environment) * response.phi / response.volume
    coefficients = (
        response.stiffness,
        jnp.where(mask, curvature, 0.0),
        jnp.where(mask, bulk, 0.0),
    )
    return coefficients, response.volume, response.phi


def element_coefficients(positions, gel, p_u, environment, model):
    """W', W'', eta'' of every element, a tuple of 3 arrays (Nx, Ny, Nz) (module doc).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Linearisation positions, Delta0.
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
        Unfolded fraction (held fixed).
    environment : mapping of str to array (Nx, Ny, Nz)
        Stimulus fields of the elements (:func:`gelbots.engine.environment`).
    model : ElasticModel
    """
    x = frc.active_positions(positions, gel)
    return _coefficients_and_state(x, gel, p_u, environment, model)[0]


def convex_part(coefficients):
    """Coefficients of H+ (module doc): (W', max(W'', 0), max(eta'', 0)), a tuple."""
    stiffness, curvature, bulk = coefficients
    return stiffness, jnp.maximum(curvature, 0.0), jnp.maximum(bulk, 0.0)


def apply_hessian(lin: Linearisation, w):
    """H w without the prestress term, summed into nodes (module doc):
    W' d2I1 w + W'' (dI1 . w) dI1 + eta'' (dV . w) dV.

    Parameters
    ----------
    lin : Linearisation
    w : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node displacements, Delta0.

    Returns
    -------
    array, shape (3, Nx+1, Ny+1, Nz+1)
        Force change per displacement, (kT/v0) Delta0.
    """
    stiffness, curvature, bulk = lin.coefficients
    w_corners = {p: kin.corner(w, *p) for p in kin.CORNERS}
    d_i1 = sum(kin.dot(lin.i1_gradient[p], w_corners[p]) for p in kin.CORNERS)
    d_v = sum(kin.dot(lin.volume_gradient[p], w_corners[p]) for p in kin.CORNERS)
    i1_factor, volume_factor = materialised((curvature * d_i1, bulk * d_v))
    spring = stiffness / 6.0  # d2I1 w at p = (1/6) sum_q (w_p - w_q)
    corners = {
        p: spring * sum(w_corners[p] - w_corners[q] for q in frc.diagonal_neighbours(p))
        + i1_factor * lin.i1_gradient[p]
        + volume_factor * lin.volume_gradient[p]
        for p in kin.CORNERS
    }
    return kin.assemble_corners(corners)


# ---------------------------------------------------------------------------------------------
# Levels


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Smoother:
    """What one level needs for block-Jacobi sweeps and Dirichlet rows.

    Attributes
    ----------
    free : array (3, X+1, Y+1, Z+1)
        1.0 for free components, 0.0 for Dirichlet ones.
    block_inverse : array (3, 3, X+1, Y+1, Z+1)
        Inverse 3 x 3 diagonal blocks B^-1 of A (identity at Dirichlet components).
    damping : scalar
        Sweep factor omega of z <- z + omega B^-1 (r - A z).
    """

    free: jax.Array
    block_inverse: jax.Array
    damping: jax.Array


def _inverse_3x3(m):
    """Inverse of (3, 3, ...) matrices by their adjugate."""
    cof = [[None] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(3):
            r0, r1 = [k for k in range(3) if k != i]
            c0, c1 = [k for k in range(3) if k != j]
            minor = m[r0, c0] * m[r1, c1] - m[r0, c1] * m[r1, c0]
            cof[i][j] = minor if (i + j) % 2 == 0 else -minor
    det = m[0, 0] * cof[0][0] + m[0, 1] * cof[0][1] + m[0, 2] * cof[0][2]
    return jnp.stack([jnp.stack([cof[j][i] / det for j in range(3)]) for i in range(3)])


def _apply_blocks(blocks, v):
    """(3, 3, ...) blocks times (3, ...) vectors."""
    return jnp.stack([sum(blocks[i, j] * v[j] for j in range(3)) for i in range(3)])


def _smoother(blocks, free) -> Smoother:
    """From the diagonal blocks (3, 3, X+1, Y+1, Z+1) of A and the free mask."""
    outer = free[:, None] * free[None, :]
    eye = jnp.eye(3, dtype=blocks.dtype).reshape(3, 3, 1, 1, 1)
    blocks = outer * blocks + eye * (1.0 - free[None, :])
    return Smoother(free, _inverse_3x3(blocks), jnp.asarray(1.0, blocks.dtype))


def _element_first(corner_stack):
    """(8, 3, X, Y, Z) corner vectors -> (X, Y, Z, 24), index 3 corner + component."""
    moved = jnp.moveaxis(corner_stack, (0, 1), (-2, -1))
    return moved.reshape(*moved.shape[:-2], 24)


def _element_matvec(matrices, w):
    """sum over elements of K_e w_e; K_e (X, Y, Z, 24, 24), w (3, X+1, Y+1, Z+1)."""
    corners = _element_first(jnp.stack([kin.corner(w, *c) for c in kin.CORNERS]))
    out = jnp.einsum("...ab,...b->...a", matrices, corners)
    out = jnp.moveaxis(out.reshape(*out.shape[:-1], 8, 3), (-2, -1), (0, 1))
    return kin.assemble_corners({c: out[i] for i, c in enumerate(kin.CORNERS)})


def _element_diagonal_blocks(matrices):
    """3 x 3 node blocks of an assembled operator, (3, 3, X+1, Y+1, Z+1)."""
    return kin.assemble_corners(
        {
            c: jnp.moveaxis(matrices[..., 3 * i : 3 * i + 3, 3 * i : 3 * i + 3], (-2, -1), (0, 1))
            for i, c in enumerate(kin.CORNERS)
        }
    )


def _coarsened_axes(element_shape) -> tuple[bool, bool, bool]:
    return tuple(n > 1 for n in element_shape)


def _children(elements, axes):
    """Group the children of every coarse element: (X, Y, Z, ...) -> (Xc, Yc, Zc, n_child, ...).

    Odd element counts along the coarsened ``axes`` are first padded with an empty element.
    """
    pad = [(0, 0)] * elements.ndim
    for axis, coarsen in enumerate(axes):
        if coarsen and elements.shape[axis] % 2:
            pad[axis] = (0, 1)
    out = jnp.pad(elements, pad)
    trailing = out.shape[3:]
    factors = [2 if c else 1 for c in axes]
    out = out.reshape(
        *(v for n, f in zip(out.shape[:3], factors, strict=True) for v in (n // f, f)), *trailing
    )
    out = jnp.moveaxis(out, (1, 3, 5), (3, 4, 5))
    return out.reshape(*out.shape[:3], math.prod(factors), *trailing)


def _coarse_node_shape(element_shape, axes):
    return tuple((n + 1) // 2 + 1 if c else n + 1 for n, c in zip(element_shape, axes, strict=True))


def child_weights(axes) -> np.ndarray:
    """Trilinear weights Q[child, p, alpha] from coarse corner alpha to corner p of a child.

    Children are numbered like the rows of ``itertools.product`` over the coarsened axes. Along
    a coarsened axis the child's corner sits at fine index c + p in {0, 1, 2} of the coarse
    element (weights (1, 0), (1/2, 1/2), (0, 1) of the two coarse corners); along another axis
    the child is the coarse element.
    """
    table = {0: (1.0, 0.0), 1: (0.5, 0.5), 2: (0.0, 1.0)}
    children = list(itertools.product(*(range(2 if c else 1) for c in axes)))
    q = np.zeros((len(children), 8, 8))
    for k, child in enumerate(children):
        for i, p in enumerate(kin.CORNERS):
            for j, alpha in enumerate(kin.CORNERS):
                weight = 1.0
                for axis, coarsen in enumerate(axes):
                    if coarsen:
                        weight *= table[child[axis] + p[axis]][alpha[axis]]
                    else:
                        weight *= float(p[axis] == alpha[axis])
                q[k, i, j] = weight
    return q


def _vector_weights(axes) -> np.ndarray:
    """child_weights for (corner, component) indices: Q (x) I3, (n_child, 24, 24)."""
    return np.kron(child_weights(axes), np.eye(3)[None])


def _identity_blocks(scalar):
    """(..., 8, 8) -> (..., 24, 24): each entry times the 3 x 3 identity."""
    out = scalar[..., :, None, :, None] * np.eye(3, dtype=scalar.dtype)[:, None, :]
    return out.reshape(*scalar.shape[:-2], 24, 24)


def _fine_galerkin(lin: Linearisation, corner_drag, axes):
    """P^T A P of the fine level, assembled per coarse element: (Xc, Yc, Zc, 24, 24).

    corner_drag : dict corner -> (Nx, Ny, Nz), the element-corner share of D/dt.
    """
    dtype = lin.coefficients[0].dtype
    q = jnp.asarray(child_weights(axes), dtype)
    q3 = jnp.asarray(_vector_weights(axes), dtype)
    stiffness, curvature, bulk = (_children(c, axes) for c in lin.coefficients)
    drag = _children(jnp.stack([corner_drag[c] for c in kin.CORNERS], axis=-1), axes)
    spring_weights = jnp.asarray(
        np.einsum("cpa,pq,cqb->cab", child_weights(axes), I1_HESSIAN, child_weights(axes)), dtype
    )
    scalar = jnp.einsum("...c,cab->...ab", stiffness, spring_weights) + jnp.einsum(
        "...cp,cpa,cpb->...ab", drag, q, q
    )
    matrices = _identity_blocks(scalar)
    for gradient, weight in ((lin.i1_gradient, curvature), (lin.volume_gradient, bulk)):
        vectors = _children(_element_first(jnp.stack([gradient[c] for c in kin.CORNERS])), axes)
        projected = jnp.einsum("...cp,cpa->...ca", vectors, q3)
        matrices = matrices + jnp.einsum("...c,...ca,...cb->...ab", weight, projected, projected)
    return matrices


def _galerkin(matrices, axes):
    """P^T A P of an assembled level, (X, Y, Z, 24, 24) -> (Xc, Yc, Zc, 24, 24).

    One matrix product pair per child (an einsum over all children at once was lowered to
    about 2x slower code on CPU).
    """
    q3 = _vector_weights(axes)
    children = _children(matrices, axes)
    return sum(
        jnp.asarray(q3[c].T, matrices.dtype)
        @ children[..., c, :, :]
        @ jnp.asarray(q3[c], matrices.dtype)
        for c in range(len(q3))
    )


def prolong(coarse, axes, fine_nodes):
    """Trilinear interpolation from coarse to fine nodes (last three dims).

    Parameters
    ----------
    coarse : array, shape (..., Xc+1, Yc+1, Zc+1)
    axes : tuple of 3 bool
        Which axes were coarsened.
    fine_nodes : tuple of 3 int
        Fine node counts.

    Returns
    -------
    array, shape (..., *fine_nodes)
    """
    out = coarse
    offset = coarse.ndim - 3
    for axis, coarsen in enumerate(axes):
        if not coarsen:
            continue
        dim = offset + axis
        n = out.shape[dim]
        first = jax.lax.slice_in_dim(out, 0, n - 1, axis=dim)
        second = jax.lax.slice_in_dim(out, 1, n, axis=dim)
        odd = jnp.concatenate(
            [0.5 * (first + second), jnp.zeros_like(jax.lax.slice_in_dim(out, 0, 1, axis=dim))],
            axis=dim,
        )
        out = jnp.stack([out, odd], axis=dim + 1).reshape(
            *out.shape[:dim], 2 * n, *out.shape[dim + 1 :]
        )
        out = jax.lax.slice_in_dim(out, 0, fine_nodes[axis], axis=dim)
    return out


def restrict(fine, axes, coarse_nodes):
    """Transpose of :func:`prolong`: fine node field -> coarse node field."""
    template = jax.ShapeDtypeStruct((*fine.shape[:-3], *coarse_nodes), fine.dtype)
    (out,) = jax.linear_transpose(lambda c: prolong(c, axes, fine.shape[-3:]), template)(fine)
    return out


# ---------------------------------------------------------------------------------------------
# Hierarchy and V-cycle


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Hierarchy:
    """The multigrid levels of one gel at a linearisation point.

    Attributes
    ----------
    fine : Linearisation
        Fine-level element Hessians (coefficients of H+).
    drag : array (Nx+1, Ny+1, Nz+1)
        Node drag over the time step, D/dt.
    coarse : tuple of arrays (X, Y, Z, 24, 24)
        Galerkin element matrices of the coarse levels, finest first.
    smoothers : tuple of Smoother
        One per level, the fine level first.
    coarse_inverse : array (24, 24)
        Pseudo-inverse of the coarsest (one-element) operator.
    axes : tuple of tuple of bool
        Coarsened axes from each level to the next (static).
    """

    fine: Linearisation
    drag: jax.Array
    coarse: tuple
    smoothers: tuple
    coarse_inverse: jax.Array
    axes: tuple = field(metadata={"static": True})


def build(positions, coefficients, drag, free, node_element_count) -> Hierarchy:
    """The hierarchy of one gel (see module doc).

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Linearisation positions, Delta0.
    coefficients : tuple of 3 arrays, shape (Nx, Ny, Nz)
        :func:`element_coefficients` (their convex part is used).
    drag : array, shape (Nx+1, Ny+1, Nz+1)
        Node drag divided by the time step, (kT/v0) Delta0 / (Delta0/tau0) / tau0.
    free : array, shape (3, Nx+1, Ny+1, Nz+1)
        1.0 for free components, 0.0 for Dirichlet ones (clamped, walls, inactive nodes).
    node_element_count : array, shape (Nx+1, Ny+1, Nz+1)
        Active elements per node (drag split).

    Returns
    -------
    Hierarchy
    """
    fine = linearise(positions, convex_part(coefficients))
    stiffness, curvature, bulk = fine.coefficients
    i1_corners, volume_corners = fine.i1_gradient, fine.volume_gradient
    share = jnp.where(node_element_count > 0, drag / jnp.maximum(node_element_count, 1.0), 0.0)
    active = stiffness > 0.0
    corner_drag = {c: jnp.where(active, kin.corner(share, *c), 0.0) for c in kin.CORNERS}
    eye = jnp.eye(3, dtype=positions.dtype).reshape(3, 3, 1, 1, 1)
    isotropic = float(I1_HESSIAN[0, 0]) * stiffness
    fine_blocks = {
        c: isotropic * eye
        + curvature * i1_corners[c][:, None] * i1_corners[c][None, :]
        + bulk * volume_corners[c][:, None] * volume_corners[c][None, :]
        for c in kin.CORNERS
    }
    blocks = kin.assemble_corners(fine_blocks) + drag * eye
    smoothers = [_smoother(blocks, free)]
    element_shape = stiffness.shape
    axes_list, coarse = [], []
    while any(_coarsened_axes(element_shape)):
        axes = _coarsened_axes(element_shape)
        if not coarse:
            matrices = _fine_galerkin(fine, corner_drag, axes)
        else:
            matrices = _galerkin(coarse[-1], axes)
        nodes = _coarse_node_shape(element_shape, axes)
        free = (restrict(free, axes, nodes) > 0.0).astype(free.dtype)
        smoothers.append(_smoother(_element_diagonal_blocks(matrices), free))
        axes_list.append(axes)
        coarse.append(matrices)
        element_shape = matrices.shape[:3]
    placeholder = jnp.zeros((0, 0), positions.dtype)
    hierarchy = Hierarchy(
        fine, drag, tuple(coarse), tuple(smoothers), placeholder, tuple(axes_list)
    )
    inverse = _coarsest_inverse(hierarchy)
    dampings = [
        SMOOTHER_DAMPING * 2.0 / _largest_eigenvalue(hierarchy, i) for i in range(len(smoothers))
    ]
    smoothers = tuple(
        dataclasses.replace(s, damping=d) for s, d in zip(smoothers, dampings, strict=True)
    )
    return dataclasses.replace(hierarchy, smoothers=smoothers, coarse_inverse=inverse)


def gel_hierarchy(positions, gel, p_u, environment, model, fixed, dt, mobility0=1.0) -> Hierarchy:
    """The hierarchy of one gel of a world at a linearisation point.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Linearisation positions, Delta0.
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
        Unfolded fraction (held fixed).
    environment : mapping of str to array (Nx, Ny, Nz)
        Stimulus fields of the elements (:func:`gelbots.engine.environment`).
    model : ElasticModel
    fixed : bool array, shape (3, Nx+1, Ny+1, Nz+1)
        Components held at zero velocity (``World.fixed``).
    dt : scalar
        Time step, tau0.
    mobility0 : float
        Lambda0 of the drag (docs/model.md eq. 4.3).
    """
    x = frc.active_positions(positions, gel)
    coefficients, volume, phi = _coefficients_and_state(x, gel, p_u, environment, model)
    mask = gel.element_mask
    sums = kin.assemble_uniform(
        jnp.stack([jnp.where(mask, volume, 0.0), jnp.where(mask, phi, 0.0)])
    )
    drag = frc.node_drag(gel, sums[0], sums[1], mobility0)
    free = ~fixed & gel.node_mask[None]
    inputs = (x, coefficients, drag / dt, free, gel.node_element_count)
    return build(*jax.tree_util.tree_map(lambda a: jnp.asarray(a, PRECISION), inputs))


def precondition(hierarchy: Hierarchy, r):
    """Approximate (dG/dr)^-1 r = A^-1 (D/dt) r of one gel (module doc), (3, Nx+1, Ny+1, Nz+1);
    the residual itself at Dirichlet components."""
    free = hierarchy.smoothers[0].free
    z = v_cycle(hierarchy, hierarchy.drag * r.astype(PRECISION)).astype(r.dtype)
    return free * z + (1.0 - free) * r


def _coarsest_inverse(hierarchy: Hierarchy):
    """Pseudo-inverse of A on the coarsest level (one element, 24 unknowns, or the fine level
    of a one-element gel), its matrix found by applying A to the unit vectors."""
    index = len(hierarchy.smoothers) - 1
    shape = hierarchy.smoothers[index].free.shape
    size = math.prod(shape)
    basis = jnp.eye(size, dtype=hierarchy.drag.dtype).reshape(size, *shape)
    columns = jax.vmap(_operator(hierarchy, index))(basis)
    matrix = columns.reshape(size, size)
    return jnp.linalg.pinv(0.5 * (matrix + matrix.T), rtol=COARSE_CUTOFF, hermitian=True)


def _largest_eigenvalue(hierarchy: Hierarchy, index: int):
    """Power-iteration estimate of lambda_max(B^-1 A) on level ``index`` (raised by 10 %, as
    the estimate approaches it from below)."""
    operator = _operator(hierarchy, index)
    smoother = hierarchy.smoothers[index]
    shape = smoother.free.shape
    start = smoother.free * (
        1.0 + 0.5 * jnp.sin(jnp.arange(math.prod(shape), dtype=smoother.free.dtype).reshape(shape))
    )

    def iterate(_, carry):
        v, _ = carry
        w = _apply_blocks(smoother.block_inverse, materialised(operator(v)))
        norm = jnp.linalg.norm(w)
        return w / norm, norm

    _, estimate = jax.lax.fori_loop(
        0,
        POWER_ITERATIONS,
        iterate,
        (start / jnp.linalg.norm(start), jnp.asarray(1.0, start.dtype)),
    )
    return 1.1 * estimate


def _operator(hierarchy: Hierarchy, index: int):
    """w -> A w on level ``index`` (0: fine), Dirichlet components mapped to themselves."""
    free = hierarchy.smoothers[index].free

    def apply(w):
        w_free = free * w
        if index == 0:
            a_w = hierarchy.drag * w_free + apply_hessian(hierarchy.fine, w_free)
        else:
            a_w = _element_matvec(hierarchy.coarse[index - 1], w_free)
        return free * a_w + (1.0 - free) * w

    return apply


def fine_operator(hierarchy: Hierarchy, w):
    """A w on the fine level (3, Nx+1, Ny+1, Nz+1), Dirichlet components mapped to themselves."""
    return _operator(hierarchy, 0)(w)


def _smooth(hierarchy: Hierarchy, index: int, z, r, sweeps: int = SMOOTHING_SWEEPS):
    """``sweeps`` damped block-Jacobi sweeps (a loop, not unrolled: the V-cycle sits inside
    every GMRES iteration, and unrolling made the implicit step slow to compile)."""
    operator = _operator(hierarchy, index)
    smoother = hierarchy.smoothers[index]

    def sweep(_, z):
        residual = materialised(r - operator(z))
        return z + smoother.damping * _apply_blocks(smoother.block_inverse, residual)

    return jax.lax.fori_loop(0, sweeps, sweep, z)


def _pre_smooth(hierarchy: Hierarchy, index: int, r):
    """:data:`SMOOTHING_SWEEPS` sweeps from z = 0. The first needs no product with A (its
    residual is r), which saves a sixth of the V-cycle; the result is the same."""
    smoother = hierarchy.smoothers[index]
    z = smoother.damping * _apply_blocks(smoother.block_inverse, r)
    return _smooth(hierarchy, index, z, r, SMOOTHING_SWEEPS - 1)


def _v_cycle(hierarchy: Hierarchy, index: int, r):
    if index == len(hierarchy.smoothers) - 1:
        return (hierarchy.coarse_inverse @ r.reshape(-1)).reshape(r.shape)
    axes = hierarchy.axes[index]
    free = hierarchy.smoothers[index].free
    coarse_free = hierarchy.smoothers[index + 1].free
    z = _pre_smooth(hierarchy, index, r)
    residual = free * (r - _operator(hierarchy, index)(z))
    coarse_rhs = coarse_free * restrict(residual, axes, coarse_free.shape[1:])
    correction = coarse_free * _v_cycle(hierarchy, index + 1, coarse_rhs)
    z = z + free * prolong(correction, axes, free.shape[1:])
    return _smooth(hierarchy, index, z, r)


def v_cycle(hierarchy: Hierarchy, r):
    """One V-cycle for A z = r from z = 0 (approximately A^-1 r), shape (3, Nx+1, Ny+1, Nz+1)."""
    free = hierarchy.smoothers[0].free
    return free * _v_cycle(hierarchy, 0, free * r) + (1.0 - free) * r


__all__ = [
    "COARSE_CUTOFF",
    "Hierarchy",
    "I1_HESSIAN",
    "Linearisation",
    "SMOOTHER_DAMPING",
    "POWER_ITERATIONS",
    "SMOOTHING_SWEEPS",
    "Smoother",
    "apply_hessian",
    "build",
    "child_weights",
    "convex_part",
    "element_coefficients",
    "fine_operator",
    "gel_hierarchy",
    "linearise",
    "precondition",
    "prolong",
    "restrict",
    "v_cycle",
]
