"""``gelbots swelling --light``: swelling curves of an SP photo-gel under steady light, every
branch, the transition shifted by chi_SP Z_ss / |dchi0/dT| (docs/light.md)."""

import csv

import numpy as np
import pytest
from cli_helpers import invoke_cli

from gelbots.cli.swelling import LIGHT_CSV_COLUMNS, chi0_slope
from gelbots.equilibrium import free_swelling_roots
from gelbots.physics.light import PhotoParameters
from gelbots.physics.material import GelMaterial

GEL = ("--n", "4", "--phi0", "0.1", "--c0", "1e-3")


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _half_point(rows, intensity):
    """Temperature where lam crosses halfway between its ends (one stable root per T here)."""
    curve = sorted((float(r["T_C"]), float(r["lam"])) for r in rows if r["I"] == intensity)
    t, lam = np.array(curve).T
    half = 0.5 * (lam.max() + lam.min())
    k = np.nonzero(lam < half)[0][0]
    return float(np.interp(half, [lam[k], lam[k - 1]], [t[k], t[k - 1]]))


def test_light_shifts_the_transition_by_the_chi_shift(monkeypatch, capsys, tmp_path):
    out = tmp_path / "sw"
    code, stdout, stderr = invoke_cli(
        monkeypatch,
        capsys,
        "swelling",
        *GEL,
        "--l",
        "0",
        "--light",
        "0,0.25",
        "--T",
        "5:45:0.25",
        "--out",
        str(out),
    )
    assert code == 0, stderr
    rows = _rows(out / "fig4_swelling.csv")
    assert tuple(rows[0].keys()) == LIGHT_CSV_COLUMNS
    assert {r["I"] for r in rows} == {"0", "0.25"}
    # each root is the 0-D root with chi0 + chi_SP Z_ss (independent call of the root finder)
    shift = PhotoParameters().steady_chi_shift(0.25)
    at20 = [float(r["lam"]) for r in rows if r["I"] == "0.25" and float(r["T_C"]) == 20.0]
    roots = [r.lam for r in free_swelling_roots(GelMaterial(), 20.0, chi_shift=shift)]
    np.testing.assert_allclose(at20, roots, rtol=1e-9)  # the CSV holds 10 digits
    # the transition moves down by about chi_SP Z_ss / |dchi0/dT| (within 1 K)
    dark, lit = _half_point(rows, "0"), _half_point(rows, "0.25")
    assert dark - lit == pytest.approx(shift / chi0_slope(lit), abs=1.0)
    assert dark - lit > 10.0
    assert "transition" in stdout


def test_light_with_loops_reports_every_branch(monkeypatch, capsys, tmp_path):
    out = tmp_path / "sw"
    code, _, stderr = invoke_cli(
        monkeypatch,
        capsys,
        "swelling",
        "--l",
        "4",
        "--light",
        "0,0.02",
        "--T",
        "5:35:1",
        "--out",
        str(out),
    )
    assert code == 0, stderr
    rows = _rows(out / "fig4_swelling.csv")
    for intensity in ("0", "0.02"):
        unstable = [r for r in rows if r["I"] == intensity and r["stable"] == "0"]
        assert unstable, intensity  # the loop gel keeps its three-root window under weak light
    window = [float(r["T_C"]) for r in rows if r["stable"] == "0" and r["I"] == "0.02"]
    dark_window = [float(r["T_C"]) for r in rows if r["stable"] == "0" and r["I"] == "0"]
    assert np.mean(window) < np.mean(dark_window)  # moved to lower temperatures


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (("--light", "-1"), "--light"),
        (("--light", "1", "--k-dark", "0"), "--k-dark"),
        (("--light", "1", "--k-light", "-2"), "--k-light"),
    ],
)
def test_bad_light_arguments_exit_2_with_one_line(monkeypatch, capsys, tmp_path, args, name):
    code, stdout, stderr = invoke_cli(
        monkeypatch, capsys, "swelling", "--T", "15,30", "--out", str(tmp_path), *args
    )
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and name in lines[0], stderr
    assert not (tmp_path / "fig4_swelling.csv").exists()
