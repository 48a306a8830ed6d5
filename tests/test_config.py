"""Scenario files: validation errors as one CLI line (exit 2), overrides, show, reference doc."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from pydantic import ValidationError

from gelbots import config
from gelbots.cli import main
from gelbots.errors import GelbotsInputError
from gelbots.implicit import ImplicitOptions
from gelbots.scenarios import reference, registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
GELBOTS = Path(sys.executable).with_name("gelbots")

CUBE = """
title = "cube"
[materials.gel]
phi0 = 0.1
[[gels]]
name = "cube"
size = [2, 2, 2]
material = "gel"
[protocol]
[[protocol.steps]]
temperatures = { cube = 15 }
duration = 10
"""

BOT = """
[scenario]
kind = "gelbot"
[protocol]
gait = "walking"
cycles = 1
"""


def cli(argv, capsys) -> tuple[int, str, str]:
    """Run ``gelbots <argv>`` through :func:`gelbots.cli.main`; (exit code, stdout, stderr)."""
    old = sys.argv
    sys.argv = ["gelbots", *argv]
    try:
        main()
        code = 0
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    finally:
        sys.argv = old
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_error_line(code: int, out: str, err: str, prefix: str, words) -> None:
    """Bad input: exit 2, nothing on stdout, one stderr line starting with ``prefix`` that
    holds every word, no traceback."""
    assert code == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err and out == ""


def assert_file_refused(command: str, path: Path, tmp_path: Path, capsys, words) -> None:
    """``gelbots validate PATH`` or ``gelbots run PATH`` refuses the file in one error line
    holding every word (:func:`assert_one_error_line`), and ``run`` makes no run directory."""
    argv = [command, str(path)]
    if command == "run":
        argv += ["--out", str(tmp_path / "run"), "--quiet"]
    code, out, err = cli(argv, capsys)
    assert_one_error_line(code, out, err, f"error: {path}", words)
    assert not (tmp_path / "run").exists()


def write(tmp_path: Path, text: str, name: str = "scenario.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# (case, file text, words the line must contain): checked by both validate and run
BAD_INTEGRATOR = [
    (
        "unknown integrator",
        CUBE + "[numerics]\nintegrator = 'rk4'\n",
        ["numerics.integrator", "'explicit', 'implicit' or 'auto'", "'rk4'"],
    ),
    (
        "negative implicit error_tol",
        CUBE + "[numerics.implicit]\nerror_tol = -1\n",
        ["numerics.implicit.error_tol", "greater than 0", "-1"],
    ),
    (
        "unknown implicit key",
        CUBE + "[numerics]\nintegrator = 'implicit'\n[numerics.implicit]\ntol = 1e-3\n",
        ["numerics.implicit", "unknown key 'tol'", "allowed keys: error_tol"],
    ),
]

# (case, file text or None for a missing file, --set overrides, words the line must contain)
BAD = [
    ("syntax", CUBE + "\nsize = [1, 2\n", [], ["TOML syntax error", "line"]),
    (
        "unknown key",
        CUBE.replace("phi0 = 0.1", "phi0 = 0.1\nphi = 2"),
        [],
        ["materials.gel", "'phi'", "allowed keys", "phi0"],
    ),
    (
        "wrong type",
        CUBE.replace("phi0 = 0.1", 'phi0 = "high"'),
        [],
        ["materials.gel.phi0", "valid number"],
    ),
    (
        "negative size",
        CUBE.replace("[2, 2, 2]", "[2, -2, 2]"),
        [],
        ["gels.0.size.1", "greater than or equal to 1"],
    ),
    (
        "phi0 >= 1",
        CUBE.replace("phi0 = 0.1", "phi0 = 1.0"),
        [],
        ["materials.gel.phi0", "less than 1"],
    ),
    ("empty protocol", CUBE.split("[[protocol.steps]]")[0], [], ["protocol", "empty"]),
    (
        "gap below gel",
        CUBE + "[plates]\ngap = 1.5\n",
        [],
        ["gels.0", "plate gap must exceed the gel height"],
    ),
    ("missing file", None, [], ["no such file"]),
    (
        "unknown region",
        CUBE.replace("cube = 15", "cub = 15"),
        [],
        ["protocol.steps.0.temperatures.cub", "unknown region", "'cube'"],
    ),
    (
        "bad enum",
        CUBE + "[numerics]\np_u_mode = 'fast'\n",
        [],
        ["numerics.p_u_mode", "'steady' or 'kinetic'"],
    ),
    (
        "bad kind",
        CUBE.replace('name = "cube"', 'name = "cube"\nkind = "sphere"'),
        [],
        ["gels.0.kind", "'box', 'blocks', 'pattern'", "sphere"],
    ),
    ("bad --set path", CUBE, ["title.sub=1"], ["--set", "title is a value"]),
    ("bad --set syntax", CUBE, ["numerics.dt"], ["--set", "key.path=value"]),
    ("bad --set value", CUBE, ["numerics.dt=[1, 2"], ["numerics.dt", "valid number"]),
    ("bad --set index", CUBE, ["gels.5.size=[1, 1, 1]"], ["--set", "not an index"]),
    (
        "top below bottom",
        CUBE + "[plates]\nbottom = 2\ntop = 1\n",
        [],
        ["plates", "must be > bottom"],
    ),
    (
        "zero cycles",
        BOT.replace("cycles = 1", "cycles = 0"),
        [],
        ["protocol.cycles", "greater than or equal to 1"],
    ),
    (
        "zero repeat",
        CUBE + "[[protocol.cycle]]\ntemperature = 20\nduration = 1\n",
        ["protocol.repeat=0"],
        ["protocol.repeat"],
    ),
    (
        "negative friction",
        CUBE + "[plates]\nfriction = -1\n",
        [],
        ["plates.friction", "greater than or equal to 0"],
    ),
    (
        "unknown material",
        CUBE.replace('material = "gel"', 'material = "steel"'),
        [],
        ["gels.0", "unknown material 'steel'"],
    ),
    (
        "duration and until_rest",
        CUBE.replace("duration = 10", "duration = 10\nuntil_rest = { cap = 5 }"),
        [],
        ["protocol.steps.0", "exactly one of duration or until_rest"],
    ),
    ("cold above hot", BOT + "hot = 10\n", [], ["protocol", "cold = 15.0 must be < hot = 10.0"]),
    (
        "temperature range",
        CUBE.replace("cube = 15", "cube = 150"),
        [],
        ["protocol.steps.0.temperatures.cube", "less than or equal to 100"],
    ),
    (
        "gelbot with gels",
        BOT + CUBE.split("[protocol]")[0].replace('title = "cube"', ""),
        [],
        ["gels: leave [[gels]] out", "gelbot"],
    ),
    (
        "dt_min above dt",
        CUBE + "[numerics]\ndt = 0.1\ndt_min = 0.5\n",
        [],
        ["numerics", "dt_min = 0.5 must be <= dt = 0.1"],
    ),
    *((case, text, [], words) for case, text, words in BAD_INTEGRATOR),
    (
        "implicit option by --set",
        CUBE,
        ["numerics.implicit.linear_tol=1.5"],
        ["numerics.implicit.linear_tol", "less than 1"],
    ),
]


@pytest.mark.parametrize("case, text, overrides, words", BAD, ids=[b[0] for b in BAD])
def test_bad_scenario_is_one_line_exit_2(tmp_path, capsys, case, text, overrides, words):
    path = tmp_path / "missing.toml" if text is None else write(tmp_path, text)
    argv = ["validate", str(path)] + [a for o in overrides for a in ("--set", o)]
    code, out, err = cli(argv, capsys)
    assert_one_error_line(code, out, err, f"error: {path}", words)


@pytest.mark.parametrize("case, text, words", BAD_INTEGRATOR, ids=[b[0] for b in BAD_INTEGRATOR])
def test_bad_integrator_settings_stop_run_with_exit_2(tmp_path, capsys, case, text, words):
    path = write(tmp_path, text)
    code, out, err = cli(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"], capsys)
    assert code == 2, (case, out, err)
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"error: {path}"), err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_bad_file_in_a_subprocess_has_no_traceback(tmp_path):
    path = write(tmp_path, CUBE.replace("phi0 = 0.1", "phi0 = -0.1"))
    result = subprocess.run(
        [str(GELBOTS), "run", str(path), "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "materials.gel.phi0" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_validate_ok_and_show_round_trip(tmp_path, capsys):
    path = write(tmp_path, CUBE)
    code, out, _ = cli(["validate", str(path)], capsys)
    assert code == 0 and out.startswith("ok: 'cube': custom, 1 gel(s), regions cube")
    code, out, _ = cli(["show", str(path), "--set", "numerics.dt=0.25"], capsys)
    assert code == 0
    shown = tomllib.loads(out)
    assert shown["numerics"]["dt"] == 0.25 and shown["numerics"]["dt_max"] == 4.0
    assert registry.validate_data(shown, "shown") == registry.load_scenario(
        path, ["numerics.dt=0.25"]
    )
    code, out, _ = cli(["show", str(path), "--json"], capsys)
    assert json.loads(out)["outputs"]["series_every"] == 10.0


def test_overrides_parse_toml_literals_and_bare_strings(tmp_path):
    path = write(tmp_path, CUBE + "[plates]\ngap = 3\n")
    cfg = registry.load_scenario(
        path,
        ["plates.law=coulomb", "gels.0.size=[3, 2, 2]", "outputs.figures=false", "plates.gap=4"],
    )
    assert cfg.plates.law == "coulomb" and cfg.gels[0].size == [3, 2, 2]
    assert cfg.outputs.figures is False and cfg.plates.top_z() == 4.0
    new_table = registry.load_scenario(path, ["repulsion.cutoff=0.25"])
    assert new_table.repulsion.cutoff == 0.25


def test_gelbot_defaults_are_resolved():
    cfg = registry.validate_data(tomllib.loads(BOT), "bot").resolved()
    assert cfg.plates.gap == "rule" and cfg.region_names() == ["L", "M", "R"]
    shown = registry.config_dict(cfg)
    assert "materials" not in shown and shown["protocol"]["gait"] == "walking"


def test_numerics_table_sets_integrator_and_implicit_options(tmp_path):
    text = CUBE + (
        "[numerics]\nintegrator = 'auto'\ndt_max = 100\n"
        "[numerics.implicit]\nerror_tol = 1e-4\nkrylov_dim = 30\n"
    )
    numerics = registry.load_scenario(write(tmp_path, text)).numerics.to_numerics()
    assert numerics.integrator == "auto" and numerics.dt_max == 100.0
    assert numerics.implicit == ImplicitOptions(error_tol=1e-4, krylov_dim=30)
    default = registry.load_scenario(write(tmp_path, CUBE)).numerics.to_numerics()
    assert default.integrator == "explicit" and default.implicit == ImplicitOptions()


def test_infinite_error_tol_is_read_and_written_back(tmp_path):
    text = CUBE + "[numerics]\nintegrator = 'implicit'\n[numerics.implicit]\nerror_tol = inf\n"
    cfg = registry.load_scenario(write(tmp_path, text))
    assert cfg.numerics.to_numerics().implicit.error_tol == math.inf
    again = tomllib.loads(config.to_toml(registry.config_dict(cfg)))
    assert again["numerics"]["implicit"]["error_tol"] == math.inf
    with pytest.raises(GelbotsInputError, match="numerics.implicit.error_tol"):
        registry.load_scenario(write(tmp_path, text.replace("= inf", "= nan")))


@pytest.mark.slow
def test_implicit_table_is_allowed_with_the_explicit_integrator(tmp_path, capsys):
    path = write(tmp_path, CUBE + "[numerics]\nintegrator = 'explicit'\n[numerics.implicit]\n")
    code, out, err = cli(
        ["validate", str(path), "--set", "numerics.implicit.error_tol=0.1"], capsys
    )
    assert code == 0 and out.startswith("ok: "), err


def test_implicit_table_defaults_equal_the_engine_defaults():
    table, options = config.ImplicitConfig(), ImplicitOptions()
    names = [f.name for f in dataclasses.fields(ImplicitOptions)]
    assert list(config.ImplicitConfig.model_fields) == names
    for name in names:
        assert getattr(table, name) == getattr(options, name), name
        assert type(getattr(table, name)) is type(getattr(options, name)), name


# One value per ImplicitOptions field just outside its allowed range.
IMPLICIT_OUT_OF_RANGE = {
    "error_tol": 0.0,
    "newton_tol": -1e-12,
    "max_iterations": 0,
    "linear_tol": 1.0,
    "forcing_max": 0.0,
    "krylov_dim": 0,
    "max_restarts": 0,
    "max_backtracks": -1,
    "growth_limit": 1.0,
    "shrink_limit": 1.0,
    "failure_shrink": 0.0,
    "preconditioner": "ilu",
}


@pytest.mark.parametrize("name, value", IMPLICIT_OUT_OF_RANGE.items())
def test_implicit_table_rejects_what_the_engine_rejects(name, value):
    assert set(IMPLICIT_OUT_OF_RANGE) == set(config.ImplicitConfig.model_fields)
    with pytest.raises(GelbotsInputError, match=f"numerics.implicit.{name}"):
        ImplicitOptions(**{name: value})
    with pytest.raises(ValidationError, match=name):
        config.ImplicitConfig(**{name: value})


def test_models_are_frozen():
    cfg = registry.validate_data(tomllib.loads(CUBE), "cube")
    with pytest.raises(Exception):  # noqa: B017 - pydantic's frozen-instance error
        cfg.numerics.dt = 1.0


@pytest.mark.parametrize("example", sorted(EXAMPLES.glob("*.toml")), ids=lambda p: p.name)
@pytest.mark.slow
def test_examples_validate(example, capsys):
    if example.name.startswith("sweep"):
        from gelbots.sweep import load_sweep

        assert len(load_sweep(example).points) >= 2
        return
    if example.name.startswith("design"):  # design specs: run by tests/test_design.py
        from gelbots.design import load_design

        assert load_design(example).names
        return
    code, out, err = cli(["validate", str(example)], capsys)
    assert code == 0 and out.startswith("ok: "), err


def test_reference_doc_lists_every_field():
    committed = (ROOT / "docs" / "scenario-reference.md").read_text(encoding="utf-8")
    assert committed == reference.reference_markdown()
    for _, model in reference.reference_sections():
        for field in model.model_fields:
            assert f"| `{field}` |" in committed


def test_load_errors_are_gelbots_input_errors(tmp_path):
    with pytest.raises(GelbotsInputError, match="no such file"):
        registry.load_scenario(tmp_path / "nope.toml")
