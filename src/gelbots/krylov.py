"""Krylov solvers over pytrees: right-preconditioned flexible GMRES (the linear solves of
:mod:`gelbots.implicit`) and preconditioned conjugate gradients (the solution box,
:mod:`gelbots.solution`).

Solves A x = b for a linear operator A given as a function, with a preconditioner M applied on
the right: the Krylov space is built from A M, and the solution is x = sum_k y_k z_k with the
preconditioned vectors z_k = M v_k kept (the flexible variant, Saad 1993, SIAM J. Sci. Comput.
14, 461), so the result needs no extra application of M.

Why not ``jax.scipy.sparse.linalg.gmres``: it preconditions on the left, so its tolerance bounds
|M (b - A x)|, not the true residual |b - A x|; and it recomputes the residual (one more A and M)
after every restart cycle, converged or not. Here the tolerance bounds the true residual (up to
round-off in the Arnoldi recurrence), which an inexact Newton method with a forcing term needs
(:mod:`gelbots.implicit`), and a converged solve stops at once.

Orthogonalisation: modified Gram-Schmidt over the basis vectors built so far (k dot products in
iteration k: the cost follows the iterations used, not the cycle length). The
Hessenberg matrix is reduced to triangular form by Givens rotations as it grows, so the
residual norm of every iterate is known without forming it.

Vectors are pytrees of float arrays (in the implicit step: tuples over gels of node fields).

Why not ``jax.scipy.sparse.linalg.cg`` for the symmetric positive definite solves: it applies
the preconditioner once more after the iteration that converged (to a direction it never
uses), and tells neither how many iterations it took nor whether it converged. Where the
preconditioner is the dearest part of an iteration (the box's exact inverse, four times the
cost of the operator) and a solve takes 3-4 iterations, that last application is a quarter
of the solve. :func:`pcg` checks the residual first and preconditions only to go on.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class KrylovResult:
    """Outcome of :func:`fgmres` and :func:`pcg`.

    Attributes
    ----------
    x : pytree
        Approximate solution.
    residual_norm : scalar
        Estimated |b - A x|_2 (the recurrence of the method; exact in exact arithmetic).
    iterations : int32 scalar
        Krylov iterations (of GMRES: applications of A M over all cycles).
    converged : bool scalar
        residual_norm <= tol |b|_2.
    """

    x: object
    residual_norm: jax.Array
    iterations: jax.Array
    converged: jax.Array


def _dot(x, y):
    leaves = zip(jax.tree_util.tree_leaves(x), jax.tree_util.tree_leaves(y), strict=True)
    return sum(jnp.vdot(u, v) for u, v in leaves)


def _norm(tree):
    return jnp.sqrt(sum(jnp.sum(leaf * leaf) for leaf in jax.tree_util.tree_leaves(tree)))


def _scaled_sum(alpha, x, beta, y):
    return jax.tree_util.tree_map(lambda u, v: alpha * u + beta * v, x, y)


def _set(basis, k, value):
    return jax.tree_util.tree_map(lambda v, x: v.at[k].set(x), basis, value)


def _get(basis, k):
    return jax.tree_util.tree_map(lambda v: v[k], basis)


def _givens(a, b):
    """(c, s) with [c s; -s c] [a; b] = [r; 0]."""
    r = jnp.hypot(a, b)
    safe = jnp.where(r > 0.0, r, 1.0)
    return jnp.where(r > 0.0, a / safe, 1.0), jnp.where(r > 0.0, b / safe, 0.0)


def _cycle(operator, preconditioner, x0, r0, target, restart, iterations, budget, storage):
    """One GMRES cycle of at most ``restart`` iterations from x0 with residual r0 = b - A x0,
    the preconditioned vectors kept in the dtype ``storage`` (None: r0's); returns
    (x, |r|, iterations)."""
    beta = _norm(r0)
    dtype = beta.dtype
    v0 = jax.tree_util.tree_map(lambda v: v / jnp.where(beta > 0, beta, 1), r0)
    basis = _set(
        jax.tree_util.tree_map(lambda leaf: jnp.zeros((restart + 1, *leaf.shape), leaf.dtype), r0),
        0,
        v0,
    )
    directions = jax.tree_util.tree_map(
        lambda leaf: jnp.zeros((restart, *leaf.shape), storage or leaf.dtype), r0
    )
    triangle = jnp.eye(restart, dtype=dtype)  # unused columns stay identity: solvable system
    rhs = jnp.zeros(restart + 1, dtype).at[0].set(beta)
    rotations = jnp.zeros((restart, 2), dtype)

    def running(carry):
        k, _, _, _, _, rhs, _, used = carry
        return (k < restart) & (jnp.abs(rhs[k]) > target) & (used < budget)

    def iterate(carry):
        k, v_k, basis, directions, triangle, rhs, rotations, used = carry
        stored = jax.tree_util.tree_map(
            lambda v, d: v.astype(d.dtype), preconditioner(v_k), directions
        )
        z = jax.tree_util.tree_map(lambda v, x: v.astype(x.dtype), stored, x0)
        w = operator(z)  # of the stored (rounded) vector, so the Arnoldi relation holds exactly
        directions = _set(directions, k, stored)

        # modified Gram-Schmidt against basis[0..k]. The basis goes through the loop's state and
        # the newest vector v_k through the outer carry: read from a closure (or basis[k] at
        # the top of the iteration), it made XLA copy the whole basis twice per iteration.
        def orthogonalise(j, state):
            basis, w, column = state
            v = _get(basis, j)
            h = _dot(v, w)
            return basis, _scaled_sum(1.0, w, -h, v), column.at[j].set(h)

        basis, w, column = jax.lax.fori_loop(
            0, k + 1, orthogonalise, (basis, w, jnp.zeros(restart + 1, dtype))
        )
        norm_w = _norm(w)
        v_next = jax.tree_util.tree_map(lambda v: v / jnp.where(norm_w > 0, norm_w, 1), w)
        basis = _set(basis, k + 1, v_next)
        column = column.at[k + 1].set(norm_w)

        def rotate(j, col):  # the rotations of the earlier columns, in order
            c, s = rotations[j]
            a, b_ = col[j], col[j + 1]
            return col.at[j].set(c * a + s * b_).at[j + 1].set(-s * a + c * b_)

        column = jax.lax.fori_loop(0, k, rotate, column)
        c, s = _givens(column[k], column[k + 1])
        column = column.at[k].set(c * column[k] + s * column[k + 1]).at[k + 1].set(0.0)
        rotations = rotations.at[k].set(jnp.stack([c, s]))
        rhs = rhs.at[k + 1].set(-s * rhs[k]).at[k].set(c * rhs[k])
        triangle = triangle.at[:, k].set(column[:restart])
        return k + 1, v_next, basis, directions, triangle, rhs, rotations, used + 1

    carry = (jnp.int32(0), v0, basis, directions, triangle, rhs, rotations, iterations)
    k, _, _, directions, triangle, rhs, _, iterations = jax.lax.while_loop(running, iterate, carry)
    used_rhs = jnp.where(jnp.arange(restart) < k, rhs[:restart], 0.0)
    y = jax.scipy.linalg.solve_triangular(triangle, used_rhs, lower=False)

    def add_direction(j, x):  # x += y_j z_j over the k directions built, in x's precision
        return jax.tree_util.tree_map(lambda x, d: x + y[j] * d[j].astype(x.dtype), x, directions)

    x = jax.lax.fori_loop(0, k, add_direction, x0)
    return x, jnp.abs(rhs[k]), iterations


def fgmres(operator, b, preconditioner=None, *, tol=1e-3, restart=20, max_restarts=5, storage=None):
    """Solve A x = b from x = 0 by restarted, right-preconditioned flexible GMRES.

    Parameters
    ----------
    operator : callable
        x -> A x on pytrees shaped like ``b``.
    b : pytree of float arrays
        Right-hand side.
    preconditioner : callable or None
        v -> M v, an approximation of A^-1 v (None: identity).
    tol : float or scalar array
        Stop when |b - A x|_2 <= tol |b|_2.
    restart : int
        Krylov vectors per cycle (static; memory is 2 ``restart`` + 1 vectors).
    max_restarts : int or scalar array
        Cycles at most, so at most ``restart`` x ``max_restarts`` iterations.
    storage : dtype or None
        Of the kept preconditioned vectors z_k (None: that of ``b``). A narrower type (float32
        for a float32 preconditioner) halves their memory and traffic and costs no accuracy:
        each z_k is rounded before A is applied to it, so the method stays exact for the
        vectors it keeps (the preconditioner just becomes the rounded one).

    Returns
    -------
    KrylovResult
    """
    if preconditioner is None:

        def preconditioner(v):
            return v

    x0 = jax.tree_util.tree_map(jnp.zeros_like, b)
    target = tol * _norm(b)
    budget = restart * max_restarts

    def running(carry):
        _, norm, iterations, cycles = carry
        return (norm > target) & (iterations < budget) & (cycles < max_restarts)

    def cycle(carry):
        x, _, iterations, cycles = carry
        # the first cycle starts from x = 0, where the residual is b: no product needed
        r0 = jax.lax.cond(
            cycles > 0, lambda x: _scaled_sum(1.0, b, -1.0, operator(x)), lambda x: b, x
        )
        x, norm, iterations = _cycle(
            operator, preconditioner, x, r0, target, restart, iterations, budget, storage
        )
        return x, norm, iterations, cycles + 1

    carry = (x0, _norm(b), jnp.int32(0), jnp.int32(0))
    x, norm, iterations, _ = jax.lax.while_loop(running, cycle, carry)
    return KrylovResult(x, norm, iterations, norm <= target)


def pcg(operator, b, x0, preconditioner, *, tol, maxiter):
    """Solve A x = b for a symmetric positive definite A by preconditioned conjugate gradients
    (Hestenes & Stiefel 1952), from x0.

    Each iteration applies M once and A once; the residual is checked before M, so a
    converged solve ends without a further application.

    Parameters
    ----------
    operator : callable
        x -> A x on pytrees shaped like ``b`` (symmetric positive definite).
    b : pytree of float arrays
        Right-hand side.
    x0 : pytree like ``b``
        Start.
    preconditioner : callable
        r -> M r, symmetric positive definite, an approximation of A^-1 r.
    tol : float or scalar array
        Stop when |b - A x|_2 <= tol |b|_2 (the recurrence's residual).
    maxiter : int or scalar array
        Iterations at most.

    Returns
    -------
    KrylovResult
    """
    target = tol * _norm(b)
    r0 = _scaled_sum(1.0, b, -1.0, operator(x0))

    def running(carry):
        _, r, _, _, iterations = carry
        return (_norm(r) > target) & (iterations < maxiter)

    def iterate(carry):
        x, r, p, rz_previous, iterations = carry
        z = preconditioner(r)
        rz = _dot(r, z)
        # the first direction is z itself (p = 0 then)
        beta = jnp.where(iterations > 0, rz / rz_previous, 0.0)
        p = _scaled_sum(1.0, z, beta, p)
        ap = operator(p)
        alpha = rz / _dot(p, ap)
        return (
            _scaled_sum(1.0, x, alpha, p),
            _scaled_sum(1.0, r, -alpha, ap),
            p,
            rz,
            iterations + 1,
        )

    zero = jax.tree_util.tree_map(jnp.zeros_like, b)
    carry = (x0, r0, zero, jnp.ones(()), jnp.int32(0))
    x, r, _, _, iterations = jax.lax.while_loop(running, iterate, carry)
    norm = _norm(r)
    return KrylovResult(x, norm, iterations, norm <= target)


__all__ = ["KrylovResult", "fgmres", "pcg"]
