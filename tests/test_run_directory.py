"""gelbots.run (sinks, directory, signals): exact state round trip, resume = uninterrupted, interrupts, failures, sinks."""

import os
import signal

import h5py
import numpy as np
import pytest

from gelbots import engine, integrators
from gelbots.io import (
    is_valid_checkpoint,
    latest_checkpoint,
    load_checkpoint,
    read_times,
    save_checkpoint,
)
from gelbots.run import loop
from gelbots.run.directory import resume_state
from gelbots.run.loop import advance_to, enter_world, run_phases
from gelbots.run.signals import InterruptFlag, RunInterrupted, interrupt_on_signals
from gelbots.run.sinks import (
    SERIES_FIELDS,
    CheckpointSink,
    SeriesSink,
    open_series,
    state_from_arrays,
    state_to_arrays,
)
from gelbots.scenarios import free_swelling
from gelbots.units import TAU0_SECONDS

SPEC = free_swelling.FreeSwellingSpec(size=2, t_end=400.0, observe_every=10.0)


@pytest.fixture(scope="module")
def setup():
    return free_swelling.build(SPEC)


def bits(state):
    """Every leaf of a state as raw bytes (bit-for-bit comparison)."""
    return {
        name: (
            [np.asarray(x).tobytes() for x in value]
            if isinstance(value, dict)
            else np.asarray(value).tobytes()
        )
        for name, value in state_to_arrays(state).items()
    }


def run(setup, directory, stop=None, sinks=(), progress=None, state=None, numerics=None):
    """run_phases in ``directory`` with a series and checkpoints; returns (state, records)."""
    world = setup.phases[0].world
    resume_time = None if state is None else float(state.t)
    writer = open_series(directory / "series.h5", world, resume_time=resume_time)
    with writer:
        series = SeriesSink(writer, world)
        checkpoints = CheckpointSink(
            directory / "checkpoints", 50.0, keep=2, metadata={"scenario": "test"}
        )
        return run_phases(
            setup.phases,
            setup.initial_state if state is None else state,
            engine.Numerics() if numerics is None else numerics,
            sinks=sinks,
            series=series,
            checkpoints=checkpoints,
            stop=stop,
            progress=progress,
        )


@pytest.fixture(scope="module")
def uninterrupted(setup, tmp_path_factory):
    directory = tmp_path_factory.mktemp("full")
    state, records = run(setup, directory)
    return directory, state, records


def test_state_arrays_round_trip_is_exact(setup, uninterrupted, tmp_path):
    _, state, _ = uninterrupted
    arrays = state_to_arrays(state)
    assert set(arrays["positions"]) == {"gel0"} and arrays["steps"].shape == ()
    path = tmp_path / "c.h5"
    save_checkpoint(path, arrays)
    loaded, _ = load_checkpoint(path)
    back = state_from_arrays(setup.initial_state, loaded)
    assert bits(back) == bits(state)
    assert all(np.asarray(a).dtype == np.asarray(b).dtype for a, b in zip(back.p_u, state.p_u))
    wrong = dict(loaded, positions={"gel0": np.zeros((3, 2, 2, 2))})
    with pytest.raises(ValueError, match="positions/gel0"):
        state_from_arrays(setup.initial_state, wrong)


def test_uninterrupted_run_reaches_rest_and_writes_outputs(uninterrupted):
    directory, state, records = uninterrupted
    assert [r.name for r in records] == ["equilibrate", "jump"]
    assert records[0].t_end == 0.0 and records[1].at_rest
    times, seconds = read_times(directory / "series.h5")
    assert times[-1] == float(state.t)
    np.testing.assert_allclose(seconds, times * TAU0_SECONDS)
    with h5py.File(directory / "series.h5") as h5:
        fields = set(h5["frames/000001/cell"])
    assert fields == set(SERIES_FIELDS)
    kept = sorted((directory / "checkpoints").glob("checkpoint_*.h5"))
    assert len(kept) == 2  # keep=2 pruned the older ones
    _, meta = load_checkpoint(latest_checkpoint(directory / "checkpoints"))
    assert meta["reason"] == "complete" and meta["scenario"] == "test"
    assert meta["progress"]["phase"] == 2 and meta["steps"] == int(state.steps)


