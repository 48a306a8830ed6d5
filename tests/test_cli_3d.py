"""``gelbots swell-cube`` and ``gelbots pattern`` end to end; bad input; SIGTERM -> resume."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from cli_helpers import invoke_cli
from PIL import Image

from gelbots.cli import main
from gelbots.io import (
    is_valid_checkpoint,
    latest_checkpoint,
    load_checkpoint,
    read_frame,
    read_times,
)

SUMMARY_KEYS = {"lam_equilibrium", "lam_volume", "lam_edge", "relative_difference_volume"}


def run(monkeypatch, capsys, *args):
    return invoke_cli(monkeypatch, capsys, *args)


def check_png(path):
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        assert image.format == "PNG" and image.size[0] > 300


def final_positions(run_dir):
    arrays, meta = load_checkpoint(latest_checkpoint(run_dir / "checkpoints"))
    assert meta["reason"] == "complete"
    return arrays["positions"]["gel0"], arrays["steps"]


@pytest.fixture(scope="module")
def cube_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "cube"
    main(["swell-cube", "--size", "2", "--out", str(out), "--quiet"])  # returns on success
    return out


@pytest.mark.slow
def test_swell_cube_writes_the_documented_files(cube_run, capsys):
    out = cube_run
    for name in ("meta.json", "series.h5", "series.xdmf", "stretch.png", "summary.json"):
        assert (out / name).is_file(), name
    check_png(out / "stretch.png")
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary) and summary["at_rest"]
    assert abs(summary["relative_difference_edge"]) < 1e-4
    frame = read_frame(out / "series.h5", -1)
    assert frame.gels[0].positions.shape == (3, 3, 3, 3)
    assert {"phi", "p_u", "temperature", "volume"} <= set(frame.gels[0].element_fields)
    assert is_valid_checkpoint(latest_checkpoint(out / "checkpoints"))
    meta = json.loads((out / "meta.json").read_text())
    assert meta["scenario"] == "swell-cube" and meta["parameters"]["size"] == 2
    assert not list(out.rglob("*.tmp"))


@pytest.mark.slow
def test_swell_cube_refuses_to_reuse_a_directory(cube_run, monkeypatch, capsys):
    code, _, err = run(monkeypatch, capsys, "swell-cube", "--size", "2", "--out", str(cube_run))
    assert code == 2 and "--overwrite" in err


@pytest.mark.slow
def test_pattern_writes_the_documented_files(tmp_path, monkeypatch, capsys):
    out = tmp_path / "pattern"
    code, stdout, err = run(
        monkeypatch,
        capsys,
        "pattern",
        "--sections",
        "4",
        "--section-size",
        "2",
        "--out",
        str(out),
        "--quiet",
    )
    assert code == 0, err
    for name in ("pattern_3d.png", "sections.png"):
        check_png(out / name)
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["sections"]) == 4
    assert summary["length_ratio_final"] > 1.05
    assert {"length_change_loops", "length_change_plain", "volume_change_loops"} <= set(summary)
    times, _ = read_times(out / "series.h5")
    assert times[0] == 0.0 and times[-1] == summary["t_final"]
    assert "length ratio loops/no loops" in stdout


@pytest.mark.parametrize(
    "args",
    [
        ("swell-cube", "--size", "0"),
        ("swell-cube", "--phi0", "1.5"),
        ("swell-cube", "--T0", "150"),
        ("swell-cube", "--T1", "-20"),
        ("pattern", "--sections", "0"),
        ("pattern", "--section-size", "2,0"),
        ("pattern", "--T1", "120"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args, tmp_path, monkeypatch, capsys):
    code, stdout, err = run(monkeypatch, capsys, *args, "--out", str(tmp_path / "x"), "--quiet")
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1
    assert args[1] in err  # the option, in the command line's words
    assert not (tmp_path / "x").exists()


KILLER = """
import os, signal, sys
from gelbots import integrators
from gelbots.cli import main

original, calls = integrators.run_chunk, []

def run_chunk(*args, **kwargs):
    calls.append(1)
    if len(calls) == 6:  # of 13 compiled chunks in the whole run
        os.kill(os.getpid(), signal.SIGTERM)  # a real signal, mid-run
    return original(*args, **kwargs)

integrators.run_chunk = run_chunk
sys.argv = ["gelbots", "swell-cube", "--size", "2", "--out", sys.argv[1], "--quiet"]
main()
"""


@pytest.mark.slow
def test_sigterm_checkpoints_and_resume_equals_uninterrupted(
    cube_run, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "killed"
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(KILLER), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 143, done.stderr
    assert "interrupted by SIGTERM" in done.stderr and done.stderr.count("\n") == 1
    checkpoint = latest_checkpoint(out / "checkpoints")
    arrays, meta = load_checkpoint(checkpoint)
    assert meta["reason"] == "interrupted" and meta["progress"]["phase"] == 1
    times, _ = read_times(out / "series.h5")
    assert times[-1] == meta["t"] > 0.0
    code, stdout, err = run(
        monkeypatch, capsys, "swell-cube", "--out", str(out), "--resume", "--quiet"
    )
    assert code == 0, err
    resumed, steps = final_positions(out)
    expected, expected_steps = final_positions(cube_run)
    assert steps == expected_steps
    assert resumed.tobytes() == expected.tobytes()  # bit for bit
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from"].endswith(checkpoint.name)
    assert np.all(np.diff(read_times(out / "series.h5")[0]) > 0)
