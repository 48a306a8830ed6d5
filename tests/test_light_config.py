"""[light] in scenario files: the file's sources equal the Python ones, per-step switching,
the series gains Z and light, a run resumes Z exactly, and bad input is one `error:` line with
exit 2 (docs/light.md)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from PIL import Image
from test_config import CUBE, assert_file_refused, assert_one_error_line, cli, write

from gelbots import engine, scenario_run
from gelbots.physics import light as photo
from gelbots.run.loop import protocol_phases
from gelbots.run.signals import RunInterrupted
from gelbots.scenarios import registry
from gelbots.stimuli import profiles
from gelbots.stimuli.light import LIGHT, RegionPattern, Uniform, light_stimulus, photomask

LIT_CUBE = CUBE + "[light]\n"


def _source(text: str) -> str:
    return LIT_CUBE + "[[light.sources]]\n" + text


@pytest.mark.slow
def test_file_sources_equal_the_python_light(tmp_path):
    image = np.array([[0.0, 1.0], [0.5, 1.0]])
    np.save(tmp_path / "mask.npy", image)
    text = (
        CUBE
        + "[light]\nk_light = 0.5\nk_dark = 0.2\nchi_sp = 0.1\nabsorbance = 0.3\n"
        + '[[light.sources]]\nname = "all"\nkind = "uniform"\nintensity = 0.2\n'
        + '[[light.sources]]\nkind = "mask"\nfile = "mask.npy"\nlower = [0, 0]\nupper = [2, 2]\n'
        + '[[light.sources]]\nkind = "band"\naxis = "y"\nposition = 0\nspeed = 0.5\nwidth = 1\n'
        + 'bounds = [0, 2]\nmotion = "repeat"\nintensity = 0.7\nstart = 1\n'
        + '[[light.sources]]\nkind = "spot"\ncentre = [1, 1]\nvelocity = [0.1, 0]\nradius = 0.7\n'
        + '[[light.sources]]\nkind = "regions"\nregions = ["cube"]\nintensity = 0.1\n'
    )
    built = registry.build(registry.load_scenario(write(tmp_path, text)))
    sources = [
        ("all", profiles.timed(Uniform()), 0.2),
        ("source1", profiles.timed(photomask(image, (0, 0), (2, 2))), 1.0),
        (
            "source2",
            profiles.timed(profiles.band("y", 0, 0.5, 1, 1.0, 0, (0, 2), "repeat"), start=1),
            0.7,
        ),
        ("source3", profiles.timed(profiles.spot((1, 1), (0.1, 0), 0.7, 1.0)), 1.0),
        ("source4", profiles.timed(RegionPattern((0,))), 0.1),
    ]
    python = built.world.with_stimulus(
        LIGHT, light_stimulus(sources, photo.PhotoParameters(0.5, 0.2, 0.1, 0.3))
    )
    state = built.state
    states = state.stimulus_state
    for t in (0.0, 1.5, 3.7):
        from_file = engine.environment(built.world, state.positions, t, states)[0]
        from_python = engine.environment(python, state.positions, t, states)[0]
        np.testing.assert_array_equal(from_file[LIGHT], from_python[LIGHT])
    assert built.world.stimuli[LIGHT].source_names == tuple(n for n, _, _ in sources)


def test_sweep_paths_once_back_and_forth_and_repeat():
    times = np.array([0.0, 2.0, 5.0, 7.0, 11.0])
    # from x = 1 at speed 1 between 0 and 4
    np.testing.assert_allclose(profiles.sweep_path(1 + times, 0.0, 4.0, "once"), 1 + times)
    np.testing.assert_allclose(
        profiles.sweep_path(1 + times, 0.0, 4.0, "back-and-forth"), [1, 3, 2, 0, 4]
    )
    np.testing.assert_allclose(profiles.sweep_path(1 + times, 0.0, 4.0, "repeat"), [1, 3, 2, 0, 0])
    spot = profiles.spot((0, 0), (0.0, -2.0), 1.0, bounds=(0, 3), motion="repeat")
    np.testing.assert_allclose(np.asarray(spot.centre(2.0)), [0.0, -1.0])  # 4 mod 3 = 1 along -y


@pytest.mark.slow
def test_steps_switch_light_sources_and_keep_the_others(tmp_path):
    text = (
        CUBE.replace(
            "[protocol]\n[[protocol.steps]]\ntemperatures = { cube = 15 }\nduration = 10\n", ""
        )
        + '[light]\n[[light.sources]]\nname = "a"\nkind = "uniform"\nintensity = 0.3\n'
        + '[[light.sources]]\nname = "b"\nkind = "uniform"\nintensity = 0\n'
        + "[protocol]\n[[protocol.steps]]\ntemperature = 20\nduration = 5\n"
        + "[[protocol.steps]]\ntemperature = 20\nduration = 5\nlight = { b = 0.6 }\n"
        + "[[protocol.steps]]\ntemperature = 20\nduration = 5\nlight = { a = 0 }\n"
    )
    built = registry.build(registry.load_scenario(write(tmp_path, text)))
    phases = protocol_phases(built.world, built.protocol, None).phases
    intensities = [np.asarray(p.world.stimuli[LIGHT].intensities).tolist() for p in phases]
    assert intensities == [[0.3, 0.0], [0.3, 0.6], [0.0, 0.6]]


@pytest.mark.slow
def test_series_holds_z_and_light_and_a_resumed_run_is_exact(tmp_path):
    text = (
        _source('name = "lamp"\nkind = "uniform"\nintensity = 0.5\n').replace(
            "[light]\n", "[light]\nattenuation = false\n"
        )
        + "[outputs]\nseries_every = 2\ncheckpoint_every = 4\nfigures = false\n"
    )
    cfg = registry.load_scenario(write(tmp_path, text))
    whole = scenario_run.run_scenario(cfg, tmp_path / "whole").outcome.state
    with h5py.File(tmp_path / "whole" / "series.h5") as handle:
        names = set()
        handle.visit(names.add)
    assert any(n.endswith("/Z") for n in names) and any(n.endswith("/light") for n in names)
    z = np.asarray(whole.stimulus_state[LIGHT][0])
    rate = photo.K_LIGHT * 0.5 + photo.K_DARK
    z_ss = photo.steady_fraction(0.5, photo.K_LIGHT, photo.K_DARK)
    np.testing.assert_allclose(z, z_ss * (1 - np.exp(-rate * 10.0)), rtol=0, atol=1e-12)

    reached = []
    with pytest.raises(RunInterrupted):
        scenario_run.run_scenario(
            cfg,
            tmp_path / "split",
            sinks=[lambda t, s, o: reached.append(t)],
            stop=lambda: bool(reached) and reached[-1] >= 5.0,
        )
    resumed = scenario_run.resume_scenario(tmp_path / "split").outcome.state
    np.testing.assert_array_equal(resumed.stimulus_state[LIGHT][0], whole.stimulus_state[LIGHT][0])
    np.testing.assert_array_equal(resumed.positions[0], whole.positions[0])


def _write_png(path, array):
    Image.fromarray(np.asarray(array, dtype=np.uint8), mode="L").save(path)


def test_png_masks_are_read_as_greyscale_in_zero_one(tmp_path):
    from gelbots.stimuli.light import load_photomask

    _write_png(tmp_path / "m.png", [[0, 255], [51, 255]])
    np.testing.assert_allclose(load_photomask(tmp_path / "m.png"), [[0, 1], [0.2, 1]])


BAD_LIGHT = [
    ("negative intensity", _source('kind = "uniform"\nintensity = -1\n'), ["intensity"]),
    (
        "zero k_light",
        LIT_CUBE.replace("[light]\n", "[light]\nk_light = 0\n")
        + '[[light.sources]]\nkind = "uniform"\n',
        ["k_light"],
    ),
    (
        "negative k_dark",
        LIT_CUBE.replace("[light]\n", "[light]\nk_dark = -1\n")
        + '[[light.sources]]\nkind = "uniform"\n',
        ["k_dark"],
    ),
    (
        "negative absorbance",
        LIT_CUBE.replace("[light]\n", "[light]\nabsorbance = -0.1\n")
        + '[[light.sources]]\nkind = "uniform"\n',
        ["absorbance"],
    ),
    (
        "zero direction",
        LIT_CUBE.replace("[light]\n", "[light]\ndirection = [0, 0, 0]\n")
        + '[[light.sources]]\nkind = "uniform"\n',
        ["direction", "non-zero"],
    ),
    ("no sources", LIT_CUBE, ["light.sources"]),
    (
        "moving band with speed 0",
        _source('kind = "band"\nwidth = 1\nbounds = [0, 2]\nmotion = "repeat"\n'),
        ["speed other than 0"],
    ),
    (
        "moving spot with speed 0",
        _source('kind = "spot"\ncentre = [0, 0]\nradius = 1\nbounds = [0, 2]\n'),
        ["velocity other than 0"],
    ),
    (
        "band along the light",
        _source('kind = "band"\naxis = "z"\nwidth = 1\n'),
        ["runs along the light"],
    ),
    (
        "unknown region",
        _source('kind = "regions"\nregions = ["tail"]\n'),
        ["unknown region 'tail'"],
    ),
    (
        "mask rectangle",
        _source('kind = "mask"\nfile = "m.npy"\nlower = [0, 0]\nupper = [0, 1]\n'),
        ["must exceed"],
    ),
    (
        "step names an unknown source",
        _source('name = "lamp"\nkind = "uniform"\n').replace(
            "duration = 10\n", "duration = 10\nlight = { torch = 1 }\n"
        ),
        ["protocol.steps.0.light.torch", "unknown light source 'torch'"],
    ),
    (
        "step light without [light]",
        CUBE.replace("duration = 10\n", "duration = 10\nlight = { torch = 1 }\n"),
        ["no [light] table"],
    ),
    (
        "negative step light",
        _source('name = "lamp"\nkind = "uniform"\n').replace(
            "duration = 10\n", "duration = 10\nlight = { lamp = -2 }\n"
        ),
        ["light.lamp"],
    ),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case, text, words", BAD_LIGHT, ids=[b[0] for b in BAD_LIGHT])
def test_bad_light_is_one_line_exit_2(tmp_path, capsys, command, case, text, words):
    path = write(tmp_path, text)
    assert_file_refused(command, path, tmp_path, capsys, words)


@pytest.mark.parametrize(
    "case, prepare, words",
    [
        ("missing mask", lambda d: None, ["does not exist"]),
        ("unreadable mask", lambda d: (d / "m.npy").write_text("hello"), ["cannot read"]),
        ("3-D mask", lambda d: np.save(d / "m.npy", np.zeros((2, 2, 2))), ["2-D"]),
        ("values above 1", lambda d: np.save(d / "m.npy", np.full((2, 2), 3.0)), ["[0, 1]"]),
    ],
)
def test_bad_mask_files_are_one_line_exit_2(tmp_path, capsys, case, prepare, words):
    prepare(tmp_path)
    path = write(
        tmp_path, _source('kind = "mask"\nfile = "m.npy"\nlower = [0, 0]\nupper = [2, 2]\n')
    )
    code, out, err = cli(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"], capsys)
    assert_one_error_line(code, out, err, "error: ", words)
