"""The Krylov solvers of gelbots.krylov (flexible GMRES, preconditioned conjugate gradients)
against dense linear algebra."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gelbots.krylov import fgmres, pcg

N = 48


def _pytree(vector):
    """A length-N vector as a tuple of differently shaped leaves."""
    return (vector[: N // 2], vector[N // 2 :].reshape(2, N // 4))


def _flat(tree):
    return jnp.concatenate([leaf.ravel() for leaf in tree])


@pytest.fixture(scope="module")
def system():
    rng = np.random.default_rng(3)
    matrix = 3.0 * np.eye(N) + 0.4 * rng.normal(size=(N, N))  # nonsymmetric, well posed
    rhs = rng.normal(size=N)
    return matrix, rhs


def _operator(matrix):
    return lambda tree: _pytree(jnp.asarray(matrix) @ _flat(tree))


@pytest.mark.parametrize("restart, max_restarts", [(N, 1), (8, 40)])
@pytest.mark.slow
def test_solution_equals_the_dense_solve(system, restart, max_restarts):
    matrix, rhs = system
    result = jax.jit(
        lambda b: fgmres(
            _operator(matrix), b, tol=1e-11, restart=restart, max_restarts=max_restarts
        )
    )(_pytree(jnp.asarray(rhs)))
    assert bool(result.converged)
    np.testing.assert_allclose(_flat(result.x), np.linalg.solve(matrix, rhs), atol=1e-9)
    true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
    np.testing.assert_allclose(float(result.residual_norm), true_residual, rtol=1e-3, atol=1e-12)


@pytest.mark.slow
def test_tolerance_bounds_the_true_residual_and_stops_early(system):
    matrix, rhs = system
    for tol in (1e-1, 1e-3, 1e-6):
        result = fgmres(_operator(matrix), _pytree(jnp.asarray(rhs)), tol=tol, restart=N)
        true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
        assert true_residual <= tol * np.linalg.norm(rhs) * (1 + 1e-8)
        assert int(result.iterations) < N  # stopped as soon as the bound held
    loose = fgmres(_operator(matrix), _pytree(jnp.asarray(rhs)), tol=1e-1, restart=N)
    tight = fgmres(_operator(matrix), _pytree(jnp.asarray(rhs)), tol=1e-6, restart=N)
    assert int(loose.iterations) < int(tight.iterations)


@pytest.mark.slow
def test_float32_directions_keep_the_solve_exact(system):
    # the preconditioned vectors are rounded to float32 before A is applied to them, so the
    # residual estimate stays the true one and the solution reaches float64 accuracy
    matrix, rhs = system
    inverse = jnp.asarray(np.linalg.inv(matrix + 0.3 * np.eye(N)))

    def preconditioner(tree):  # float64 values: rounding them to float32 changes them
        return _pytree(inverse @ _flat(tree))

    result = fgmres(
        _operator(matrix),
        _pytree(jnp.asarray(rhs)),
        preconditioner,
        tol=1e-11,
        restart=N,
        storage=jnp.float32,
    )
    assert bool(result.converged)
    assert result.x[0].dtype == jnp.float64
    np.testing.assert_allclose(_flat(result.x), np.linalg.solve(matrix, rhs), atol=1e-10)
    true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
    np.testing.assert_allclose(float(result.residual_norm), true_residual, rtol=1e-2, atol=1e-12)


@pytest.mark.slow
def test_a_good_right_preconditioner_cuts_the_iterations(system):
    matrix, rhs = system
    rng = np.random.default_rng(4)
    approximate_inverse = jnp.asarray(np.linalg.inv(matrix + 0.05 * rng.normal(size=(N, N))))
    plain = fgmres(_operator(matrix), _pytree(jnp.asarray(rhs)), tol=1e-10, restart=N)
    preconditioned = fgmres(
        _operator(matrix),
        _pytree(jnp.asarray(rhs)),
        lambda tree: _pytree(approximate_inverse @ _flat(tree)),
        tol=1e-10,
        restart=N,
    )
    assert int(preconditioned.iterations) < int(plain.iterations) / 2
    np.testing.assert_allclose(_flat(preconditioned.x), np.linalg.solve(matrix, rhs), atol=1e-8)


def test_budget_exhausted_reports_not_converged(system):
    matrix, rhs = system
    result = fgmres(
        _operator(matrix), _pytree(jnp.asarray(rhs)), tol=1e-12, restart=3, max_restarts=2
    )
    assert not bool(result.converged)
    assert int(result.iterations) == 6
    true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
    assert true_residual < np.linalg.norm(rhs)  # still an improvement


def test_zero_right_hand_side_gives_zero():
    result = fgmres(lambda x: x, (jnp.zeros(4),), tol=1e-6, restart=4)
    assert bool(result.converged) and int(result.iterations) == 0
    np.testing.assert_array_equal(result.x[0], np.zeros(4))


@pytest.fixture(scope="module")
def spd_system():
    rng = np.random.default_rng(5)
    root = rng.normal(size=(N, N))
    matrix = root @ root.T / N + np.diag(rng.uniform(0.5, 5.0, size=N))  # SPD, spread diagonal
    return matrix, rng.normal(size=N), rng.normal(size=N)


def _jacobi(matrix):
    diagonal = jnp.asarray(np.diag(matrix))
    return lambda tree: _pytree(_flat(tree) / diagonal)


def test_conjugate_gradients_equal_the_dense_solve(spd_system):
    matrix, rhs, start = spd_system
    result = jax.jit(
        lambda b, x0: pcg(_operator(matrix), b, x0, _jacobi(matrix), tol=1e-12, maxiter=200)
    )(_pytree(jnp.asarray(rhs)), _pytree(jnp.asarray(start)))
    assert bool(result.converged)
    np.testing.assert_allclose(_flat(result.x), np.linalg.solve(matrix, rhs), atol=1e-10)
    true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
    assert true_residual <= 1e-11 * np.linalg.norm(rhs)
    assert 0 < int(result.iterations) < N


def test_conjugate_gradients_precondition_only_to_go_on(spd_system):
    # M = A^-1 solves in one iteration; a start at the solution needs none; the count of
    # iterations is that of the applications of M (a side effect counts them)
    matrix, rhs, _ = spd_system
    inverse = jnp.asarray(np.linalg.inv(matrix))
    solution = jnp.asarray(np.linalg.solve(matrix, rhs))
    b = _pytree(jnp.asarray(rhs))
    applied = []

    def exact(tree):
        jax.debug.callback(lambda: applied.append(1))
        return _pytree(inverse @ _flat(tree))

    one = pcg(_operator(matrix), b, _pytree(0.0 * solution), exact, tol=1e-10, maxiter=10)
    jax.effects_barrier()
    assert bool(one.converged) and int(one.iterations) == 1 and len(applied) == 1
    np.testing.assert_allclose(_flat(one.x), solution, atol=1e-10)
    none = pcg(_operator(matrix), b, _pytree(solution), exact, tol=1e-10, maxiter=10)
    jax.effects_barrier()
    assert bool(none.converged) and int(none.iterations) == 0 and len(applied) == 1


def test_conjugate_gradients_out_of_iterations_report_not_converged(spd_system):
    matrix, rhs, start = spd_system
    b, x0 = _pytree(jnp.asarray(rhs)), _pytree(jnp.asarray(start))
    result = pcg(_operator(matrix), b, x0, _jacobi(matrix), tol=1e-12, maxiter=3)
    assert not bool(result.converged) and int(result.iterations) == 3
    true_residual = np.linalg.norm(rhs - matrix @ np.asarray(_flat(result.x)))
    np.testing.assert_allclose(float(result.residual_norm), true_residual, rtol=1e-6)
    assert true_residual < np.linalg.norm(rhs - matrix @ start)
