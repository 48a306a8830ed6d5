"""``gelbots walk``: output directory with summary, figures, animation, one run directory per
run (series, checkpoints); SIGTERM/SIGKILL and exact ``--resume``; one-line errors."""

import json
import signal
from pathlib import Path

import h5py
import numpy as np
import pytest
from cli_helpers import interrupt_after_checkpoint, invoke_cli, run_gelbots, start_gelbots
from PIL import Image
from typer import BadParameter

from gelbots.cli._types import blocks, gap_or_rule, size3
from gelbots.io import latest_checkpoint, load_checkpoint, read_times
from gelbots.run.directory import CHECKPOINT_DIR

TINY = [
    "--cycles",
    "1",
    "--end-size",
    "2x2x4",
    "--middle-size",
    "6x2x2",
    "--step-cap",
    "400",
    "--speed-tol",
    "1e-3",
    "--no-compile-cache",
]


def run(monkeypatch, capsys, *args):
    return invoke_cli(monkeypatch, capsys, "walk", *args)


@pytest.mark.slow
def test_walk_writes_the_run_directory(monkeypatch, capsys, tmp_path):
    out = tmp_path / "walk"
    code, stdout, stderr = run(monkeypatch, capsys, *TINY, "--out", str(out))
    assert code == 0, stderr
    for name in ("walk.png", "strides.png", "gait.png"):
        with Image.open(out / name) as image:
            image.verify()
        with Image.open(out / name) as image:
            assert image.format == "PNG" and image.size[0] > 300
    with Image.open(out / "walk.gif") as gif:
        assert gif.format == "GIF" and gif.n_frames > 5
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["runs"]) == {"noloops", "loops"}
    for entry in summary["runs"].values():
        assert len(entry["stride_per_cycle"]) == 1
        assert entry["stride_mean_cycles"] == [1]
        assert entry["stride_mean"] == pytest.approx(entry["stride_per_cycle"][0])
        assert entry["stride_mean_um"] == pytest.approx(40.0 * entry["stride_mean"])
        assert entry["time_per_cycle_s"][0] == pytest.approx(11.0 * entry["time_per_cycle_tau0"][0])
        assert [s["name"] for s in entry["protocol_steps"]][:2] == ["equilibrate", "cool L"]
        assert all(s["reached_cap"] == (s["at_rest"] is False) for s in entry["protocol_steps"])
        assert {"steps", "stride_per_cycle", "cycle_time_tau0"} <= set(entry["metrics"])
        assert entry["bot"]["plate_gap"] > 0
    loops, plain = summary["runs"]["loops"], summary["runs"]["noloops"]
    assert summary["ratio_loops_to_noloops"] == pytest.approx(
        loops["stride_mean"] / plain["stride_mean"]
    )
    assert loops["bot"]["design"]["loop_blocks"] == ["M"]
    assert plain["bot"]["design"]["loop_blocks"] == []
    for name in ("noloops", "loops"):
        run_dir = out / name
        assert (run_dir / "series.xdmf").is_file() and (run_dir / "run.log").is_file()
        with h5py.File(run_dir / "series.h5", "r") as h5:
            times = h5["time"][:]
            assert times.size > 8 and np.all(np.diff(times) > 0)
            last = h5[f"frames/{times.size - 1:06d}"]
            assert {"phi", "p_u", "temperature", "region"} <= set(last["cell"])
            assert {"plate_load", "on_bottom", "on_top", "velocity"} <= set(last["node"])
            assert last["geometry"].shape == (h5["topology/node_gel_id"].shape[0], 3)
            p_u = last["cell/p_u"][:]
            assert (p_u.max() > 0) == (name == "loops")
        _, metadata = load_checkpoint(latest_checkpoint(run_dir / CHECKPOINT_DIR))
        assert metadata["reason"] == "complete"
        assert json.loads((run_dir / "summary.json").read_text()) == summary["runs"][name]
    meta = json.loads((out / "meta.json").read_text())
    assert meta["command"] == "gelbots walk"
    assert meta["cycles"] == 1 and meta["step_cap"] == 400.0
    assert "stride" in stdout and "wall" in stdout
    # a second run into the same directory is refused without --overwrite
    code, _, stderr = run(monkeypatch, capsys, *TINY, "--out", str(out))
    assert code == 2 and "--overwrite" in stderr and len(stderr.strip().splitlines()) == 1
    # --resume of a complete walk runs nothing again and writes the same summary
    code, _, stderr = run(monkeypatch, capsys, "--resume", "--out", str(out), "--no-compile-cache")
    assert code == 0, stderr
    again = json.loads((out / "summary.json").read_text())
    assert again["runs"] == summary["runs"]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--cycles", "0"], "--cycles"),
        (["--cycles", "two"], "--cycles"),
        (["--end-size", "4x4"], "--end-size"),
        (["--middle-size", "12x8x4"], "--middle-size"),
        (["--loop-blocks", "Q"], "--loop-blocks"),
        (["--friction", "-1"], "--friction"),
        (["--friction-law", "glue"], "--friction-law"),
        (["--runs", "all"], "--runs"),
        (["--cold", "40"], "--cold"),
        (["--plate-gap", "0"], "--plate-gap"),
        (["--loop-length", "0"], "--loop-length"),
        (["--animation", "avi"], "--animation"),
        (["--checkpoint-every", "0"], "--checkpoint-every"),
        (["--resume"], "--resume"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(monkeypatch, capsys, tmp_path, args, fragment):
    out = ["--out", str(tmp_path / "x"), "--no-compile-cache"]
    code, _, stderr = run(monkeypatch, capsys, *args, *out)
    assert code == 2
    assert fragment in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_parsers():
    assert size3("4x4x8") == (4, 4, 8)
    assert blocks("l, m,R") == ("L", "M", "R")
    assert gap_or_rule("rule") is None and gap_or_rule("2.5") == 2.5
    with pytest.raises(BadParameter, match="twice"):
        blocks("M,M")
    with pytest.raises(BadParameter, match="'rule' or a number > 0"):
        gap_or_rule("-1")


# ---------------------------------------------------------------------------------------------
# Interrupt and resume

#: One small run of two cycles, with a checkpoint every 50 τ0.
LONG = [*TINY, "--cycles", "2", "--runs", "noloops", "--checkpoint-every", "50", "--quiet"]
LONG[LONG.index("--no-compile-cache")] = "--compile-cache"  # the tests' own cache (env)


def _final(out: Path) -> tuple[dict, np.ndarray, np.ndarray]:
    """(summary entry, final positions, series times) of the noloops run in ``out``."""
    run_dir = out / "noloops"
    arrays, metadata = load_checkpoint(latest_checkpoint(run_dir / CHECKPOINT_DIR))
    assert metadata["reason"] == "complete"
    entry = json.loads((out / "summary.json").read_text())["runs"]["noloops"]
    return entry, arrays["positions"]["gel0"], read_times(run_dir / "series.h5")[0]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small walk, uninterrupted: (summary entry, final positions, series times)."""
    base = tmp_path_factory.mktemp("walk-reference")
    done = run_gelbots(["walk", *LONG, "--out", str(base / "out")], base.parent / "jax-cache")
    assert done.returncode == 0, done.stderr
    return _final(base / "out")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.slow
def test_interrupted_walk_resumes_exactly(reference, tmp_path, sig):
    entry, positions, times = reference
    out, cache = tmp_path / "out", tmp_path.parent / "jax-cache"
    process = start_gelbots(["walk", *LONG, "--out", str(out)], cache)
    interrupt_after_checkpoint(process, out / "noloops" / CHECKPOINT_DIR, sig)
    assert not (out / "summary.json").exists()
    resumed = run_gelbots(["walk", "--resume", "--out", str(out), "--quiet"], cache)
    assert resumed.returncode == 0, resumed.stderr
    again, final, resumed_times = _final(out)
    np.testing.assert_array_equal(final, positions)
    assert again["stride_per_cycle"] == entry["stride_per_cycle"]
    assert again["protocol_steps"] == entry["protocol_steps"]
    assert again["metrics"] == entry["metrics"]
    if sig == signal.SIGTERM:
        np.testing.assert_array_equal(resumed_times, times)
    else:  # frames buffered but not flushed when the process was killed are lost
        assert set(resumed_times) <= set(times) and resumed_times[-1] == times[-1]