def test_interrupt_then_resume_is_bit_identical(setup, uninterrupted, tmp_path):
    _, full, full_records = uninterrupted
    flag = InterruptFlag()
    calls = []

    def interrupter(t, state, observables):
        calls.append(t)
        if len(calls) == 4:
            flag.set(signal.SIGTERM)

    with pytest.raises(RunInterrupted) as caught:
        run(setup, tmp_path, stop=flag, sinks=[interrupter])
    error = caught.value
    assert error.exit_code == 143 and "SIGTERM" in str(error)
    assert RunInterrupted(error.state, signal.SIGINT, None).exit_code == 130
    assert is_valid_checkpoint(error.checkpoint)
    stopped_at = float(error.state.t)
    assert 0.0 < stopped_at < float(full.t)
    assert read_times(tmp_path / "series.h5")[0][-1] == stopped_at
    state, metadata = resume_state(tmp_path, setup.initial_state)
    assert metadata["reason"] == "interrupted" and float(state.t) == stopped_at
    final, records = run(setup, tmp_path, progress=metadata["progress"], state=state)
    assert bits(final) == bits(full)
    assert records == full_records
    times = read_times(tmp_path / "series.h5")[0]
    assert np.all(np.diff(times) > 0) and times[-1] == float(full.t)


def test_step_failure_writes_last_good_checkpoint(setup, tmp_path, monkeypatch):
    original = integrators.run_chunk
    seen = []

    def failing(world, state, *args, **kwargs):  # the third compiled chunk fails
        seen.append(state)
        if len(seen) == 3:
            raise engine.StepFailure("boom", state, "cube", (0, 0, 0), (0.5,) * 3, "test")
        return original(world, state, *args, **kwargs)

    monkeypatch.setattr(integrators, "run_chunk", failing)
    with pytest.raises(engine.StepFailure):
        run(setup, tmp_path)
    path = latest_checkpoint(tmp_path / "checkpoints")
    arrays, meta = load_checkpoint(path)
    assert meta["reason"] == "failure" and meta["progress"]["phase"] == 1
    restored = state_from_arrays(setup.initial_state, arrays)
    assert bits(restored) == bits(seen[-1])
    assert read_times(tmp_path / "series.h5")[0][-1] == float(seen[-1].t)
    assert not list(tmp_path.rglob("*.tmp"))


def test_signal_handler_sets_flag_and_restores(monkeypatch):
    before = signal.getsignal(signal.SIGTERM)
    with interrupt_on_signals() as flag:
        assert not flag()
        os.kill(os.getpid(), signal.SIGTERM)
        assert flag() and flag.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before


def test_second_signal_exits_at_once_and_says_so(monkeypatch, capfd):
    exits = []
    monkeypatch.setattr(os, "_exit", exits.append)  # what exit_now calls
    with interrupt_on_signals() as flag:
        os.kill(os.getpid(), signal.SIGINT)
        assert flag() and not exits
        os.kill(os.getpid(), signal.SIGINT)
    assert exits == [130]
    err = capfd.readouterr().err
    assert err.startswith("stopped: second SIGINT") and "without a checkpoint" in err


def test_stop_is_honoured_after_one_chunk_and_resumes_bit_identically(setup, tmp_path, monkeypatch):
    numerics = engine.Numerics(chunk_steps=4)  # several chunks per observation interval
    (tmp_path / "full").mkdir()
    (tmp_path / "cut").mkdir()
    full, full_records = run(setup, tmp_path / "full", numerics=numerics)
    flag, chunks, original = InterruptFlag(), [], integrators.run_chunk

    def counting(world, state, *args, **kwargs):
        chunks.append(float(state.t))
        if len(chunks) == 7:
            flag.set(signal.SIGINT)
        return original(world, state, *args, **kwargs)

    monkeypatch.setattr(integrators, "run_chunk", counting)
    with pytest.raises(RunInterrupted) as caught:
        run(setup, tmp_path / "cut", stop=flag, numerics=numerics)
    monkeypatch.undo()
    assert len(chunks) == 7  # no chunk after the one during which the flag was set
    stopped_at = float(caught.value.state.t)
    assert stopped_at % SPEC.observe_every != 0.0  # inside an observation interval
    state, metadata = resume_state(tmp_path / "cut", setup.initial_state)
    assert float(state.t) == stopped_at and metadata["reason"] == "interrupted"
    final, records = run(
        setup, tmp_path / "cut", progress=metadata["progress"], state=state, numerics=numerics
    )
    assert bits(final) == bits(full) and records == full_records
    np.testing.assert_array_equal(
        read_times(tmp_path / "cut" / "series.h5")[0],
        read_times(tmp_path / "full" / "series.h5")[0],
    )


