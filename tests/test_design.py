"""gelbots design (gelbots.design): spec validation, the variables' overrides, failed designs,
and a tiny study on a small bot that is killed, resumed and replayed."""

import json
import os
import signal
import sqlite3
import subprocess
import time

import pandas as pd
import pytest

from gelbots.design.evaluation import RESULT_FIELDS, Task, anchor_slip, evaluate, gel_volume
from gelbots.design.spec import load_design
from gelbots.design.variables import GAIT_ORDERS, trial_overrides, trial_values
from gelbots.errors import GelbotsInputError
from gelbots.scenarios import registry
from gelbots.sweep import resolved_scenario, scenario_key
from tests.cli_helpers import GELBOTS, run_gelbots, subprocess_env
from tests.test_config import EXAMPLES, assert_one_error_line, cli, write

#: A small bot (2x2x4 end blocks, 6x2x2 middle block with loops), one short cycle.
TINY_BASE = """
[base]
title = "tiny bot"
[base.scenario]
kind = "gelbot"
end_size = [2, 2, 4]
middle_size = [6, 2, 2]
loop_length = 4
loop_blocks = ["M"]
[base.protocol]
gait = "walking"
cycles = 1
step_time = 150
equilibrate_time = 100
until_rest = false
[base.outputs]
figures = false
series_every = 1e9
"""

SPEC = (
    TINY_BASE
    + """
[budget]
evaluations = 2
[variables]
step_time = { low = 100, high = 200 }
cold = { low = 15, high = 20 }
"""
)


def spec_file(tmp_path, variables="step_time = { low = 100, high = 200 }", head="", budget=3):
    text = f"{head}\n{TINY_BASE}\n[budget]\nevaluations = {budget}\n[variables]\n{variables}\n"
    return write(tmp_path, text, "spec.toml")


BAD_SPECS = [
    ("unknown variable", "", "midle_x = { low = 4, high = 8 }", 3, ["midle_x", "middle_x?"]),
    ("empty bounds", "", "middle_x = { low = 6, high = 6 }", 3, ["middle_x", "empty"]),
    ("inverted bounds", "", "step_time = { low = 400, high = 200 }", 3, ["inverted", "400"]),
    ("no bounds", "", "loop_length = { low = 1 }", 3, ["loop_length", "low and high"]),
    ("float bounds of an int", "", "end_x = { low = 1.5, high = 4 }", 3, ["end_x", "integer"]),
    ("bounds of a binary", "", "loops_L = { low = 0, high = 1 }", 3, ["loops_L", "binary"]),
    ("budget 0", "", "step_time = { low = 100, high = 200 }", 0, ["budget.evaluations"]),
    ("budget < 0", "", "step_time = { low = 100, high = 200 }", -2, ["budget.evaluations"]),
    (
        "speed without a duration",
        'objective = "speed"',
        "cold = { low = 15, high = 20 }",
        3,
        ["speed", "step_time"],
    ),
    (
        "a bound the scenario rejects",
        "",
        "phi0 = { low = 0.1, high = 1.5 }",
        3,
        ["variables.phi0.high = 1.5", "phi0"],
    ),
    ("bounds of a choice", "", "gait_order = { low = 0, high = 3 }", 3, ["gait_order", "choice"]),
    (
        "a block's bound the scenario rejects",
        "",
        "phi0_M = { low = 0.1, high = 1.0 }",
        3,
        ["variables.phi0_M.high = 1.0", "block_phi0"],
    ),
    ("no variables", "", "", 3, ["at least one"]),
    ("unknown sampler", 'sampler = "grid"', "cold = { low = 15, high = 20 }", 3, ["sampler"]),
]


@pytest.mark.parametrize(
    "case, head, variables, budget, words", BAD_SPECS, ids=[c[0] for c in BAD_SPECS]
)
def test_bad_spec_is_one_error_line_exit_2(tmp_path, capsys, case, head, variables, budget, words):
    path = spec_file(tmp_path, variables, head, budget)
    code, out, err = cli(["design", str(path), "--out", str(tmp_path / "out")], capsys)
    assert_one_error_line(code, out, err, f"error: {path}", words)
    assert not (tmp_path / "out").exists()


