"""Sweeps on a real dask LocalCluster: all rows, a failing point recorded, resumable (a rerun
skips the finished points), batched points equal to separate runs."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from test_config import CUBE, cli, write

from gelbots.errors import GelbotsInputError
from gelbots.sweep import (
    content_key,
    finished_row,
    load_sweep,
    plan_batches,
    run_point,
    stale_points,
)

SWEEP = """
base = "cube.toml"
set = ["outputs.figures=false", "protocol.steps.0.duration=4"]

[grid]
"materials.gel.phi0" = [0.1, 0.15]

# forward Euler with dt = 1000 inverts an element; dt may not halve below 600 -> failure
[[points]]
"materials.gel.phi0" = 0.1
"protocol.steps.0.duration" = 1000.0
"numerics.safety" = "off"
"numerics.dt" = 1000.0
"numerics.dt_max" = 1000.0
"numerics.dt_min" = 600.0
"""

# One batch of three same-shape points at a fixed forward-Euler dt = 2: c0 = 1e-2 fails at t = 4.
BATCHED = """
base = "cube.toml"
set = ["outputs.figures=false", "protocol.steps.0.duration=8", 'numerics.safety="off"',
       "numerics.dt=2.0", "numerics.dt_max=2.0", "numerics.dt_min=2.0"]

