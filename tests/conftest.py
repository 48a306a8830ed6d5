"""Shared test set-up: the compiled programs of one test module are dropped after it.

The full suite compiles a few thousand JAX programs (every world shape, integrator and
stimulus of every module); kept for the whole session they hold several GB of the one pytest
process, which also hosts dask clusters and spawns CLI subprocesses. Tests in one module share
shapes, so the caches are cleared between modules only.
"""

from __future__ import annotations

import gc

import pytest


@pytest.fixture(autouse=True, scope="module")
def _drop_compiled_programs_after_module():
    yield
    import jax

    jax.clear_caches()
    gc.collect()
