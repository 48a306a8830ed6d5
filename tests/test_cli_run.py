"""``gelbots run``: every example in a shortened form; SIGTERM/SIGKILL and exact ``--resume``."""

from __future__ import annotations

import json
import signal
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import interrupt_after_checkpoint, run_gelbots, start_gelbots
from test_config import CUBE, cli, write

from gelbots import scenario_run
from gelbots.io import latest_checkpoint, load_checkpoint, read_times
from gelbots.run.directory import CHECKPOINT_DIR
from gelbots.scenarios import registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

QUICK = ["outputs.figures=true", "outputs.series_every=5"]
BOT = ["scenario.end_size=[2, 2, 4]", "scenario.middle_size=[2, 2, 2]", "protocol.cycles=1"]
SHORT = {
    "clamped_slab.toml": ["gels.0.size=[2, 1, 1]", "protocol.steps.0.until_rest.cap=10"],
    "pulled_bar.toml": ["gels.0.size=[2, 1, 1]", "protocol.steps.0.until_rest.cap=10"],
    "free_cube.toml": [
        "gels.0.size=[2, 2, 2]",
        "protocol.steps.0.until_rest.cap=5",
        "protocol.steps.1.until_rest.cap=15",
    ],
    "patterned_gel.toml": [
        "gels.0.sections=2",
        "gels.0.section_size=[1, 1, 1]",
        "protocol.steps.0.duration=5",
        "protocol.steps.1.until_rest.cap=10",
    ],
    "gelbot_noloops.toml": [*BOT, "protocol.step_time=4"],
    "gelbot_loops.toml": [*BOT, "protocol.step_time=4"],
    "gradient_gel.toml": ["gels.0.size=[3, 1, 1]", "protocol.steps.0.until_rest.cap=10"],
    "warm_band_bot.toml": ["protocol.steps.0.duration=5", "protocol.steps.1.duration=5"],
    "light_photomask.toml": [
        "gels.0.size=[8, 8, 1]",
        "gels.0.origin=[-4.53, -4.53, 0]",
        "protocol.steps.1.until_rest.cap=30",
    ],
    "light_raster.toml": ["gels.0.size=[6, 2, 1]", "protocol.steps.1.duration=300"],
    "light_bot.toml": [*BOT, "protocol.step_time=4"],
    "light_gradient.toml": ["gels.0.size=[4, 1, 1]", "protocol.steps.0.until_rest.cap=10"],
    "two_gels_contact.toml": [
        "gels.0.size=[1, 1, 1]",
        "gels.1.size=[1, 1, 1]",
        "gels.1.origin=[1.4, 0, 0]",
        "protocol.steps.0.until_rest.cap=4",
    ],
}
HEADLINES = {
    "clamped_slab.toml": "mean_stretch",
    "pulled_bar.toml": "mean_stretch",
    "free_cube.toml": "lam_final",
    "patterned_gel.toml": "stretch_ratio_loops_plain",
    "gelbot_noloops.toml": "stride_mean",
    "gelbot_loops.toml": "stride_mean",
    "two_gels_contact.toml": "mean_stretch",
    "gradient_gel.toml": "mean_stretch",
    "light_photomask.toml": "lit_dark_ratio",
    "light_raster.toml": "displacement_per_sweep",
    "light_bot.toml": "stride_mean",
    "light_gradient.toml": "mean_stretch",
    "warm_band_bot.toml": "mean_stretch",
}


def test_every_example_has_a_short_form():
    scenarios = {p.name for p in EXAMPLES.glob("*.toml") if not p.name.startswith("sweep")}
    assert scenarios == set(SHORT)