def test_run_and_validate_name_a_design_spec_and_its_command(capsys):
    spec = str(EXAMPLES / "design_stride.toml")
    for command in ("validate", "run"):
        code, out, err = cli([command, spec], capsys)
        assert_one_error_line(
            code, out, err, "error: ", ["is a design spec", f"gelbots design {spec}"]
        )


def test_design_without_optuna_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "optuna", None)
    code, out, err = cli(["design", str(spec_file(tmp_path))], capsys)
    assert_one_error_line(code, out, err, "error: gelbots design", ["gelbots[cluster]", "optuna"])


def test_variables_become_overrides_of_whole_lists():
    cfg = registry.load_scenario(EXAMPLES / "gelbot_loops.toml")
    base = registry.config_dict(cfg)
    values = {
        "middle_x": 16,
        "end_z": 6,
        "end_x": 3,
        "loops_L": True,
        "loops_M": False,
        "loop_length": 2.5,
        "hot": 28,
    }
    assert trial_overrides(values, base) == [
        "scenario.middle_size=[16, 4, 4]",
        "scenario.end_size=[3, 4, 6]",
        'scenario.loop_blocks=["L"]',
        "scenario.loop_length=2.5",
        "protocol.hot=28.0",
    ]
    assert trial_overrides({"time_cool_M": 5000, "time_heat_L": 300.5, "step_time": 900}, base) == [
        'protocol.step_times={ "cool M" = 5000.0, "heat L" = 300.5 }',
        "protocol.step_time=900.0",
    ]
    assert trial_values(["time_heat_M"], base) == {"time_heat_M": 20000.0}  # step_time's
    names = list(values)
    assert trial_values(names, base) == {
        "middle_x": 12,
        "end_z": 8,
        "end_x": 4,
        "loops_L": False,
        "loops_M": True,
        "loop_length": 4.0,
        "hot": 30.0,
    }
    # the base values give back the base scenario
    data = registry.config_dict(cfg)
    same = resolved_scenario(data, trial_overrides(trial_values(names, base), base), "x")
    assert scenario_key(same) == scenario_key(cfg)
    changed = resolved_scenario(data, trial_overrides(values, base), "x")
    assert changed.scenario.middle_size == [16, 4, 4] and changed.scenario.end_size == [3, 4, 6]
    assert changed.scenario.loop_blocks == ["L"] and gel_volume(changed) == 2 * 72 + 256


def test_gait_and_block_variables_become_one_sequence_and_block_tables():
    cfg = registry.load_scenario(EXAMPLES / "gelbot_loops.toml")
    base = registry.config_dict(cfg)
    assert GAIT_ORDERS[3] == ("cool M", "cool R", "heat M", "heat L", "cool L", "heat R")
    values = {"join_heat_L": True, "gait_order": 3, "phi0_M": 0.15, "c0_L": 2e-3}
    overrides = trial_overrides(values, base)
    assert overrides == [
        'protocol.sequence=["cool M", "cool R", "heat M + heat L", "cool L", "heat R"]',
        "scenario.block_phi0={ M = 0.15 }",
        "scenario.block_c0={ L = 0.002 }",
    ]
    reordered = {"gait_order": 3, "join_heat_L": True, "phi0_M": 0.15, "c0_L": 2e-3}
    assert trial_overrides(reordered, base) == overrides  # the variables' order does not matter
    assert trial_values(list(values), base) == {
        "join_heat_L": False,
        "gait_order": 0,
        "phi0_M": 0.2,
        "c0_L": 1e-3,
    }
    changed = resolved_scenario(base, overrides, "x")
    assert trial_values(list(values), registry.config_dict(changed)) == values
    slabs = {"loops_M_2": False, "loops_R": True, "loops_R_4": False}
    assert trial_overrides(slabs, base) == [
        "scenario.loop_slabs={ M = [true, false, true, true], R = [true, true, true, false] }",
        'scenario.loop_blocks=["M", "R"]',
    ]
    assert trial_values(list(slabs), base) == {
        "loops_M_2": True,
        "loops_R": False,
        "loops_R_4": True,
    }
    assert [dict(s.temperatures) for s in changed.resolved_protocol().to_protocol("LMR").cycle][
        2
    ] == {"M": 30.0, "L": 30.0}
    bot = changed.scenario.design(changed.resolved_protocol(), changed.plates, "shared-end-to-end")
    assert [bot.material(b).phi0 for b in "LMR"] == [0.2, 0.15, 0.2]
    assert [bot.material(b).c0 for b in "LMR"] == [2e-3, 1e-3, 1e-3]
    # joining "cool R" to "cool M" too leaves a valid gait; joining "heat M" to "cool R" as
    # well switches M twice in one step: a scenario the builders reject (an infeasible trial)
    both = trial_overrides({**values, "join_cool_R": True}, base)
    assert both[0] == 'protocol.sequence=["cool M + cool R", "heat M + heat L", "cool L", "heat R"]'
    bad = trial_overrides({**values, "join_cool_R": True, "join_heat_M": True}, base)
    with pytest.raises(GelbotsInputError, match="switches one block twice"):
        resolved_scenario(base, bad, "x")


