"""``gelbots run``: every example in a shortened form; SIGTERM/SIGKILL and exact ``--resume``."""

from __future__ import annotations

import json
import signal
import subprocess
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from cli_helpers import interrupt_after_checkpoint, run_gelbots, start_gelbots
from test_config import CUBE, cli, write

from gelbots import scenario_run
from gelbots.equilibrium import free_swelling_stretch
from gelbots.io import latest_checkpoint, load_checkpoint, read_times
from gelbots.physics.light import PhotoParameters
from gelbots.physics.material import GelMaterial
from gelbots.run.directory import CHECKPOINT_DIR
from gelbots.scenarios import registry

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

QUICK = ["outputs.figures=true", "outputs.series_every=5"]
#: The small bot of tests/test_gelbot.py (M 6 elements long) for one cycle with the files'
#: walking settings (friction 1e5, steps until rest at 3e-5 Δ0/τ0, capped at 20 000 τ0):
#: frames every 2000 τ0 only (the rest criterion is checked on the walk's grid anyway).
BOT = [
    "scenario.end_size=[2, 2, 4]",
    "scenario.middle_size=[6, 2, 2]",
    "protocol.cycles=1",
    "outputs.figures=true",
    "outputs.series_every=2000",
    "outputs.checkpoint_every=8000",
]
#: The swarm files' bots made small (2x2x4 ends, 6x2x2 middle).
SMALL_BOTS = [
    f"scenario.bots.{i}.{key}"
    for i in (0, 1)
    for key in ("end_size=[2, 2, 4]", "middle_size=[6, 2, 2]")
]


def swarm_gait(step_time: int = 600, figures: bool = False) -> list[str]:
    """One cycle of the walking gait in fixed steps of ``step_time`` τ0, frames every 300 τ0;
    figures only where asked for (the follow-the-leader run draws them, and
    tests/test_swarm.py checks the GIF's frames)."""
    return [
        "protocol.cycles=1",
        f"protocol.step_time={step_time}",
        "protocol.until_rest=false",
        f"outputs.figures={str(figures).lower()}",
        "outputs.series_every=300",
    ]


