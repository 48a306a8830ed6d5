"""``gelbots walk``: run directory with summary, figures, animation, series; one-line errors."""

import json

import h5py
import numpy as np
import pytest
from cli_helpers import invoke_cli
from PIL import Image

from gelbots.cli.walk import parse_blocks, parse_size
from gelbots.errors import GelbotsInputError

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
        assert {"steps", "stride_per_cycle", "cycle_time_tau0"} <= set(entry["metrics"])
        assert entry["bot"]["plate_gap"] > 0
    loops, plain = summary["runs"]["loops"], summary["runs"]["noloops"]
    assert summary["ratio_loops_to_noloops"] == pytest.approx(
        loops["stride_mean"] / plain["stride_mean"]
    )
    assert loops["bot"]["design"]["loop_blocks"] == ["M"]
    assert plain["bot"]["design"]["loop_blocks"] == []
    for name in ("noloops", "loops"):
        assert (out / f"{name}.xdmf").is_file()
        with h5py.File(out / f"{name}.h5", "r") as h5:
            times = h5["time"][:]
            assert times.size > 8 and np.all(np.diff(times) > 0)
            last = h5[f"frames/{times.size - 1:06d}"]
            assert {"phi", "p_U", "T", "region"} <= set(last["cell"])
            assert last["geometry"].shape == (h5["topology/node_gel_id"].shape[0], 3)
            p_u = last["cell/p_U"][:]
            assert (p_u.max() > 0) == (name == "loops")
    meta = json.loads((out / "meta.json").read_text())
    assert meta["command"] == "gelbots walk"
    assert "stride" in stdout and "wall" in stdout
    # a second run into the same directory is refused without --overwrite
    code, _, stderr = run(monkeypatch, capsys, *TINY, "--out", str(out))
    assert code == 2 and "--overwrite" in stderr and len(stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--cycles", "0"], "--cycles"),
        (["--cycles", "two"], "--cycles"),
        (["--end-size", "4x4"], "--end-size"),
        (["--middle-size", "12x8x4"], "middle_size"),
        (["--loop-blocks", "Q"], "--loop-blocks"),
        (["--friction", "-1"], "--friction"),
        (["--friction-law", "glue"], "--friction-law"),
        (["--runs", "all"], "--runs"),
        (["--cold", "40"], "cold"),
        (["--plate-gap", "0"], "--plate-gap"),
        (["--loop-length", "0"], "--loop-length"),
        (["--animation", "avi"], "--animation"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(monkeypatch, capsys, tmp_path, args, fragment):
    out = ["--out", str(tmp_path / "x"), "--no-compile-cache"]
    code, _, stderr = run(monkeypatch, capsys, *args, *out)
    assert code == 2
    assert fragment in stderr and len(stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_parsers():
    assert parse_size("--end-size", "4x4x8") == (4, 4, 8)
    assert parse_blocks("--loop-blocks", "l, m,R") == ("L", "M", "R")
    with pytest.raises(GelbotsInputError, match="twice"):
        parse_blocks("--loop-blocks", "M,M")