@pytest.mark.parametrize("name", sorted(SHORT))
@pytest.mark.slow
def test_example_runs_shortened(name, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", str(EXAMPLES / name), "--out", str(out), "--quiet"]
    for item in [*SHORT[name], *QUICK]:
        argv += ["--set", item]
    code, stdout, stderr = cli(argv, capsys)
    assert code == 0, stderr
    assert stdout.startswith(f"{out}: {HEADLINES[name]} = ")
    for file in ("meta.json", "config.resolved.toml", "run.log", "series.h5", "series.xdmf"):
        assert (out / file).is_file(), file
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and np.isfinite(summary["headline"])
    figure = "walk.png" if "bot" in name and "band" not in name else "stretch.png"
    assert (out / figure).is_file()
    assert latest_checkpoint(out / CHECKPOINT_DIR) is not None
    resolved = registry.validate_data(
        tomllib.loads((out / "config.resolved.toml").read_text()), "resolved"
    )
    assert resolved == registry.load_scenario(EXAMPLES / name, [*SHORT[name], *QUICK])


@pytest.mark.slow
def test_free_cube_reaches_equilibrium(tmp_path):
    cfg = registry.load_scenario(
        EXAMPLES / "free_cube.toml", [*SHORT["free_cube.toml"][:2], "outputs.figures=false"]
    )
    summary = scenario_run.run_scenario(cfg, tmp_path / "run").summary
    assert abs(summary["relative_difference"]) < 1e-3


@pytest.mark.slow
def test_implicit_integrator_reaches_the_explicit_equilibrium(tmp_path):
    """The free cube run with ``numerics.integrator = "implicit"`` from the scenario file.

    Both runs cool until max |v| < 1e-8 Δ0/τ0. The slowest mode of the 2³ cube decays with
    a time of about 2 τ0 (the explicit speed falls from 0.1 to 3e-14 Δ0/τ0 in 50 τ0), so
    each run stops within about 2e-8 Δ0 of the equilibrium, 1e-8 of the stretch: the bound
    1e-6 (relative) leaves a margin of 100 and still fails for a wrong equilibrium. The run
    time is mostly the one compilation of the implicit step.
    """
    common = [
        *SHORT["free_cube.toml"][:2],
        "protocol.steps.1.until_rest.tol=1e-8",
        "outputs.series_every=50",
        "outputs.figures=false",
    ]
    implicit = ["numerics.integrator=implicit", "numerics.dt_max=1e5"]
    summaries = {}
    for name, overrides in (("explicit", []), ("implicit", implicit)):
        cfg = registry.load_scenario(EXAMPLES / "free_cube.toml", [*common, *overrides])
        assert cfg.numerics.integrator == name
        summaries[name] = scenario_run.run_scenario(cfg, tmp_path / name).summary
    explicit, implicit = summaries["explicit"], summaries["implicit"]
    assert explicit["status"] == implicit["status"] == "complete"
    assert implicit["lam_final"] == pytest.approx(explicit["lam_final"], rel=1e-6)
    assert abs(implicit["relative_difference"]) < 1e-6
    assert implicit["accepted_steps"] < explicit["accepted_steps"]  # large implicit steps


def test_existing_run_directory_is_refused(tmp_path, capsys):
    path = write(tmp_path, CUBE)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "meta.json").write_text("{}")
    code, _, err = cli(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"], capsys)
    assert code == 2 and "--overwrite" in err


# ---------------------------------------------------------------------------------------------
# Interrupt and resume

LONG = [
    "gels.0.size=[2, 2, 2]",
    "protocol.steps.0.duration=300",
    "outputs.series_every=2",
    "outputs.checkpoint_every=4",
    "outputs.figures=false",
]


def _start(scenario: Path, out: Path, cache: Path) -> subprocess.Popen:
    argv = ["run", str(scenario), "--out", str(out), "--quiet"]
    for item in LONG:
        argv += ["--set", item]
    return start_gelbots(argv, cache)


def _resume(out: Path, cache: Path) -> subprocess.CompletedProcess:
    return run_gelbots(["run", "--resume", str(out), "--quiet"], cache)


def _final_positions(out: Path) -> np.ndarray:
    arrays, metadata = load_checkpoint(latest_checkpoint(out / CHECKPOINT_DIR))
    assert metadata["reason"] == "complete"
    return arrays["positions"]["gel0"]


@pytest.fixture(scope="module")
def long_scenario(tmp_path_factory):
    """The long cube run, uninterrupted (in this process): (scenario file, final positions)."""
    base = tmp_path_factory.mktemp("long")
    scenario = write(base, CUBE)
    out = base / "reference"
    scenario_run.run_scenario(registry.load_scenario(scenario, LONG), out)
    return scenario, _final_positions(out), read_times(out / "series.h5")[0]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.slow
def test_interrupted_run_resumes_exactly(long_scenario, tmp_path, sig):
    scenario, reference, reference_times = long_scenario
    out, cache = tmp_path / "run", tmp_path.parent / "jax-cache"
    process = _start(scenario, out, cache)
    interrupt_after_checkpoint(process, out / CHECKPOINT_DIR, sig)
    if sig == signal.SIGTERM:
        assert (out / "config.resolved.toml").is_file()
    assert not (out / "summary.json").exists()
    resumed = _resume(out, cache)
    assert resumed.returncode == 0, resumed.stderr
    np.testing.assert_array_equal(_final_positions(out), reference)
    times = read_times(out / "series.h5")[0]
    if sig == signal.SIGTERM:
        np.testing.assert_array_equal(times, reference_times)
    else:  # frames buffered but not flushed when the process was killed are lost
        assert set(times) <= set(reference_times) and times[-1] == reference_times[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["resumed_from"] is not None


def test_resume_needs_a_run_directory(tmp_path, capsys):
    code, _, err = cli(["run", "--resume", str(tmp_path)], capsys)
    assert code == 2 and "not a run directory" in err