SHORT = {
    "clamped_slab.toml": ["gels.0.size=[2, 1, 1]", "protocol.steps.0.until_rest.cap=10", *QUICK],
    "pulled_bar.toml": ["gels.0.size=[2, 1, 1]", "protocol.steps.0.until_rest.cap=10", *QUICK],
    "free_cube.toml": [
        "gels.0.size=[2, 2, 2]",
        "protocol.steps.0.until_rest.cap=5",
        "protocol.steps.1.until_rest.cap=15",
        *QUICK,
    ],
    "patterned_gel.toml": [
        "gels.0.sections=2",
        "gels.0.section_size=[1, 1, 1]",
        "protocol.steps.0.duration=5",
        "protocol.steps.1.until_rest.cap=10",
        *QUICK,
    ],
    "gelbot_noloops.toml": BOT,
    "gelbot_loops.toml": BOT,
    "gradient_gel.toml": ["gels.0.size=[3, 1, 1]", "protocol.steps.0.until_rest.cap=10", *QUICK],
    "warm_band_bot.toml": ["protocol.steps.0.duration=5", "protocol.steps.1.duration=5", *QUICK],
    "light_photomask.toml": [
        "gels.0.size=[8, 8, 1]",
        "gels.0.origin=[-4.53, -4.53, 0]",
        "protocol.steps.1.until_rest.cap=30",
        *QUICK,
    ],
    "light_raster.toml": ["gels.0.size=[6, 2, 1]", "protocol.steps.1.duration=300", *QUICK],
    "light_bot.toml": BOT,
    "light_gradient.toml": [
        "gels.0.size=[4, 1, 1]",
        "protocol.steps.0.until_rest.cap=400",
        *QUICK,
    ],
    # 2-element cubes 0.7 apart: swelling alone (stretch 1.18) would close the gap to about
    # 0.34, below the repulsion range r_c = 0.5 of the file, so the repulsion holds them near r_c
    "two_gels_contact.toml": [
        "gels.0.size=[2, 2, 2]",
        "gels.1.size=[2, 2, 2]",
        "gels.1.origin=[2.7, 0, 0]",
        "protocol.steps.0.until_rest.cap=100",
        "outputs.figures=true",
        "outputs.series_every=20",
    ],
    "self_heating_gel.toml": ["protocol.steps.0.duration=60", *QUICK],
    "chemical_gradient.toml": ["protocol.steps.0.until_rest.cap=400", *QUICK],
    # the gels stay over 4 Δ0 apart (the repulsion acts within 0.5 Δ0): the run without its
    # compiled repulsion (the test's cost is the compile: 57 -> 32 s wall, 44 -> 24 s CPU)
    "signalling_gels.toml": [
        "protocol.steps.0.duration=60",
        "repulsion.enabled=false",
        "outputs.figures=true",
        "outputs.series_every=15",
    ],
    # the supply switched every few hundred τ0 (the example's steps run to rest, ~6000 τ0)
    "fuel_bot.toml": [
        "protocol.steps.0.until_rest.cap=400",
        *(f"protocol.cycle.{i}.until_rest.cap={cap}" for i, cap in enumerate((250, 500, 500, 250))),
        "outputs.figures=true",
        "outputs.series_every=250",
    ],
    # one cycle; M's switches take the file's 5000 τ0 (its swelling pushes R on for all of
    # them), the others 2500 τ0
    "fuel_walker.toml": [
        "protocol.cycles=1",
        "protocol.step_time=2500",
        'protocol.step_times={ "cool M" = 5000, "heat M" = 5000 }',
        "outputs.figures=true",
        "outputs.series_every=500",
    ],
    # the front bot 2 Δ0 ahead
    "swarm_follow_leader.toml": [
        *SMALL_BOTS,
        "scenario.bots.1.position=[13.5, 0]",
        *swarm_gait(figures=True),
    ],
    "swarm_head_on.toml": [*SMALL_BOTS, "scenario.bots.1.position=[11.8, 0]", *swarm_gait()],
    # the small bot with a 2x2x4 block held cold 1 Δ0 ahead of it once swollen
    "swarm_cargo.toml": [
        *SMALL_BOTS[:2],
        "scenario.cargo.0.size=[2, 2, 4]",
        "scenario.cargo.0.position=[12.73, 0]",
        *swarm_gait(),
    ],
    # two of the file's small bots, swollen for 1500 τ0, under one sweep of a band twice as
    # fast (8000 τ0); their lanes are out of each other's range (the headline check asks),
    # so the repulsion would never act: switched off, its step is not compiled
    "swarm_band.toml": [
        "scenario.bots=["
        + ", ".join(
            f'{{name = "bot{i}", position = [0, {7 * i}], end_size = [2, 2, 4], '
            "middle_size = [6, 2, 2]}"
            for i in (1, 2)
        )
        + "]",
        "protocol.steps.0.duration=1500",
        "temperature_fields.0.start=1500",
        "temperature_fields.0.speed=0.004",
        "temperature_fields.0.position=-14",
        "protocol.cycle.0.duration=8000",
        "protocol.repeat=1",
        "repulsion.enabled=false",
        "outputs.figures=false",
        "outputs.series_every=1000",
    ],
    # small bots and a 2x2x4 bridge, every face 0.01 apart
    "swarm_bridge.toml": [
        *SMALL_BOTS,
        "scenario.bots.0.position=[13.781, 0]",
        "scenario.cargo.0.size=[2, 2, 4]",
        "scenario.cargo.0.position=[11.477, 0]",
        *swarm_gait(),
    ],
}


def _fuel_moves_the_bot_on(summary) -> bool:
    """Feeding x- moves L forward and washing x- moves the bot forward (docs/chemistry.md)."""
    steps = {step["label"]: step for step in summary["steps"]}
    return steps["feed x-"]["block_dx"]["L"] > 0.2 and steps["wash x-"]["centroid_dx"] > 0.02


def _fuel_walks_on(summary) -> bool:
    """The fed bot walks forward holding the plates: starving M pushes the free R on and
    feeding M pulls the free L on (docs/chemistry.md, 2b; +1.42 Δ0 in the short cycle)."""
    steps = {step["label"]: step for step in summary["steps"] if step["cycle"] == 0}
    return (
        summary["stride_mean"] > 0.7
        and summary["plates_held"]
        and steps["starve M"]["block_dx"]["R"] > 1.0
        and steps["feed M"]["block_dx"]["L"] > 0.4
    )


def _walks_forwards(summary) -> bool:
    """The stride is within 0.8-1.3 x the length change of M between its free-swelling
    stretches, ell_M (lam_M(cold) - lam_M(hot)) (docs/walking.md)."""
    bot = summary["gelbot"]
    length = bot["design"]["middle_size"][0]
    estimate = length * (bot["stretch_cold"]["M"] - bot["stretch_hot"]["M"])
    return 0.8 * estimate < summary["stride_mean"] < 1.3 * estimate


