"""The ``swarm`` scenario kind: bad input, the walking gait per bot, one bot = the gelbot
kind, no drift without friction or stimulus (the head-on check, no node entering another gel,
is the swarm_head_on example's in tests/test_cli_run.py).

Small bots (2x2x4 end blocks, a 6x2x2 middle block) and short fixed-duration gait steps keep
each run to seconds of simulated work."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from test_config import assert_file_refused, write

from gelbots import scenario_run
from gelbots.analysis import GelLayout
from gelbots.plotting.swarm import write_swarm_animation
from gelbots.scenarios import registry
from gelbots.scenarios.swarm import bot_trajectories

SMALL = "end_size = [2, 2, 4]\nmiddle_size = [6, 2, 2]\nloop_length = 0\n"


def swarm(bots: list[str], tail: str = "", cargo: str = "") -> str:
    """A swarm file: one [[scenario.bots]] per entry (its own lines after the small design),
    then the rest of the file."""
    text = 'title = "swarm"\n[scenario]\nkind = "swarm"\n'
    for lines in bots:
        text += "[[scenario.bots]]\n" + SMALL + lines + "\n"
    return text + cargo + tail


WALK = '[protocol]\ngait = "walking"\ncycles = 1\n'

BAD = [
    (
        "bots overlap at the start",
        swarm(['name = "a"\nposition = [0, 0]', 'name = "b"\nposition = [5, 1]'], WALK),
        ["scenario.bots.1", "'b' overlaps 'a'"],
    ),
    (
        "a bot taller than the plate gap",
        swarm(['name = "a"'], WALK + "[plates]\ngap = 3\n"),
        ["scenario.bots.0", "'a'", "must fit between the plates"],
    ),
    (
        "a step addresses a missing block",
        swarm(
            ['name = "a"'],
            "[protocol]\n[[protocol.steps]]\ntemperature = 30\nduration = 10\n"
            '[[protocol.steps]]\ntemperatures = { "b.M" = 15 }\nduration = 10\n',
        ),
        ["protocol.steps.1.temperatures.b.M", "unknown region 'b.M'", "'a.M'"],
    ),
    (
        "a band that does not travel",
        swarm(
            ['name = "a"'],
            "[protocol]\n[[protocol.steps]]\ntemperature = 15\nduration = 10\n"
            '[[temperature_fields]]\nkind = "band"\naxis = "x"\nposition = 0\nspeed = 0\n'
            "width = 4\namplitude = 15\n",
        ),
        ["temperature_fields.0.speed", "speed > 0", "0.0"],
    ),
    (
        "a light band that travels towards -x",
        swarm(
            ['name = "a"'],
            "[protocol]\n[[protocol.steps]]\ntemperature = 15\nduration = 10\n"
            '[light]\n[[light.sources]]\nkind = "band"\naxis = "x"\nposition = 0\n'
            "speed = -0.002\nwidth = 4\nintensity = 0.4\n",
        ),
        ["light.sources.0.speed", "speed > 0", "-0.002"],
    ),
    (
        "a bridge names a missing gel",
        swarm(['name = "a"'], WALK, '[[scenario.bridges]]\ngels = ["a", "b"]\n'),
        ["bridges.0.gels", "no bot or cargo 'b'", "'a'"],
    ),
    (
        "bridged faces that do not touch",
        swarm(
            ['name = "a"', 'name = "b"\nposition = [20, 0]'],
            WALK,
            '[[scenario.bridges]]\ngels = ["a", "b"]\nface = "x+"\n',
        ),
        ["scenario.bridges.0", "x+ face of 'a' must touch 'b'", "gap 8.53"],
    ),
    (
        "a cargo temperature under a steps protocol",
        swarm(
            ['name = "a"'],
            "[protocol]\n[[protocol.steps]]\ntemperature = 30\nduration = 10\n",
            '[[scenario.cargo]]\nname = "box"\nposition = [20, 0]\ntemperature = 15\n',
        ),
        ["scenario.cargo.0.temperature", "walking gait"],
    ),
    (
        "duplicate names",
        swarm(['name = "a"'], WALK, '[[scenario.cargo]]\nname = "a"\nposition = [20, 0]\n'),
        ["bots, cargo", "unique"],
    ),
]


@pytest.mark.parametrize("case, text, words", BAD, ids=[c[0] for c in BAD])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_bad_swarm_files_are_refused_in_one_line(command, case, text, words, tmp_path, capsys):
    assert_file_refused(command, write(tmp_path, text), tmp_path, capsys, words)


def test_the_walking_gait_drives_every_walking_bot_mirrored_for_minus_x(tmp_path):
    text = swarm(
        [
            'name = "a"',
            'name = "b"\nposition = [20, 0]\ndirection = "-x"',
            'name = "c"\nposition = [40, 0]\ngait = "none"',
        ],
        WALK,
    )
    cfg = registry.load_scenario(write(tmp_path, text))
    steps = list(cfg.scenario.protocol(cfg).steps())
    first, cool_l, cool_m = steps[0], steps[1], steps[2]
    assert set(first.target_temperatures()) == set(cfg.region_names())  # passive c too
    assert first.target_temperatures()["c.M"] == 30.0
    assert dict(cool_l.step.temperatures) == {"a.L": 15.0, "b.R": 15.0}
    assert dict(cool_m.step.temperatures) == {"a.M": 15.0, "b.M": 15.0}


def test_a_bridge_glues_the_facing_nodes_and_the_glued_pair_does_not_repel(tmp_path):
    """Two small bots end to end, 0.01 apart, glued: the 3 x 5 nodes of the front face of one
    to those of the back face of the other; the world's extra energy (repulsion + glue) is
    zero at the start although the faces are well inside the repulsion range."""
    text = swarm(
        ['name = "a"', 'name = "b"\nposition = [11.477, 0]'],
        WALK,
        '[[scenario.bridges]]\ngels = ["a", "b"]\nface = "x+"\n',
    )
    built = registry.build(registry.load_scenario(write(tmp_path, text)).resolved())
    info = built.info
    assert info.glued == frozenset({(0, 1)}) and info.bonds.first.size == 15
    np.testing.assert_allclose(info.bonds.rest[0], 0.01, atol=2e-3)
    positions = tuple(built.state.positions)
    assert float(built.world.extra_energy(positions)) == pytest.approx(0.0, abs=1e-15)


def _run(tmp_path, text, name="run"):
    """Run a swarm file: its summary, the run's built scenario (kept by ``on_start``: built
    again, it would compile the step again) and its data."""
    cfg = registry.load_scenario(write(tmp_path, text, f"{name}.toml"))
    kept = {}
    result = scenario_run.run_scenario(
        cfg, tmp_path / name, on_start=lambda plan, built: kept.setdefault("built", built)
    )
    return result.summary, kept["built"], registry.run_data(result.outcome)


SHORT_GAIT = (
    '[protocol]\ngait = "walking"\ncycles = 1\nstep_time = 600\nuntil_rest = false\n'
    "[outputs]\nseries_every = 300\nfigures = false\n"
)


@pytest.mark.slow
def test_a_swarm_of_one_bot_walks_exactly_as_the_gelbot_kind(tmp_path):
    design = SMALL.replace("loop_length = 0\n", "")
    gelbot = '[scenario]\nkind = "gelbot"\n' + design + SHORT_GAIT
    one = swarm(['name = "solo"'], SHORT_GAIT).replace("loop_length = 0\n", "")
    alone, _, _ = _run(tmp_path, gelbot, "gelbot")
    summary, _, _ = _run(tmp_path, one, "swarm")
    (bot,) = summary["bots"]
    assert bot["stride_per_cycle"] == alone["stride_per_cycle"] and alone["stride_mean"] > 0.1
    assert summary["stride_mean"] == alone["stride_mean"]


@pytest.mark.slow
def test_without_friction_or_stimulus_change_a_swarm_does_not_drift(tmp_path):
    """Two equal bots 0.2 apart (inside the repulsion range) on frictionless plates at one
    temperature: they push each other apart, equally and oppositely, and their mean position
    stays put."""
    text = swarm(
        ['name = "a"', 'name = "b"\nposition = [11.67, 0]'],
        "[plates]\ngap = 'rule'\nfriction = 0\n"
        "[protocol]\n[[protocol.steps]]\ntemperature = 30\nduration = 400\n"
        "[outputs]\nseries_every = 100\nfigures = false\n",
    )
    summary, built, data = _run(tmp_path, text)
    x = bot_trajectories(built, data)
    assert x[1, -1] - x[0, -1] > x[1, 0] - x[0, 0] + 1e-3  # pushed apart
    np.testing.assert_allclose(x.mean(axis=0), x.mean(axis=0)[0], atol=1e-9)
    assert summary["peak_contact_force"] > 0.0


def test_the_swarm_animation_is_a_gif_of_the_subsampled_frames(tmp_path):
    """Two 3x1x2 boxes, one sliding along +x over 7 frames, capped at 5 frames: a looping GIF
    of 5 distinct frames whose size is a multiple of 16."""
    layout = GelLayout(np.ones((3, 1, 2), bool), np.zeros((3, 1, 2), int), ("box",))
    grid = np.indices((4, 2, 3)).astype(float)
    moving = np.stack([grid + np.array([0.5 * f, 0, 0])[:, None, None, None] for f in range(7)])
    still = np.stack([grid + np.array([0.0, 3.0, 0.0])[:, None, None, None]] * 7)
    path = write_swarm_animation(
        tmp_path / "swarm.gif",
        np.arange(7.0) * 100,
        [moving, still],
        [layout, layout],
        ["a", "b"],
        bottom_z=0.0,
        top_z=2.5,
        max_frames=5,
        width_px=320,
    )
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5
        assert gif.size[0] % 16 == 0 and gif.size[1] % 16 == 0
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB")))
    assert all(np.any(a != b) for a, b in zip(frames, frames[1:], strict=False))
