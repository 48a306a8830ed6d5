"""The command line's front door: ``--help`` without JAX, ``--version``, ``python -m gelbots``,
the packaged examples, and the sweep's install and scheduler checks."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import tomllib
from fnmatch import fnmatch
from pathlib import Path

from cli_helpers import invoke_cli

import gelbots
from gelbots.cli.examples import headline, packaged_examples, photomasks

ROOT = Path(__file__).resolve().parents[1]
PACKAGED = ROOT / "src" / "gelbots" / "examples"

# Runs `gelbots --help` and `gelbots CMD --help` for every command in one fresh interpreter and
# prints, as JSON, the exit codes and whether JAX (or the engine) got imported.
HELP_SCRIPT = """
import json, sys
from gelbots.cli import app, commands, main
names = [c.name or c.callback.__name__.replace("_", "-") for c in app.registered_commands]
codes = {}
for argv in [["--help"], *[[name, "--help"] for name in names]]:
    try:
        main(argv)
        codes[" ".join(argv)] = 0
    except SystemExit as stop:
        codes[" ".join(argv)] = stop.code
print(json.dumps({"codes": codes, "loaded": sorted(m for m in sys.modules
      if m.split(".")[0] == "jax" or m in ("gelbots.engine", "gelbots.scenarios.registry"))}))
"""


def test_help_of_every_command_imports_no_jax():
    done = subprocess.run(
        [sys.executable, "-c", HELP_SCRIPT], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert len(report["codes"]) >= 12, report  # --help and every command
    assert set(report["codes"].values()) == {0}, report
    assert report["loaded"] == []


def test_importing_gelbots_leaves_jax_alone_and_switches_it_to_float64():
    script = (
        "import sys, gelbots; assert 'jax' not in sys.modules;"
        "import jax.numpy as jnp; print(jnp.ones(1).dtype)"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "float64"


def test_version_and_python_dash_m():
    done = subprocess.run(
        [sys.executable, "-m", "gelbots", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"gelbots {gelbots.__version__}"
    help_text = subprocess.run(
        [sys.executable, "-m", "gelbots", "--help"], capture_output=True, text=True
    ).stdout
    assert "Usage: gelbots" in help_text and "examples" in help_text


def test_the_version_has_one_source_and_the_license_file_ships():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "version" in project["project"]["dynamic"]
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "gelbots.__version__"}
    assert project["project"]["license"] == "MIT"
    assert "MIT License" in (ROOT / project["project"]["license-files"][0]).read_text()
    assert f"version: {gelbots.__version__}" in (ROOT / "CITATION.cff").read_text()


def test_every_example_file_is_package_data_and_examples_links_to_them():
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"][
        "setuptools"
    ]["package-data"]["gelbots"]
    files = sorted(p.relative_to(PACKAGED.parent).as_posix() for p in PACKAGED.iterdir())
    assert files and all(any(fnmatch(f, pattern) for pattern in patterns) for f in files)
    assert (ROOT / "examples").resolve() == PACKAGED.resolve()
    scenarios = [f for f in files if f.endswith(".toml")]
    assert sorted(packaged_examples()) == sorted(Path(f).name for f in scenarios)


def test_examples_lists_and_copies(tmp_path, monkeypatch, capsys):
    code, out, err = invoke_cli(monkeypatch, capsys, "examples")
    assert code == 0, err
    for name, text in packaged_examples().items():
        assert f"{name}  " in out and headline(text) and headline(text) in out
    target = tmp_path / "mine"
    code, out, err = invoke_cli(monkeypatch, capsys, "examples", "--copy", str(target))
    assert code == 0, err
    copied = sorted(p.name for p in target.iterdir())
    assert copied == sorted([*packaged_examples(), *(m.name for m in photomasks())])
    assert (target / "free_cube.toml").read_text() == (PACKAGED / "free_cube.toml").read_text()
    (target / "free_cube.toml").write_text("# edited\n")
    code, out, err = invoke_cli(monkeypatch, capsys, "examples", "--copy", str(target))
    assert code == 2 and err.startswith("error: ") and "--overwrite" in err
    assert len(err.strip().splitlines()) == 1
    assert (target / "free_cube.toml").read_text() == "# edited\n"
    code, out, err = invoke_cli(
        monkeypatch, capsys, "examples", "--copy", str(target), "--overwrite"
    )
    assert code == 0 and (target / "free_cube.toml").read_text().startswith("# Free swelling")


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_sweep_without_the_cluster_extra_names_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    code, _, err = invoke_cli(monkeypatch, capsys, "sweep", str(PACKAGED / "sweep_gelbot.toml"))
    assert code == 2
    assert 'pip install "gelbots[cluster]"' in _one_error_line(err)


def test_a_dead_scheduler_is_one_error_line(tmp_path, monkeypatch, capsys):
    with socket.socket() as probe:  # a port nothing listens on once closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    sweep = str(PACKAGED / "sweep_gelbot.toml")
    code, _, err = invoke_cli(
        monkeypatch, capsys, "sweep", sweep, "--scheduler", f"tcp://127.0.0.1:{port}"
    )
    assert code == 2
    line = _one_error_line(err)
    assert f"127.0.0.1:{port}" in line and "no dask scheduler" in line
    code, _, err = invoke_cli(monkeypatch, capsys, "sweep", sweep, "--scheduler", "http://x:1")
    assert code == 2 and "tcp://host:8786" in _one_error_line(err)


def test_validate_and_show_name_a_sweep_file_and_the_command_for_it(monkeypatch, capsys):
    sweep = str(PACKAGED / "sweep_gelbot.toml")
    for command in ("validate", "show"):
        code, _, err = invoke_cli(monkeypatch, capsys, command, sweep)
        line = _one_error_line(err)
        assert code == 2 and "is a sweep file" in line and f"gelbots sweep {sweep}" in line


def test_spec_errors_name_the_options():
    from gelbots.cli._progress import in_option_words
    from gelbots.errors import GelbotsInputError

    fields = ("t0_c", "middle_size", "end_size", "size")
    renames = {"t0_c": "--T0"}
    for message, worded in (
        ("t0_c: Input should be <= 100 (got 120.0)", "--T0: Input should be <= 100 (got 120.0)"),
        (
            "middle_size = [12, 8, 4] must not be wider than end_size = [4, 4, 8]",
            "--middle-size = [12, 8, 4] must not be wider than --end-size = [4, 4, 8]",
        ),
        ("the size of a block: here size is a word", "the size of a block: here size is a word"),
    ):
        assert str(in_option_words(GelbotsInputError(message), fields, renames)) == worded


def test_ctrl_c_in_a_sweep_says_what_is_kept(tmp_path, monkeypatch, capsys):
    import gelbots.sweep

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gelbots.sweep, "run_sweep", interrupted)
    out = tmp_path / "sw"
    argv = ["sweep", str(PACKAGED / "sweep_gelbot.toml"), "--out", str(out)]
    code, _, err = invoke_cli(monkeypatch, capsys, *argv)
    assert code == 130
    assert f"the finished points are kept in {out}" in err and "gelbots sweep" in err