def test_stop_inside_a_chunk_resumes_that_chunk_bit_identically(setup, tmp_path, monkeypatch):
    numerics = engine.Numerics(chunk_steps=64)  # rest checks every 64 attempts
    (tmp_path / "full").mkdir()
    (tmp_path / "cut").mkdir()
    full, full_records = run(setup, tmp_path / "full", numerics=numerics)
    # requests of 4 attempts whatever their wall time: the stop falls inside a chunk
    monkeypatch.setattr(loop.ChunkPacer, "next_size", lambda self, steps: min(4, steps - self.done))
    flag, sizes, original = InterruptFlag(), [], integrators.run_chunk

    def counting(world, state, t_end, request_numerics):
        sizes.append(request_numerics.chunk_steps)
        if len(sizes) == 7:
            flag.set(signal.SIGTERM)
        return original(world, state, t_end, request_numerics)

    monkeypatch.setattr(integrators, "run_chunk", counting)
    with pytest.raises(RunInterrupted) as caught:
        run(setup, tmp_path / "cut", stop=flag, numerics=numerics)
    assert sizes == [4] * 7
    state, metadata = resume_state(tmp_path / "cut", setup.initial_state)
    assert 0 < metadata["progress"]["chunk_done"] < 64
    assert float(state.t) == float(caught.value.state.t)
    final, records = run(
        setup, tmp_path / "cut", progress=metadata["progress"], state=state, numerics=numerics
    )
    assert bits(final) == bits(full) and records == full_records


def test_chunk_pacer_sizes_requests_by_wall_time():
    pacer = loop.ChunkPacer()
    assert pacer.next_size(256) == loop.FIRST_REQUEST_STEPS
    pacer.record(16, 4 * loop.REQUEST_SECONDS)  # 4x too slow: 4 attempts next
    assert pacer.size == 4
    pacer.record(4, 0.0)  # instant: grows 4x at most
    assert pacer.size == 16
    pacer.record(16, loop.REQUEST_SECONDS / 3)  # 48 wanted: a power of two below
    assert pacer.size == 32
    pacer.done = 250
    assert pacer.next_size(256) == 6  # never past the chunk's end
    pacer.record(1, 100.0)
    assert pacer.size == 1


def test_a_stability_cap_below_dt_min_fails_instead_of_crawling(setup):
    numerics = engine.Numerics(mobility=1e12)  # dt_stable ~ 1e-12 tau0, far below dt_min
    world = setup.phases[1].world
    state = enter_world(world, setup.initial_state, numerics)
    assert engine.stable_time_step(state) < numerics.dt_min
    with pytest.raises(engine.StepFailure) as caught:
        advance_to(world, state, 10.0, numerics)
    message = str(caught.value)
    assert "time step fell below dt_min = 1e-06 at t = 0:" in message
    assert "stability estimate dt_stable" in message and "numerics.mobility" in message
    assert float(caught.value.state.t) == 0.0 and int(caught.value.state.status) == 0
    # the last step of an interval may be shorter than dt_min: it lands on the interval end
    landed = advance_to(world, enter_world(world, state, engine.Numerics()), 1e-9)
    assert float(landed.t) == 1e-9


def test_series_sink_cadence(setup, tmp_path):
    world = setup.phases[1].world
    writer = open_series(tmp_path / "every.h5", world)
    every = SeriesSink(writer, world, every=3)
    writer2 = open_series(tmp_path / "interval.h5", world)
    timed = SeriesSink(writer2, world, interval=25.0)
    state = enter_world(world, setup.initial_state, engine.Numerics())
    state = advance_to(world, state, 100.0, engine.Numerics(), [every, timed], observe_every=10.0)
    writer.close()
    writer2.close()
    assert float(state.t) == 100.0
    np.testing.assert_array_equal(read_times(tmp_path / "every.h5")[0], [10.0, 40.0, 70.0, 100.0])
    np.testing.assert_array_equal(
        read_times(tmp_path / "interval.h5")[0], [10.0, 30.0, 50.0, 80.0, 100.0]
    )
