"""``gelbots swelling``: figure, CSV, table, and one-line errors with exit code 2."""

import csv

import numpy as np
import pytest
from cli_helpers import invoke_cli
from PIL import Image
from typer import BadParameter

from gelbots.cli._types import temperatures
from gelbots.cli.swelling import CSV_COLUMNS


def run(monkeypatch, capsys, *args):
    return invoke_cli(monkeypatch, capsys, "swelling", *args)


def test_swelling_writes_png_csv_and_table(monkeypatch, capsys, tmp_path):
    out = tmp_path / "sw"
    code, stdout, stderr = run(
        monkeypatch, capsys, "--l", "0,4", "--T", "10:35:2.5", "--out", str(out)
    )
    assert code == 0, stderr
    png, table = out / "fig4_swelling.png", out / "fig4_swelling.csv"
    with Image.open(png) as image:
        image.verify()
    with Image.open(png) as image:
        assert image.format == "PNG" and image.size[0] > 400
    with open(table, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert {r["l"] for r in rows} == {"0", "4"}
    assert {r["stable"] for r in rows} <= {"0", "1"}
    # docs/model.md §6.8 (shared-end-to-end, l = 4): three roots at 30 °C, stable/unstable/stable
    at30 = [r for r in rows if r["l"] == "4" and float(r["T_C"]) == 30.0]
    assert [round(float(r["lam"]), 2) for r in at30] == [1.45, 1.71, 1.87]
    assert [r["stable"] for r in at30] == ["1", "0", "1"]
    assert len({r["branch_id"] for r in rows if r["l"] == "4"}) == 3
    # the table: lam(15 °C) on the cooling path (2.34 for l = 4) and the jump temperatures
    assert "2.3389" in stdout and "1.7133" in stdout
    assert "→" in stdout and "fig4_swelling.png" in stdout
    assert not list(out.glob(".*.tmp"))  # no temporary files left behind


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (("--phi0", "1.5"), "--phi0"),
        (("--l", "0,-1"), "--l"),
        (("--T", "40:5:1"), "--T"),
        (("--T", "5:abc:1"), "--T"),
        (("--c0", "abc"), "--c0"),
        (("--n", "four"), "--n"),
        (("--gamma", "0"), "--gamma"),
        (("--kappa", "-3"), "--kappa"),
        (("--strand-model", "springy"), "--strand-model"),
        (("--l", ""), "--l"),
        (("--n", "inf", "--l", "4"), "--n"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(monkeypatch, capsys, tmp_path, args, name):
    code, stdout, stderr = run(monkeypatch, capsys, "--T", "15,30", "--out", str(tmp_path), *args)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("error:") and name in lines[0]
    assert not (tmp_path / "fig4_swelling.csv").exists()


def test_parse_temperatures():
    np.testing.assert_allclose(temperatures("5:40:0.25")[[0, -1]], [5.0, 40.0])
    assert temperatures("5:40:0.25").size == 141
    np.testing.assert_allclose(temperatures("15, 30"), [15.0, 30.0])
    for bad in ("40:5:1", "5:40:0", "5:40", "1:2:3:4", "nan", "5:inf:1"):
        with pytest.raises(BadParameter, match=repr(bad).replace(":", ".")):
            temperatures(bad)