def _lit_bar_follows_the_shifted_roots(summary) -> bool:
    """The short light_gradient bar (4 elements at 14.5-17.5 °C under the file's light) ends
    within 2 % of the mean of its elements' free roots with chi0 + chi_SP Z_ss; the dark
    roots are about 10 % more swollen, so a bar the light does not reach fails."""
    example = tomllib.loads((EXAMPLES / "light_gradient.toml").read_text())
    material = GelMaterial(**example["materials"]["gel"])
    shift = PhotoParameters().steady_chi_shift(example["light"]["sources"][0]["intensity"])
    base = example["protocol"]["steps"][0]["temperature"]
    temperatures = base + np.arange(4) + 0.5  # 1 °C per Δ0 at the element centres
    lit = np.mean([free_swelling_stretch(material, t, chi_shift=shift) for t in temperatures])
    return abs(summary["mean_stretch"] / lit - 1.0) < 0.02


def _bar_follows_the_signal_roots(summary) -> bool:
    """The chemical_gradient bar ends within 2 % of the mean of its elements' free roots with
    chi0 + chi_s sigma(x), sigma falling linearly from 1 to 0 across the box; without the
    signal the bar would be 5 % more swollen, so a bar the signal does not reach fails."""
    example = tomllib.loads((EXAMPLES / "chemical_gradient.toml").read_text())
    material = GelMaterial(**example["materials"]["gel"])
    chemistry = example["chemistry"]
    lower, upper = chemistry["lower"][0], chemistry["upper"][0]
    origin, length = example["gels"][0]["origin"][0], example["gels"][0]["size"][0]
    temperature = example["protocol"]["steps"][0]["temperature"]
    stretch = free_swelling_stretch(material, temperature)
    centres = origin + (np.arange(length) + 0.5) * stretch
    signal = (upper - centres) / (upper - lower)
    shifts = chemistry["signal"]["chi"] * signal
    roots = np.mean([free_swelling_stretch(material, temperature, chi_shift=c) for c in shifts])
    return abs(summary["mean_stretch"] / roots - 1.0) < 0.02