def test_anchor_slip_is_the_largest_slide_of_an_anchored_end_block():
    steps = [  # cool M: L anchored (cold, not switched); R hot
        {
            "label": "cool M",
            "temperatures": {"L": 15.0, "M": 15.0, "R": 30.0},
            "block_dx": {"L": -0.02, "M": 1.0, "R": 2.0},
        },
        # heat L: L switched (free), R cold and anchored
        {
            "label": "heat L",
            "temperatures": {"L": 30.0, "M": 15.0, "R": 15.0},
            "block_dx": {"L": 0.5, "M": 0.1, "R": -0.07},
        },
    ]
    assert anchor_slip({"steps": steps}, 15.0) == pytest.approx(0.07)
    together = {  # L and R both switched by the step: neither is anchored through it
        "label": "cool L + heat R + cool M",
        "temperatures": {"L": 15.0, "M": 15.0, "R": 30.0},
        "block_dx": {"L": -0.9, "M": 1.0, "R": 2.0},
    }
    assert anchor_slip({"steps": [*steps, together]}, 15.0) == pytest.approx(0.07)
    assert anchor_slip({"steps": []}, 15.0) == 0.0


def _task(tmp_path, overrides=(), volume_tolerance=None, base_volume=56.0):
    design = load_design(spec_file(tmp_path), tmp_path / "study")
    cfg = resolved_scenario(design.base, list(overrides), design.source)
    return Task(
        number=0,
        base=design.base,
        source=design.source,
        overrides=tuple(overrides),
        run_dir=tmp_path / "trial",
        key=scenario_key(cfg),
        base_volume=base_volume,
        volume_tolerance=volume_tolerance,
        max_slip=None,
        max_stretch=None,
        plates_held=False,
        converged=False,
    )


def test_a_design_outside_the_volume_is_infeasible_without_a_run(tmp_path):
    result = evaluate(_task(tmp_path, ["scenario.middle_size=[12, 2, 2]"], 0.1))
    assert set(result) == {"number", *RESULT_FIELDS}  # what the study keeps and tabulates
    assert not result["feasible"] and result["volume"] == 2 * 16 + 48
    assert "gel volume 80" in result["failure"] and "[50.4, 61.6]" in result["failure"]
    assert not (tmp_path / "trial").exists()


@pytest.mark.slow
def test_a_design_that_cannot_run_is_infeasible_with_its_reason(tmp_path):
    result = evaluate(_task(tmp_path, ["plates.gap=2.0"]))  # squeezed flat: guard at the start
    assert not result["feasible"] and result["failure"].startswith("run failed: StepFailure")
    assert "initial configuration is invalid" in result["failure"]


def _complete_trials(db) -> int:
    try:
        with sqlite3.connect(db) as connection:
            rows = connection.execute("select count(*) from trials where state = 'COMPLETE'")
            return rows.fetchone()[0]
    except sqlite3.Error:
        return 0