[grid]
"materials.gel.c0" = [1e-3, 1e-2, 3e-3]
"""


@pytest.mark.slow
def test_sweep_records_failures_and_resumes(tmp_path, capsys):
    write(tmp_path, CUBE, "cube.toml")
    path = write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "sweep"
    code, stdout, stderr = cli(["sweep", str(path), "--workers", "2", "--out", str(out)], capsys)
    assert code == 0, stderr
    assert "3 points: 2 ok, 1 failed, 0 skipped" in stdout
    assert "point 2 failed: StepFailure" in stderr
    assert "sweep: 3/3 points done (1 failed)" in stderr  # the progress line of the last task
    table = pd.read_csv(out / "results.csv")
    assert list(table["status"]) == ["ok", "ok", "failed"]
    assert list(table["materials.gel.phi0"]) == [0.1, 0.15, 0.1]
    assert table["value"][1] > table["value"][0] > 1.0
    assert "dt_min" in table["error"][2] and math.isnan(table["value"][2])
    assert (table["wall_time"] > 0).all()
    assert pd.read_parquet(out / "results.parquet").shape == table.shape
    assert (out / "sweep.png").is_file() and (out / "point_000" / "summary.json").is_file()

    again = load_sweep(path, out)

    assert [finished_row(p, again.metric) is not None for p in again.points] == [
        True,
        True,
        False,
    ]
    # A rerun skips the finished points and runs the failed one again (one worker).
    code, stdout, _ = cli(["sweep", str(path), "--workers", "1", "--out", str(out)], capsys)
    assert code == 0 and "3 points: 0 ok, 1 failed, 2 skipped" in stdout
    assert list(pd.read_csv(out / "results.csv")["status"]) == ["skipped", "skipped", "failed"]


@pytest.mark.parametrize(
    "text, words",
    [
        (SWEEP.replace("[grid]", "[grids]"), ["unknown key 'grids'"]),
        ('base = "cube.toml"\n', ["give [grid] axes or [[points]]"]),
        (SWEEP.replace("[0.1, 0.15]", "[0.1, 1.5]"), ["point 1", "materials.gel.phi0"]),
        (SWEEP.replace('"cube.toml"', '"nope.toml"'), ["nope.toml: no such file"]),
    ],
)
def test_bad_sweep_file_is_one_line(tmp_path, capsys, text, words):
    write(tmp_path, CUBE, "cube.toml")
    path = write(tmp_path, text, "sweep.toml")
    code, _, err = cli(["sweep", str(path), "--out", str(tmp_path / "s")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    for word in words:
        assert word in err
    with pytest.raises(GelbotsInputError):
        load_sweep(path)


@pytest.mark.slow
def test_batched_sweep_equals_separate_runs_and_keeps_a_failing_point(tmp_path, capsys):
    write(tmp_path, CUBE, "cube.toml")
    path = write(tmp_path, BATCHED, "sweep.toml")
    out = tmp_path / "sweep"
    argv = ["sweep", str(path), "--workers", "1", "--batch-size", "3", "--out", str(out)]
    code, stdout, stderr = cli(argv, capsys)
    assert code == 0, stderr
    assert "3 points: 2 ok, 1 failed, 0 skipped" in stdout
    table = pd.read_csv(out / "results.csv")
    separate = load_sweep(path, tmp_path / "separate")
    for point, row in zip(separate.points, table.to_dict("records"), strict=True):
        alone = run_point(separate.base, separate.source, point, separate.metric)
        assert row["status"] == alone["status"]
        if row["status"] == "ok":
            assert row["value"] == pytest.approx(alone["value"], rel=1e-12)
        else:
            assert row["error"] == alone["error"] and "dt_min = 2 at t = 4" in row["error"]
    assert list(table["status"]) == ["ok", "failed", "ok"]


def test_plan_batches_caps_the_size_and_fills_every_worker():
    points = list(range(10))
    assert [len(b) for b in plan_batches(points, 4, 1)] == [4, 3, 3]
    assert [len(b) for b in plan_batches(points, 16, 2)] == [5, 5]
    assert plan_batches(points, 1, 2) == [[p] for p in points]
    assert plan_batches(points[:3], 16, 8) == [[0], [1], [2]]
    assert sum(plan_batches(points, 3, 2), []) == points
    assert plan_batches([], 16, 2) == []


@pytest.mark.slow  # two sweeps on a LocalCluster
def test_changed_points_and_a_changed_base_run_again(tmp_path, capsys):
    cube = write(tmp_path, CUBE, "cube.toml")
    text = SWEEP.split("# forward")[0]
    path = write(tmp_path, text, "sweep.toml")
    out = tmp_path / "sweep"
    first = load_sweep(path, out)
    old = [run_point(first.base, first.source, p, first.metric) for p in first.points]
    assert [row["status"] for row in old] == ["ok", "ok"]

    # phi0 = 0.15 -> 0.12: point 1 is another scenario now, point 0 is the same
    write(tmp_path, text.replace("0.15", "0.12"), "sweep.toml")
    edited = load_sweep(path, out)
    assert edited.points[0].key == first.points[0].key != edited.points[1].key
    assert [p.index for p in stale_points(edited)] == [1]
    assert finished_row(edited.points[0], edited.metric)["value"] == old[0]["value"]
    assert finished_row(edited.points[1], edited.metric) is None
    code, stdout, stderr = cli(["sweep", str(path), "--workers", "1", "--out", str(out)], capsys)
    assert code == 0, stderr
    assert "1 point(s) changed since the last sweep run again: 1" in stdout
    assert "2 points: 1 ok, 0 failed, 1 skipped" in stdout
    table = pd.read_csv(out / "results.csv")
    assert list(table["status"]) == ["skipped", "ok"]
    assert table["value"][0] == old[0]["value"]
    assert 1.0 < table["value"][1] < old[1]["value"]  # less polymer swells less at 15 °C

    # a changed base scenario: reported, and both points run again
    cube.write_text(CUBE.replace("phi0 = 0.1", "phi0 = 0.1\nc0 = 2e-3"), encoding="utf-8")
    code, stdout, stderr = cli(["sweep", str(path), "--workers", "1", "--out", str(out)], capsys)
    assert code == 0, stderr
    assert "the base scenario changed since the last sweep" in stdout
    assert "2 point(s) changed since the last sweep run again: 0, 1" in stdout
    assert "2 points: 2 ok, 0 failed, 0 skipped" in stdout
    assert pd.read_csv(out / "results.csv")["value"][0] != old[0]["value"]


def test_content_key_ignores_table_order_and_sees_the_version():
    assert content_key({"a": 1, "b": [1, 2]}) == content_key({"b": [1, 2], "a": 1})
    assert content_key({"a": 1}) != content_key({"a": 1.5})
    assert content_key({"a": 1}, "0.1.0") != content_key({"a": 1}, "0.2.0")


@pytest.mark.slow
def test_self_heating_sweep_example_settles_at_its_fast_loss_corner(tmp_path):
    """examples/sweep_self_heating.toml's headline at its cheapest point: with the largest
    heat-transfer coefficient (the box loses its heat in 31 τ0) and the smallest heat rise the
    heating settles at the map's 0.74 K (docs/chemistry.md), run for 300 of the file's 800 τ0
    without figures."""
    import dataclasses
    import json
    from pathlib import Path

    import gelbots

    examples = Path(gelbots.__file__).parent / "examples"
    sweep = load_sweep(examples / "sweep_self_heating.toml", tmp_path)
    (point,) = [
        p
        for p in sweep.points
        if p.values["chemistry.heat_rise"] == 20
        and p.values["chemistry.faces"]["x-"]["heat"] == 0.08
    ]
    shortened = dataclasses.replace(
        point,
        overrides=(*point.overrides, "protocol.steps.0.duration=300", "outputs.figures=false"),
    )
    row = run_point(sweep.base, sweep.source, shortened, sweep.metric)
    assert row["status"] == "ok", row
    summary = json.loads((point.run_dir / "summary.json").read_text(encoding="utf-8"))
    assert summary["heating"]["behaviour"] == "settles"
    assert row["value"] == summary["heating_final"] == pytest.approx(0.737, rel=0.02)


def test_fuel_walker_sweep_holds_the_example_among_its_points(tmp_path):
    """examples/sweep_fuel_walker.toml: one point (ends fed at 0.85, M at 0.8,
    docs/chemistry.md) is examples/fuel_walker.toml itself, whose shortened run
    tests/test_cli_run.py checks, and the other points change only the feed rates."""
    from pathlib import Path

    import gelbots
    from gelbots.scenarios import registry

    examples = Path(gelbots.__file__).parent / "examples"
    sweep = load_sweep(examples / "sweep_fuel_walker.toml", tmp_path)
    example = registry.load_scenario(examples / "fuel_walker.toml").model_dump()
    rates = [p.values["protocol.feed_rate"] for p in sweep.points]
    assert len(rates) == 9 and {"L": 0.85, "M": 0.8, "R": 0.85} in rates
    for point in sweep.points:
        resolved = registry.load_scenario(examples / "fuel_walker.toml", point.overrides)
        data = resolved.model_dump()
        assert data["protocol"]["feed_rate"] == point.values["protocol.feed_rate"]
        data["protocol"]["feed_rate"] = example["protocol"]["feed_rate"]
        assert data == example