#: Per example: the headline metric and a check of the shortened run's value (with the
#: reason) that fails when the example stops showing what its header says.
HEADLINES = {
    # swelling on cooling from the as-prepared state
    "clamped_slab.toml": ("mean_stretch", lambda s: s["mean_stretch"] > 1.0),
    "pulled_bar.toml": ("mean_stretch", lambda s: s["mean_stretch"] > 1.0),
    "free_cube.toml": ("lam_final", lambda s: s["lam_final"] > 1.0),
    # the loop sections swell more than the plain ones
    "patterned_gel.toml": (
        "stretch_ratio_loops_plain",
        lambda s: s["stretch_ratio_loops_plain"] > 1.0,
    ),
    "gelbot_noloops.toml": ("stride_mean", _walks_forwards),
    "gelbot_loops.toml": ("stride_mean", _walks_forwards),
    # the gels touch: the gap closes from 0.7 to the repulsion range r_c = 0.5 (within 10 %),
    # not to the 0.34 of swelling without contact
    "two_gels_contact.toml": (
        "contact_gap",
        lambda s: (
            s["contact_gap_initial"] > 0.69
            and abs(s["contact_gap"] / s["repulsion_cutoff"] - 1.0) < 0.1
        ),
    ),
    # their headers are checked on longer runs in tests/test_field_examples.py
    "gradient_gel.toml": ("mean_stretch", None),
    "warm_band_bot.toml": ("mean_stretch", None),
    # checked on longer runs in tests/test_light_scenarios.py
    "light_photomask.toml": ("lit_dark_ratio", None),
    "light_raster.toml": ("displacement_per_sweep", None),
    "light_bot.toml": ("stride_mean", _walks_forwards),
    "light_gradient.toml": ("mean_stretch", _lit_bar_follows_the_shifted_roots),
    # the reaction heats the gel past its collapse: unheated it would stay at 0.962 (30 °C)
    "self_heating_gel.toml": ("mean_stretch", lambda s: s["mean_stretch"] < 0.93),
    "chemical_gradient.toml": ("mean_stretch", _bar_follows_the_signal_roots),
    # the emitter's signal reaches the receiver and shrinks it (1.066 without a signal)
    "signalling_gels.toml": (
        "contact_gap",
        lambda s: s["region_stretch"]["receiver"] < 1.055 and s["region_stretch"]["emitter"] < 0.9,
    ),
    # the bots touch (the rear bot's swelling R block reaches the front one's L in the short
    # cycle and shoves it on: docs/swarm.md), the front bot walks forward, and no node enters
    # the other gel
    # feeding x- collapses L, which lets go and is pulled on by M (R holds); washing x- then
    # swells L and M with R fed and free: M pushes the bot forward
    "fuel_bot.toml": ("stride_mean", _fuel_moves_the_bot_on),
    "fuel_walker.toml": ("stride_mean", _fuel_walks_on),
    "swarm_follow_leader.toml": (
        "stride_mean",
        lambda s: (
            s["peak_contact_force"] > 0.0
            and s["bots"][1]["stride_per_cycle"][0] > 0.0
            and s["min_gap"] > -0.05
        ),
    ),
    # they meet and push (the bots start 0.3 apart) and no node enters the other bot
    "swarm_head_on.toml": (
        "peak_contact_force",
        lambda s: s["peak_contact_force"] > 0.0 and s["min_gap"] > -0.05,
    ),
    # the bot pushes the block on (the small bot's rear foot slips back: docs/swarm.md),
    # without entering it
    "swarm_cargo.toml": (
        "cargo_displacement",
        lambda s: (
            s["cargo_displacement"] > 0.0 and s["peak_contact_force"] > 0.0 and s["min_gap"] > -0.05
        ),
    ),
    # one sweep of the band walks every bot forward, the identical bots in step, never
    # within the file's repulsion range of each other (r_c = 1 Δ0)
    "swarm_band.toml": (
        "speed_mean",
        lambda s: (
            s["speed_mean"] > 0.0
            and s["min_gap"] > 1.0
            and min(b["stride_per_cycle"][0] for b in s["bots"]) > 0.1
            and np.ptp([b["stride_per_cycle"][0] for b in s["bots"]]) < 1e-6 * s["stride_mean"]
        ),
    ),
    # the leader walks on; the passive follower is moved through the bridge and moves with it
    # as one (in the short cycle the leader's rear foot, swelling, shoves both back:
    # docs/swarm.md)
    "swarm_bridge.toml": (
        "last_bot_displacement",
        lambda s: (
            abs(s["last_bot_displacement"]) > 0.2
            and abs(s["last_bot_displacement"] - s["cargo_displacement"])
            < 0.1 * abs(s["last_bot_displacement"])
            and s["bots"][0]["stride_mean"] > 0.0
            and s["peak_contact_force"] > 0.0
        ),
    ),
}

# The light band's file is the warm band's with a band of light instead (a lit block is a 30 °C
# block): the same short form and check (one sweep walks every bot on, in step).
SHORT["swarm_light_band.toml"] = [
    item.replace("temperature_fields.0.", "light.sources.0.") for item in SHORT["swarm_band.toml"]
]
HEADLINES["swarm_light_band.toml"] = HEADLINES["swarm_band.toml"]


def test_every_example_has_a_short_form():
    scenarios = {
        p.name for p in EXAMPLES.glob("*.toml") if not p.name.startswith(("sweep", "design"))
    }
    assert scenarios == set(SHORT) == set(HEADLINES)


