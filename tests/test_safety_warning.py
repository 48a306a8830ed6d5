"""numerics.safety = "off": the trajectory is kept, with a warning in the terminal and in
summary.json when accepted steps exceed the stability estimate (docs/model.md §4.6)."""

from __future__ import annotations

import json

import pytest
import test_config
from cli_helpers import invoke_cli

#: The cube of tests/test_config.py, cooled for 200 τ0 with frames every 50 τ0.
CUBE = test_config.CUBE.replace("duration = 10", "duration = 200") + (
    "[outputs]\nfigures = false\nseries_every = 50\n"
)

UNSAFE = '[numerics]\nsafety = "off"\ndt = 50.0\ndt_max = 50.0\n'


@pytest.mark.parametrize("numerics, warned", [("", False), (UNSAFE, True)], ids=["safe", "off"])
def test_steps_beyond_the_stability_estimate_are_warned(
    tmp_path, monkeypatch, capsys, numerics, warned
):
    path = tmp_path / "cube.toml"
    path.write_text(CUBE + numerics, encoding="utf-8")
    out = tmp_path / "run"
    code, stdout, stderr = invoke_cli(
        monkeypatch, capsys, "run", str(path), "--out", str(out), "--quiet"
    )
    assert code == 0, stderr
    stability = json.loads((out / "summary.json").read_text(encoding="utf-8"))["stability"]
    assert stability["observations"] >= 4
    if warned:
        assert 0 < stability["over_estimate"] <= stability["observations"]
        assert stability["max_ratio"] > 1.0
        line = stderr.strip().splitlines()[-1]
        assert line.startswith("warning: ") and "exceeded the stability estimate" in line
        assert "numerics.safety = off" in line and line[len("warning: ") :] == stability["warning"]
        assert "exceeded the stability estimate" in (out / "run.log").read_text(encoding="utf-8")
    else:
        assert stability["over_estimate"] == 0 and stability["warning"] is None
        assert "warning" not in stderr