@pytest.mark.slow
def test_study_killed_resumes_without_repeating_and_best_replays(tmp_path):
    spec = write(tmp_path, SPEC, "spec.toml")
    out = tmp_path / "study"
    cache = tmp_path / "cache"
    argv = [str(GELBOTS), "design", str(spec), "--out", str(out), "--workers", "1"]
    process = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=subprocess_env(cache),
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while _complete_trials(out / "study.db") < 1:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no evaluation finished"
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)  # the command and its dask workers
    process.communicate()
    first = sorted((out / "evaluations").glob("trial_*/summary.json"))
    stamps = {p: p.stat().st_mtime_ns for p in first}

    done = run_gelbots(["design", str(spec), "--out", str(out), "--workers", "1"], cache, 300)
    assert done.returncode == 0, done.stderr
    assert "2 evaluations" in done.stdout and "best: trial" in done.stdout
    for path, stamp in stamps.items():  # finished evaluations are not run again
        assert path.stat().st_mtime_ns == stamp
    table = pd.read_csv(out / "evaluations.csv")
    complete = table[table["state"] == "complete"]
    assert len(complete) == 2 and complete["feasible"].all()
    assert bool(complete.iloc[0]["baseline"]) and complete.iloc[0]["step_time"] == 150
    assert complete["run_dir"].is_unique  # each finished evaluation ran once
    assert set(table["state"]) <= {"complete", "interrupted"}
    assert (table["state"] == "interrupted").sum() <= 1
    parquet = pd.read_parquet(out / "evaluations.parquet")
    assert list(parquet["trial"]) == list(table["trial"])
    assert parquet["stride"].fillna(0).tolist() == pytest.approx(table["stride"].fillna(0).tolist())

    best = complete.loc[complete["stride"].idxmax()]
    replay = run_gelbots(
        ["run", str(out / "best.toml"), "--out", str(tmp_path / "replay"), "--quiet"], cache
    )
    assert replay.returncode == 0, replay.stderr
    summary = json.loads((tmp_path / "replay" / "summary.json").read_text())
    assert summary["stride_mean"] == pytest.approx(best["stride"], rel=1e-9)
    assert (out / "history.png").stat().st_size > 0 and (out / "parallel.png").exists()


@pytest.fixture(scope="module")
def scheduler():
    """One local dask cluster (one worker process) for this module's in-process studies,
    started without a JAX cache in its environment (the studies give the workers theirs)."""
    from dask.distributed import LocalCluster

    with pytest.MonkeyPatch.context() as patch:
        patch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
        cluster = LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        )
    with cluster:
        yield cluster.scheduler_address


@pytest.mark.slow
def test_a_study_leaves_the_caller_alone_and_scores_broken_constraints(tmp_path, scheduler):
    import jax

    from gelbots.design import run_design

    cache_setting = jax.config.jax_compilation_cache_dir
    environment = dict(os.environ)
    head = "[constraints]\nmax_stretch = 1.0\nplates_held = true\n"
    spec = spec_file(tmp_path, "join_heat_L = {}\ngait_order = {}", budget=2)
    spec.write_text(spec.read_text().replace("[budget]", head + "[budget]"))
    result = run_design(spec, out=tmp_path / "study", scheduler=scheduler)
    assert dict(os.environ) == environment  # nothing set in the calling process
    assert jax.config.jax_compilation_cache_dir == cache_setting
    assert any((tmp_path / "study" / "jax-cache").iterdir())  # but the worker has the cache
    table = result.table
    assert len(table) == 2 and not table["feasible"].any() and result.best is None
    base = table.iloc[0]
    assert base["baseline"] and base["plates_held"] == True  # noqa: E712
    assert base["stretch"] > 1.2 and base["slip"] >= 0  # the swollen gel is stretched
    assert base["failure"] == f"element stretch {base['stretch']:.3g} > 1"
    assert base["join_heat_L"] == False and base["gait_order"] == 0  # noqa: E712


#: Design examples: (objective column, the base bot's value in the file's header).
DESIGN_EXAMPLES = {
    "design_stride.toml": ("stride", 7.16),
    "design_speed.toml": ("speed", 1.72),
    "design_speed_gel.toml": ("speed", 3.43),
}


def test_every_design_example_is_checked():
    assert {p.name for p in EXAMPLES.glob("design*.toml")} == set(DESIGN_EXAMPLES)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DESIGN_EXAMPLES))
def test_design_example_reduced_to_its_baseline_gives_its_headline(
    name, tmp_path, capsys, scheduler
):
    objective, headline = DESIGN_EXAMPLES[name]
    out = tmp_path / "study"
    argv = ["design", str(EXAMPLES / name), "--out", str(out), "--budget", "1", "--quiet"]
    code, stdout, err = cli([*argv, "--scheduler", scheduler], capsys)
    assert code == 0, err
    assert "1 evaluations (1 run now, 1 feasible)" in stdout
    row = pd.read_csv(out / "evaluations.csv").iloc[0]
    assert row["baseline"] and row["feasible"]
    assert row[objective] == pytest.approx(headline, abs=0.005)
    assert (out / "best.toml").exists()