@pytest.mark.parametrize("name", sorted(SHORT))
@pytest.mark.slow
def test_example_runs_shortened(name, tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["run", str(EXAMPLES / name), "--out", str(out), "--quiet"]
    for item in SHORT[name]:
        argv += ["--set", item]
    code, stdout, stderr = cli(argv, capsys)
    assert code == 0, stderr
    metric, shows_its_header = HEADLINES[name]
    assert stdout.startswith(f"{out}: {metric} = ")
    for file in ("meta.json", "config.resolved.toml", "run.log", "series.h5", "series.xdmf"):
        assert (out / file).is_file(), file
    summary = json.loads((out / "summary.json").read_text())
    assert summary["headline_metric"] == metric and np.isfinite(summary["headline"])
    assert shows_its_header is None or shows_its_header(summary), summary["headline"]
    capped = [step for step in summary["protocol_steps"] if step["reached_cap"]]
    assert summary["status"] == ("not converged" if capped else "complete")
    assert len(summary["warnings"]) >= len(capped)
    stability = summary.get("stability", {}).get("warning")  # steps beyond dt_stable
    assert stderr.count("warning: ") == len(summary["warnings"]) + (stability is not None)
    assert latest_checkpoint(out / CHECKPOINT_DIR) is not None
    resolved = registry.validate_data(
        tomllib.loads((out / "config.resolved.toml").read_text()), "resolved"
    )
    assert resolved == registry.load_scenario(EXAMPLES / name, SHORT[name])
    # with a solution box: what theta(t) did and its figure (docs/chemistry.md)
    assert resolved.chemistry is None or (
        np.isfinite(summary["heating_final"]) and (out / "chemistry.png").is_file()
    )
    if name.startswith("swarm"):
        _check_swarm_outputs(out, resolved)
    else:
        figure = "walk.png" if resolved.scenario.kind == "gelbot" else "stretch.png"
        assert (out / figure).is_file()
    with h5py.File(out / "series.h5", "r") as h5:  # a solution box is the second mesh
        assert ("solution" in h5) == (resolved.chemistry is not None)
        assert resolved.chemistry is None or "reagent" in h5["frames/000000/solution"]


def _check_swarm_outputs(out: Path, resolved) -> None:
    """The swarm's outputs: one ParaView series whose ``gel_id`` cell field gives every
    element its gel (bots first, in file order, then the cargo: as many elements per gel as
    its blocks or box hold), and, with figures on, the per-bot trajectories, the heat map of the contact
    force of every pair against time and the top and side view animation."""
    table = resolved.scenario
    elements = [2 * np.prod(b.end_size) + np.prod(b.middle_size) for b in table.bots]
    elements += [np.prod(box.size) for box in table.cargo]
    with h5py.File(out / "series.h5", "r") as h5:
        gel_id = h5["topology/cell_gel_id"][()]
    assert np.bincount(gel_id).tolist() == [int(n) for n in elements]
    assert 'Name="gel_id"' in (out / "series.xdmf").read_text()
    figures = ("trajectories.png", "contact_forces.png", "swarm.gif")
    assert all((out / f).is_file() == resolved.outputs.figures for f in figures)


@pytest.mark.slow
def test_a_step_stopped_at_its_cap_is_reported(tmp_path, capsys):
    """The free cube cooled for 2 τ0 only (its slowest mode decays in about 2 τ0, so the
    speed is far above 1e-5): status "not converged", the step's record and its warning."""
    out = tmp_path / "run"
    argv = ["run", str(EXAMPLES / "free_cube.toml"), "--out", str(out), "--quiet"]
    for item in [*SHORT["free_cube.toml"][:2], "protocol.steps.1.until_rest.cap=2"]:
        argv += ["--set", item]
    code, stdout, stderr = cli([*argv, "--set", "outputs.figures=false"], capsys)
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "not converged" and "(not converged)" in stdout
    cool = summary["protocol_steps"][1]
    assert cool["reached_cap"] and not cool["at_rest"] and cool["end_speed"] > 1e-5
    warnings = [line for line in stderr.splitlines() if line.startswith("warning: ")]
    assert warnings == [f"warning: {w}" for w in summary["warnings"]]
    assert any(w.startswith("step 'cool' stopped at its cap (2 τ0)") for w in summary["warnings"])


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
    # the shortened equilibrate step stops at its cap; the cooling step is the one compared
    for summary in (explicit, implicit):
        cool = summary["protocol_steps"][-1]
        assert cool["name"] == "cool" and cool["at_rest"] and not cool["reached_cap"], cool
    assert implicit["lam_final"] == pytest.approx(explicit["lam_final"], rel=1e-6)
    assert abs(implicit["relative_difference"]) < 1e-6
    assert implicit["accepted_steps"] < explicit["accepted_steps"]  # large implicit steps


@pytest.mark.slow
def test_a_headline_the_run_does_not_measure_prints_none(tmp_path, capsys):
    """A gel bot held at one temperature (explicit steps, no cycle) has no stride: the run
    completes and says so, rather than failing to print it."""
    out = tmp_path / "run"
    overrides = [
        "plates.gap=5.16",
        "protocol={ steps = [{ temperature = 15, duration = 20 }] }",
        "outputs.figures=false",
        *BOT[:2],
    ]
    argv = ["run", str(EXAMPLES / "gelbot_noloops.toml"), "--out", str(out), "--quiet"]
    code, stdout, stderr = cli([*argv, *[a for o in overrides for a in ("--set", o)]], capsys)
    assert code == 0, stderr
    assert stdout == f"{out}: stride_mean = none (this run does not measure it)\n"
    assert json.loads((out / "summary.json").read_text())["stride_mean"] is None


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
