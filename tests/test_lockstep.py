"""Scenario runs advanced together (gelbots.run.lockstep) equal separate runs; failures stay per run."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from test_config import CUBE

from gelbots import batch, config, engine
from gelbots.run import lockstep
from gelbots.scenario_run import run_scenario, scenario_program
from gelbots.scenarios import registry

# Every test uses the module's batch of runs (over a minute on 2 cores).
pytestmark = pytest.mark.slow

# Forward Euler at a fixed dt = 2 (no halving allowed): c0 = 1e-3 and 3e-3 are stable,
# c0 = 1e-2 fails at t = 4 (all with the same numerics and shape, so they share a batch);
# a frame every 2 τ0 makes four rounds (chunks) per run.
FIXED_DT = [
    "outputs.figures=false",
    "protocol.steps.0.duration=8",
    "outputs.series_every=2",
    'numerics.safety="off"',
    "numerics.dt=2.0",
    "numerics.dt_max=2.0",
    "numerics.dt_min=2.0",
]
MEMBERS = {
    "soft": ["materials.gel.c0=1e-3"],
    "stiff": ["materials.gel.c0=3e-3"],
    "failing": ["materials.gel.c0=1e-2"],
    "taller": ["materials.gel.c0=1e-3", "gels.0.size=[2, 2, 3]"],  # another shape: alone
}


def scenario(overrides):
    data = tomllib.loads(CUBE)
    for text in [*FIXED_DT, *overrides]:
        config.apply_override(data, text)
    return registry.validate_data(data, "test").resolved()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """(outcomes of drive_together, separate results or errors, batch sizes of the chunks)."""
    root = tmp_path_factory.mktemp("lockstep")
    configs = {name: scenario(overrides) for name, overrides in MEMBERS.items()}
    sizes = []
    original = batch.run_chunks

    def counting(worlds, states, t_ends, numerics):
        sizes.append(len(states))
        return original(worlds, states, t_ends, numerics)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(batch, "run_chunks", counting)
        programs = [scenario_program(cfg, root / f"together_{n}") for n, cfg in configs.items()]
        together = dict(zip(configs, lockstep.drive_together(programs), strict=True))
    alone = {}
    for name, cfg in configs.items():
        try:
            alone[name] = run_scenario(cfg, root / f"alone_{name}")
        except engine.StepFailure as failure:
            alone[name] = failure
    return together, alone, sizes


def test_members_that_share_a_shape_run_as_one_padded_batch(runs):
    _, _, sizes = runs
    # soft, stiff and failing (padded to 4) until the failure, then soft and stiff; "taller"
    # ran on its own
    assert sizes[0] == 4 and sizes[-1] == 2 and set(sizes) == {2, 4}
    assert [lockstep.padded_size(n) for n in (1, 2, 3, 5, 16, 17)] == [1, 2, 4, 8, 16, 32]


@pytest.mark.parametrize("name", ["soft", "stiff", "taller"])
def test_each_run_equals_its_separate_run(runs, name):
    together, alone, _ = runs
    outcome = together[name]
    assert outcome.error is None and outcome.seconds > 0
    run, reference = outcome.value, alone[name]
    assert run.summary["accepted_steps"] == reference.summary["accepted_steps"]
    assert run.summary["headline"] == pytest.approx(reference.summary["headline"], rel=1e-12)
    np.testing.assert_allclose(
        np.asarray(run.outcome.state.positions[0]),
        np.asarray(reference.outcome.state.positions[0]),
        rtol=1e-12,
    )
    assert run.outcome.records == reference.outcome.records


def test_a_failing_member_fails_alone_with_the_same_error(runs):
    together, alone, _ = runs
    error = together["failing"].error
    assert isinstance(error, engine.StepFailure)
    assert str(error) == str(alone["failing"])
    assert "dt_min = 2 at t = 4" in str(error)


def test_a_failing_batched_chunk_falls_back_to_one_by_one(runs, tmp_path, monkeypatch):
    _, alone, _ = runs

    def broken(*args):
        raise RuntimeError("out of device memory")

    monkeypatch.setattr(batch, "run_chunks", broken)
    names = ["soft", "stiff"]
    programs = [scenario_program(scenario(MEMBERS[n]), tmp_path / n) for n in names]
    for name, outcome in zip(names, lockstep.drive_together(programs), strict=True):
        assert outcome.error is None
        assert outcome.value.summary["headline"] == alone[name].summary["headline"]
