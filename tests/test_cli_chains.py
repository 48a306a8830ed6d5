"""Tests of the ``gelbots chains`` command (report Fig. 3)."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

import gelbots.cli.commands  # noqa: F401  (registers the commands)
from gelbots.cli import app
from gelbots.cli.chains import parse_gammas
from gelbots.errors import GelbotsInputError
from gelbots.physics.chains import unfolded_fraction_steady

GELBOTS = Path(sys.executable).with_name("gelbots")


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """One run with the defaults (n = l = 4, kappa = 1e4, gamma = 0.25,0.5,1,2)."""
    out = tmp_path_factory.mktemp("chains") / "out"
    result = CliRunner().invoke(app, ["chains", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output


def test_writes_valid_png(default_run):
    out, _ = default_run
    png = out / "fig3_unfolding.png"
    assert png.is_file()
    with Image.open(png) as image:
        image.verify()
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] > 300 and image.size[1] > 200
    assert not list(out.glob(".*.tmp"))  # no temporaries left behind


def test_csv_layout_and_values(default_run):
    out, _ = default_run
    with open(out / "fig3_unfolding.csv", newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    assert header == [
        "lambda_bar",
        "x_n",
        "pU_gamma=0.25",
        "pU_gamma=0.5",
        "pU_gamma=1",
        "pU_gamma=2",
    ]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (400, 6)
    lam, x_n, p = data[:, 0], data[:, 1], data[:, 2:]
    assert lam[0] == 1.0 and 2.0 * (1 - 1e-5) < lam[-1] < 2.0
    assert np.all(np.diff(lam) > 0)
    np.testing.assert_allclose(x_n, lam / 2.0, rtol=1e-11)
    # first row = lambda_bar 1: docs/model.md §6.7 table, first column, to the quoted digits
    for value, entry in zip(p[0], ["0.0022", "0.0035", "0.0086", "0.050"], strict=True):
        assert abs(value - float(entry)) <= 0.5 * 10.0 ** -len(entry.split(".")[1])
    # each curve rises to ~1 at full extension; larger gamma0/b unfolds earlier (report Fig. 3)
    assert np.all(np.diff(p, axis=0) >= -1e-12)
    assert np.all(p[-1] > 0.999)
    unsaturated = p[:, -1] < 0.999
    assert unsaturated.sum() > 100
    assert np.all(np.diff(p[unsaturated], axis=1) > 0)


def test_half_unfolding_table(default_run):
    _, output = default_run
    assert "fig3_unfolding.png" in output and "fig3_unfolding.csv" in output
    # docs/model.md §6.7 brackets the p_U = 1/2 point of each gamma0/b between two table columns
    brackets = {"0.25": (1.8, 1.9), "0.5": (1.6, 1.8), "1": (1.6, 1.8), "2": (1.2, 1.4)}
    for gamma, (low, high) in brackets.items():
        line = next(row for row in output.splitlines() if row.split("│")[1:2] == [f" {gamma:>8} "])
        half = float(line.split("│")[2])
        assert low < half < high
        p = unfolded_fraction_steady(half, 4, 4, float(gamma), 1e4)
        assert abs(p - 0.5) < 1e-3  # the table is printed to 4 decimals


def test_exact_models_and_options(tmp_path):
    out = tmp_path / "exact"
    args = ["chains", "--density", "exact", "--closure", "exact", "--n", "5", "--l", "3"]
    args += ["--gamma", "0.5", "--kappa", "1e3", "--points", "7", "--out", str(out)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    data = np.loadtxt(out / "fig3_unfolding.csv", delimiter=",", skiprows=1)
    assert data.shape == (7, 3)
    want = unfolded_fraction_steady(data[:, 0], 5, 3, 0.5, 1e3, "exact", "exact")
    np.testing.assert_allclose(data[:, 2], want, rtol=1e-10)
    np.testing.assert_allclose(data[-1, 0], math.sqrt(5) * (1 - 1e-6), rtol=1e-11)


@pytest.mark.parametrize(
    "args,name",
    [
        (["--n", "0"], "--n"),
        (["--n", "-3"], "--n"),
        (["--l", "-1"], "--l"),
        (["--gamma", ""], "--gamma"),
        (["--gamma", "0.5,abc"], "--gamma"),
        (["--gamma", "0.5,,1"], "--gamma"),
        (["--gamma", "0,1"], "--gamma"),
        (["--gamma", "-1"], "--gamma"),
        (["--gamma", "nan"], "--gamma"),
        (["--gamma", "1,1"], "--gamma"),
        (["--kappa", "0"], "--kappa"),
        (["--kappa", "-5"], "--kappa"),
        # the physics library's own checks name its arguments
        (["--density", "exact", "--n", "4.5"], "n"),
        (["--closure", "exact", "--l", "2"], "l"),
    ],
)
def test_bad_arguments_name_the_parameter(tmp_path, args, name):
    result = CliRunner().invoke(app, ["chains", *args, "--out", str(tmp_path / "o")])
    assert isinstance(result.exception, GelbotsInputError), result.output
    assert str(result.exception).startswith(f"{name} = ")
    assert not (tmp_path / "o" / "fig3_unfolding.csv").exists()


@pytest.mark.parametrize(
    "args,option",
    [
        (["--density", "gauss"], "--density"),
        (["--closure", "saddle"], "--closure"),
        (["--points", "1"], "--points"),
    ],
)
def test_bad_choices_and_ranges_are_parse_errors(tmp_path, args, option):
    result = CliRunner().invoke(app, ["chains", *args, "--out", str(tmp_path / "o")])
    assert result.exit_code == 2 and option in result.output
    assert not (tmp_path / "o").exists()


def test_parse_gammas():
    assert parse_gammas("0.25, 0.5,1,2") == [0.25, 0.5, 1.0, 2.0]
    assert parse_gammas("3e-1") == [0.3]
    with pytest.raises(GelbotsInputError, match="gamma"):
        parse_gammas("inf")


def test_console_script_bad_input_exits_2(tmp_path):
    proc = subprocess.run(
        [str(GELBOTS), "chains", "--l", "-1", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --l = ")
    assert "Traceback" not in proc.stderr + proc.stdout
