"""gelbots.memory: the estimate from the shape (exact counts, linear in elements and nodes,
the implicit solver's vectors), and the refusal lines."""

from __future__ import annotations

import pytest

from gelbots import memory
from gelbots.implicit import ImplicitOptions


def test_grid_counts_are_exact_for_any_size():
    assert memory.grid_counts((2, 3, 4)) == (24, 3 * 4 * 5)
    big = 10**30
    assert memory.grid_counts((big, 1, 1)) == (big, (big + 1) * 4)


def test_estimate_is_linear_in_elements_and_nodes():
    one = memory.estimate_bytes([(4, 4, 4)])
    assert one == memory.BASE + 64 * memory.PER_ELEMENT + 125 * memory.PER_NODE
    two = memory.estimate_bytes([(4, 4, 4), (4, 4, 4)])
    assert two - memory.BASE == 2 * (one - memory.BASE)
    implicit = memory.estimate_bytes([(4, 4, 4)], implicit=True)
    assert implicit - one == 125 * 3 * 8 * memory.IMPLICIT_VECTORS


def test_implicit_vectors_follow_the_solver_settings():
    assert memory.IMPLICIT_VECTORS == 2 * ImplicitOptions().krylov_dim + 1 + 16


def test_memory_problem_names_the_estimate_and_the_available_memory():
    assert memory.memory_problem([(8, 8, 8)], available=2**40) is None
    need = memory.estimate_bytes([(100, 100, 100)])
    line = memory.memory_problem([(100, 100, 100)], available=need - 1)
    assert line.startswith("1000000 elements need about 3.")
    assert memory.format_bytes(need) in line and memory.format_bytes(need - 1) in line
    fits_explicit = memory.memory_problem([(50, 50, 50)], available=need)
    assert fits_explicit is None
    implicit = memory.estimate_bytes([(50, 50, 50)], implicit=True)
    line = memory.memory_problem([(50, 50, 50)], implicit=True, available=implicit - 1)
    assert "with the implicit solver" in line


@pytest.mark.parametrize("shape", [(2**11, 2**10, 2**10), (10**20, 1, 1)])
def test_unrepresentable_sizes_are_refused_whatever_the_memory(shape):
    line = memory.memory_problem([shape], available=2**80)
    assert "cannot be represented" in line and str(memory.MAX_ELEMENTS) in line


def test_format_bytes():
    assert memory.format_bytes(512) == "512 B"
    assert memory.format_bytes(3 * 2**30) == "3 GiB"
    assert memory.format_bytes(1.5 * 2**20) == "1.5 MiB"
