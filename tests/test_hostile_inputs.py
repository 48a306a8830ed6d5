"""Malformed input, as a hostile user would try it: every case below, run through the CLI
in-process, exits 2 with exactly one ``error:`` line on stderr, nothing on stdout and no
traceback, before anything is simulated (files, flags, output places, resume directories,
sweeps, sizes too large to allocate)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from cli_helpers import GELBOTS, invoke_cli
from test_config import CUBE

SWEEP = """
base = "cube.toml"
[grid]
"materials.gel.phi0" = [0.1, 0.12]
"""


@pytest.fixture(scope="module")
def places(tmp_path_factory) -> Path:
    """A directory of prepared hostile places: files, broken run directories, sweeps."""
    root = tmp_path_factory.mktemp("hostile")
    (root / "cube.toml").write_text(CUBE, encoding="utf-8")
    (root / "a_file").write_text("not a directory\n", encoding="utf-8")
    (root / "garbage.toml").write_bytes(b"\x00\xff\xfe binary \x00")
    (root / "broken.toml").write_text('title = "x\n[gels\n', encoding="utf-8")
    (root / "empty.toml").write_text("", encoding="utf-8")
    (root / "empty_dir").mkdir()
    (root / "not_a_run").mkdir()
    (root / "not_a_run" / "notes.txt").write_text("mine\n", encoding="utf-8")
    for name, meta in {
        "truncated_run": '{"scenario": "custom", "param',
        "list_run": "[1, 2, 3]",
        "foreign_run": '{"command": "something else"}',
        "bad_parameters_run": '{"scenario": "custom", "parameters": {"gels": 3}}',
    }.items():
        (root / name).mkdir()
        (root / name / "meta.json").write_text(meta, encoding="utf-8")
    (root / "sweep.toml").write_text(SWEEP, encoding="utf-8")
    sweeps = {
        "sweep_no_axes": 'base = "cube.toml"\n',
        "sweep_bad_key": SWEEP.replace("[grid]", "[gird]"),
        "sweep_bad_value": SWEEP.replace("0.12", "1.5"),
        "sweep_no_base_file": SWEEP.replace("cube.toml", "missing.toml"),
        "sweep_empty_axis": SWEEP.replace("[0.1, 0.12]", "[]"),
        "sweep_bad_metric": SWEEP.replace("[grid]", "metric = 3\n[grid]"),
        "sweep_bad_set": SWEEP.replace("[grid]", 'set = ["numerics"]\n[grid]'),
        "sweep_axis_not_a_list": SWEEP.replace("[0.1, 0.12]", "0.1"),
    }
    for name, text in sweeps.items():
        (root / f"{name}.toml").write_text(text, encoding="utf-8")
    return root


def cube_with(text: str, old: str = "", new: str = "") -> str:
    """The cube scenario with ``old`` replaced by ``new`` and ``text`` appended."""
    return CUBE.replace(old, new) + text if old else CUBE + text


#: Scenario files that are not valid: (case id, file text).
BAD_FILES = [
    ("phi0 typo", cube_with("", "phi0 = 0.1", "phi = 0.1")),
    ("table typo", cube_with("[numerix]\ndt = 0.1\n")),
    ("numerics key typo", cube_with("[numerics]\ndtt = 0.1\n")),
    ("size as text", cube_with("", "size = [2, 2, 2]", 'size = "2x2x2"')),
    ("size negative", cube_with("", "size = [2, 2, 2]", "size = [2, -2, 2]")),
    ("size zero", cube_with("", "size = [2, 2, 2]", "size = [0, 2, 2]")),
    ("size two numbers", cube_with("", "size = [2, 2, 2]", "size = [2, 2]")),
    ("size float", cube_with("", "size = [2, 2, 2]", "size = [2.5, 2, 2]")),
    ("phi0 above 1", cube_with("", "phi0 = 0.1", "phi0 = 1.5")),
    ("phi0 nan", cube_with("", "phi0 = 0.1", "phi0 = nan")),
    ("phi0 inf", cube_with("", "phi0 = 0.1", "phi0 = inf")),
    ("unknown material", cube_with("", 'material = "gel"', 'material = "gell"')),
    ("unknown region", cube_with("", "{ cube = 15 }", "{ cub = 15 }")),
    ("negative duration", cube_with("", "duration = 10", "duration = -1")),
    ("no steps", CUBE.split("[[protocol.steps]]")[0]),
    ("dt zero", cube_with("[numerics]\ndt = 0\n")),
    ("dt_min above dt", cube_with("[numerics]\ndt = 0.1\ndt_min = 1\n")),
    ("unknown integrator", cube_with('[numerics]\nintegrator = "rk4"\n')),
    ("mobility negative", cube_with("[numerics]\nmobility = -1\n")),
    ("unknown scenario kind", cube_with('[scenario]\nkind = "teleport"\n')),
    ("temperature as text", cube_with("", "{ cube = 15 }", '{ cube = "cold" }')),
    ("size of 10000 cubed", cube_with("", "size = [2, 2, 2]", "size = [10000, 10000, 10000]")),
    ("size beyond int64", cube_with("", "size = [2, 2, 2]", "size = [2, 2, 99999999999999999999]")),
    ("size beyond memory", cube_with("", "size = [2, 2, 2]", "size = [400, 400, 400]")),
    (
        "pattern of huge sections",
        'title = "p"\n[scenario]\nkind = "pattern"\n[materials.a]\nphi0 = 0.1\n'
        '[[gels]]\nkind = "pattern"\nname = "bar"\nsections = 2000\n'
        "section_size = [2000, 20, 20]\n"
        'loop_material = "a"\nplain_material = "a"\n'
        "[protocol]\n[[protocol.steps]]\ntemperature = 15\nduration = 1\n",
    ),
    (
        "gelbot of 20x10000x10000",
        '[scenario]\nkind = "gelbot"\nend_size = [20, 10000, 10000]\nmiddle_size = [12, 4, 4]\n',
    ),
    (
        "duplicate gel names",
        cube_with('[[gels]]\nname = "cube"\nsize = [1, 1, 1]\nmaterial = "gel"\n'),
    ),
]

#: (case id, argv) with ``{p}`` standing for the prepared places directory.
BAD_ARGV = [
    # parse errors of the command line
    ("unknown command", ["swel-cube"]),
    ("unknown option run", ["run", "{p}/cube.toml", "--outt", "{p}/x"]),
    ("unknown option swell-cube", ["swell-cube", "--sizee", "3"]),
    ("unknown option walk", ["walk", "--cycle", "2"]),
    ("unknown option sweep", ["sweep", "{p}/sweep.toml", "--worker", "1"]),
    ("unknown option pattern", ["pattern", "--section", "2"]),
    ("unknown option chains", ["chains", "--gama", "1"]),
    ("unknown option swelling", ["swelling", "--phi", "0.1"]),
    ("size not an integer", ["swell-cube", "--size", "abc"]),
    ("size a float", ["swell-cube", "--size", "2.5"]),
    ("option without value", ["swell-cube", "--size"]),
    ("T0 not a number", ["swell-cube", "--T0", "warm"]),
    ("sections not an integer", ["pattern", "--sections", "two"]),
    ("workers not an integer", ["sweep", "{p}/sweep.toml", "--workers", "many"]),
    ("extra argument", ["swell-cube", "extra"]),
    ("validate without file", ["validate"]),
    ("show without file", ["show"]),
    ("run two files", ["run", "{p}/cube.toml", "{p}/cube.toml"]),
    ("walk cycles text", ["walk", "--cycles", "four"]),
    ("walk end size", ["walk", "--end-size", "4x4"]),
    ("walk blocks", ["walk", "--loop-blocks", "Q"]),
    ("walk animation", ["walk", "--animation", "avi"]),
    ("walk runs", ["walk", "--runs", "all"]),
    ("walk friction law", ["walk", "--friction-law", "glue"]),
    ("walk gap negative", ["walk", "--plate-gap", "-1"]),
    ("swell-cube of 10000 cubed", ["swell-cube", "--size", "10000"]),
    ("swell-cube beyond int64", ["swell-cube", "--size", "99999999999999999999"]),
    ("swell-cube beyond memory", ["swell-cube", "--size", "400"]),
    ("pattern of huge sections", ["pattern", "--sections", "2000", "--section-size", "2000"]),
    ("walk bot of 20x10000x10000", ["walk", "--end-size", "20x10000x10000"]),
    ("walk resume and overwrite", ["walk", "--resume", "--overwrite", "--out", "{p}/x"]),
    # scenario files that cannot be read
    ("missing file", ["run", "{p}/nope.toml", "--out", "{p}/out_missing"]),
    ("directory as file", ["validate", "{p}/empty_dir"]),
    ("binary file", ["validate", "{p}/garbage.toml"]),
    ("broken toml", ["validate", "{p}/broken.toml"]),
    ("empty file", ["validate", "{p}/empty.toml"]),
    ("set without equals", ["validate", "{p}/cube.toml", "--set", "numerics.dt"]),
    ("set unknown key", ["validate", "{p}/cube.toml", "--set", "numerics.dtt=0.1"]),
    ("set bad value", ["validate", "{p}/cube.toml", "--set", "numerics.dt=-1"]),
    ("set unknown table", ["show", "{p}/cube.toml", "--set", "nmerics.dt=0.1"]),
    # output places
    ("out under a file", ["run", "{p}/cube.toml", "--out", "{p}/a_file/run", "--quiet"]),
    ("out is a file", ["run", "{p}/cube.toml", "--out", "{p}/a_file", "--quiet"]),
    ("out under /proc", ["run", "{p}/cube.toml", "--out", "/proc/gelbots/run", "--quiet"]),
    ("out not empty", ["run", "{p}/cube.toml", "--out", "{p}/not_a_run", "--quiet"]),
    (
        "overwrite a foreign directory",
        ["run", "{p}/cube.toml", "--out", "{p}/not_a_run", "--overwrite", "--quiet"],
    ),
    ("swell-cube out under a file", ["swell-cube", "--out", "{p}/a_file/x", "--quiet"]),
    ("walk out under a file", ["walk", "--out", "{p}/a_file/x", "--quiet"]),
    ("walk out under /proc", ["walk", "--out", "/proc/gelbots/walk", "--quiet"]),
    ("chains out under a file", ["chains", "--points", "3", "--out", "{p}/a_file/c"]),
    ("swelling out under a file", ["swelling", "--out", "{p}/a_file/s"]),
    ("examples copy under a file", ["examples", "--copy", "{p}/a_file/e"]),
    ("sweep out is a file", ["sweep", "{p}/sweep.toml", "--out", "{p}/a_file"]),
    ("sweep out under a file", ["sweep", "{p}/sweep.toml", "--out", "{p}/a_file/s"]),
    # resume directories
    ("resume missing", ["run", "--resume", "{p}/nowhere"]),
    ("resume empty", ["run", "--resume", "{p}/empty_dir"]),
    ("resume truncated meta", ["run", "--resume", "{p}/truncated_run"]),
    ("resume meta a list", ["run", "--resume", "{p}/list_run"]),
    ("resume foreign meta", ["run", "--resume", "{p}/foreign_run"]),
    ("resume bad parameters", ["run", "--resume", "{p}/bad_parameters_run"]),
    ("resume a file", ["run", "--resume", "{p}/a_file"]),
    ("resume with a file", ["run", "{p}/cube.toml", "--resume", "{p}/truncated_run"]),
    ("walk resume truncated", ["walk", "--resume", "--out", "{p}/truncated_run"]),
    ("walk resume foreign", ["walk", "--resume", "--out", "{p}/foreign_run"]),
    ("swell-cube resume truncated", ["swell-cube", "--resume", "--out", "{p}/truncated_run"]),
    ("pattern resume empty", ["pattern", "--resume", "--out", "{p}/empty_dir"]),
    # sweeps
    ("sweep missing file", ["sweep", "{p}/nope.toml"]),
    ("sweep workers zero", ["sweep", "{p}/sweep.toml", "--workers", "0", "--out", "{p}/s0"]),
    ("sweep batch zero", ["sweep", "{p}/sweep.toml", "--batch-size", "0", "--out", "{p}/s1"]),
    *(
        (name, ["sweep", f"{{p}}/{name}.toml", "--out", f"{{p}}/{name}_out"])
        for name in (
            "sweep_no_axes",
            "sweep_bad_key",
            "sweep_bad_value",
            "sweep_no_base_file",
            "sweep_empty_axis",
            "sweep_bad_metric",
            "sweep_bad_set",
            "sweep_axis_not_a_list",
        )
    ),
]


def assert_one_error_line(code: int, out: str, err: str) -> str:
    """Exit 2, nothing on stdout, exactly one stderr line ``error: ...``; returns the line."""
    lines = err.strip().splitlines()
    assert code == 2, (code, out, err)
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err and out == "", (out, err)
    return lines[0]


@pytest.mark.parametrize("case, argv", BAD_ARGV, ids=[case for case, _ in BAD_ARGV])
def test_bad_command_line_is_one_error_line(places, monkeypatch, capsys, case, argv):
    argv = [a.replace("{p}", str(places)) for a in argv]
    assert_one_error_line(*invoke_cli(monkeypatch, capsys, *argv))


@pytest.mark.parametrize("case, text", BAD_FILES, ids=[case for case, _ in BAD_FILES])
def test_bad_scenario_file_is_one_error_line(tmp_path, monkeypatch, capsys, case, text):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    for command in (["validate"], ["run", "--quiet", "--out", str(tmp_path / "run")]):
        line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, *command, str(path)))
        assert str(path) in line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "argv, suggestion",
    [
        (["swell-cube", "--sizee", "3"], "did you mean --size?"),
        (["walk", "--cycle", "2"], "did you mean --cycles?"),
        (["run", "--helpp"], "did you mean --help?"),
        (["swel-cube"], "swell-cube"),
    ],
)
def test_typos_of_options_get_a_suggestion(monkeypatch, capsys, argv, suggestion):
    assert suggestion in assert_one_error_line(*invoke_cli(monkeypatch, capsys, *argv))


@pytest.mark.parametrize(
    "old, new, suggestion",
    [
        ("phi0 = 0.1", "phi = 0.1", "unknown key 'phi' (did you mean phi0?)"),
        ("[[protocol.steps]]", "[[protocol.step]]", "'step' (did you mean steps?)"),
        ("[materials.gel]", "[material.gel]", "'material' (did you mean materials?)"),
    ],
)
def test_typos_of_scenario_keys_get_a_suggestion(
    tmp_path, monkeypatch, capsys, old, new, suggestion
):
    path = tmp_path / "typo.toml"
    path.write_text(CUBE.replace(old, new), encoding="utf-8")
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, "validate", str(path)))
    assert suggestion in line


def test_unreadable_resume_names_the_file(places, monkeypatch, capsys):
    argv = ["run", "--resume", str(places / "truncated_run")]
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, *argv))
    assert "meta.json" in line


def test_output_place_is_checked_before_the_run(places, monkeypatch, capsys):
    argv = ["run", str(places / "cube.toml"), "--out", str(places / "a_file" / "run")]
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, *argv, "--quiet"))
    assert "a_file" in line and "not a directory" in line


def test_hostile_input_in_a_subprocess_has_no_traceback(places):
    result = subprocess.run(
        [str(GELBOTS), "swell-cube", "--size", "abc"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert_one_error_line(result.returncode, result.stdout, result.stderr)
    assert "--size" in result.stderr


OVERLAPPING_BLOCKS = """
[materials.gel]
phi0 = 0.1
[[gels]]
kind = "blocks"
name = "g"
[[gels.blocks]]
name = "a"
size = [2, 2, 2]
material = "gel"
[[gels.blocks]]
name = "b"
size = [2, 2, 2]
offset = [1, 0, 0]
material = "gel"
[protocol]
[[protocol.steps]]
temperatures = { a = 15, b = 15 }
duration = 1
"""

BOT_TOO_TALL = """
[scenario]
kind = "gelbot"
end_size = [2, 2, 4]
middle_size = [2, 2, 2]
[plates]
gap = 1.0
[protocol]
gait = "walking"
cycles = 1
"""


@pytest.mark.parametrize(
    "text, words",
    [(OVERLAPPING_BLOCKS, ["overlap"]), (BOT_TOO_TALL, ["initial configuration is invalid"])],
    ids=["overlapping blocks", "bot taller than its plate gap"],
)
def test_validate_refuses_what_run_refuses(tmp_path, monkeypatch, capsys, text, words):
    path = tmp_path / "scenario.toml"
    path.write_text(text, encoding="utf-8")
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, "validate", str(path)))
    assert str(path) in line and all(word in line for word in words), line
    argv = ["run", str(path), "--quiet", "--out", str(tmp_path / "run")]
    code, _, err = invoke_cli(monkeypatch, capsys, *argv)
    assert code != 0 and all(word in err for word in words), err


def test_a_size_beyond_memory_names_the_estimate_and_the_available_memory(monkeypatch, capsys):
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, "swell-cube", "--size", "400"))
    assert "64000000 elements need about" in line and "available" in line


def test_the_implicit_solver_counts_in_the_estimate(tmp_path, monkeypatch, capsys):
    from gelbots import memory

    explicit = memory.estimate_bytes([(40, 40, 40)])
    monkeypatch.setattr(memory, "available_bytes", lambda: explicit)
    path = tmp_path / "cube.toml"
    path.write_text(cube_with("", "size = [2, 2, 2]", "size = [40, 40, 40]"), encoding="utf-8")
    code, _, err = invoke_cli(monkeypatch, capsys, "show", str(path))
    assert code == 0, err
    argv = ["show", str(path), "--set", 'numerics.integrator="implicit"']
    line = assert_one_error_line(*invoke_cli(monkeypatch, capsys, *argv))
    assert "with the implicit solver" in line


def test_a_run_that_could_only_crawl_fails_with_the_cause(tmp_path, monkeypatch, capsys):
    path = tmp_path / "stiff.toml"
    path.write_text(cube_with("[numerics]\nmobility = 1e12\n"), encoding="utf-8")
    argv = ["run", str(path), "--quiet", "--out", str(tmp_path / "run")]
    code, out, err = invoke_cli(monkeypatch, capsys, *argv)
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert lines[0].startswith("simulation failed: time step fell below dt_min = 1e-06 at t = 0")
    assert "stability estimate dt_stable" in lines[0] and "numerics.mobility" in lines[0]


def test_walk_with_a_bot_taller_than_its_plate_gap_fails_in_one_line(tmp_path, monkeypatch, capsys):
    argv = ["walk", "--plate-gap", "1", "--end-size", "2x2x4", "--middle-size", "2x2x2"]
    argv += ["--cycles", "1", "--runs", "noloops", "--quiet", "--no-compile-cache"]
    code, out, err = invoke_cli(monkeypatch, capsys, *argv, "--out", str(tmp_path / "walk"))
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert lines[0].startswith("simulation failed: the initial configuration is invalid")
    assert "Traceback" not in err and not (tmp_path / "walk" / "summary.json").exists()


def test_walk_writes_its_summary_after_the_figures(tmp_path, monkeypatch, capsys):
    from gelbots.cli import walk

    def no_run(name, *args):
        return None, {"stride_mean": 1.0}

    def broken_figures(*args):
        raise RuntimeError("killed while writing the figures")

    monkeypatch.setattr(walk, "_run_one", no_run)
    monkeypatch.setattr(walk, "_write_figures", broken_figures)
    argv = ["walk", "--cycles", "1", "--quiet", "--no-compile-cache", "--out", str(tmp_path / "w")]
    with pytest.raises(RuntimeError, match="killed while writing"):
        invoke_cli(monkeypatch, capsys, *argv)
    assert (tmp_path / "w" / "meta.json").is_file()
    assert not (tmp_path / "w" / "summary.json").exists()
