"""[[temperature_fields]] in scenario files: the file's fields equal the Python ones, and bad
input for every key is one `error:` line with exit 2."""

from __future__ import annotations

import numpy as np
import pytest
from test_config import CUBE, assert_file_refused, assert_one_error_line, cli, write

from gelbots import engine
from gelbots.scenarios import registry
from gelbots.stimuli import profiles


def _field(text: str) -> str:
    return CUBE + "[[temperature_fields]]\n" + text


@pytest.mark.slow
def test_file_fields_equal_the_python_profiles(tmp_path):
    values = np.arange(8.0).reshape(2, 2, 2)
    np.save(tmp_path / "offsets.npy", values)
    text = (
        _field('kind = "gradient"\ngradient = [1, 0, 0.5]\norigin = [0, 1, 0]\n')
        + '[[temperature_fields]]\nkind = "band"\naxis = "y"\nposition = 0.5\nspeed = 0.1\n'
        + "width = 1.5\namplitude = 4\nedge = 0.2\nbounds = [0, 3]\nstart = 2\nramp = 1\n"
        + 'motion = "repeat"\n'
        + '[[temperature_fields]]\nkind = "spot"\ncentre = [1, 1]\nradius = 0.8\namplitude = -3\n'
        + 'velocity = [0.1, 0]\nbounds = [0, 3]\nmotion = "repeat"\n'
        + '[[temperature_fields]]\nkind = "array"\nfile = "offsets.npy"\nstop = 50\n'
    )
    built = registry.build(registry.load_scenario(write(tmp_path, text)))
    expected = [
        profiles.timed(profiles.gradient([1, 0, 0.5], [0, 1, 0])),
        profiles.timed(
            profiles.band("y", 0.5, 0.1, 1.5, 4.0, 0.2, (0, 3), "repeat"), start=2, ramp=1
        ),
        profiles.timed(profiles.spot((1, 1), (0.1, 0), 0.8, -3.0, 0.0, (0, 3), "repeat")),
        profiles.timed(profiles.element_array([values], [(2, 2, 2)]), stop=50),
    ]
    python = built.world.with_stimulus(
        "temperature", built.world.temperature.with_profiles(expected)
    )
    state = built.state
    for t in (0.0, 2.5, 10.0, 25.0, 40.0, 60.0):  # at 25 and 40 "repeat" has wrapped around
        from_file = engine.environment(built.world, state.positions, t, {})[0]["temperature"]
        from_python = engine.environment(python, state.positions, t, {})[0]["temperature"]
        np.testing.assert_array_equal(from_file, from_python)
    # the relative file is resolved against the scenario file's folder
    assert built.world.temperature.profiles[3].profile.arrays[0].tolist() == values.tolist()


BAD_FIELDS = [
    ("unknown kind", 'kind = "wave"\n', ["temperature_fields.0", "'wave'", "'gradient'"]),
    ("no kind", "gradient = [1, 0, 0]\n", ["temperature_fields.0", "kind"]),
    ("short gradient", 'kind = "gradient"\ngradient = [1, 0]\n', ["gradient"]),
    ("zero width", 'kind = "band"\nwidth = 0\namplitude = 5\n', ["width", "greater than 0"]),
    ("bad axis", 'kind = "band"\naxis = "w"\nwidth = 1\namplitude = 5\n', ["axis", "'w'"]),
    (
        "reversed bounds",
        'kind = "band"\nwidth = 1\namplitude = 5\nbounds = [3, 1]\n',
        ["bounds", "[lower, upper]"],
    ),
    ("negative radius", 'kind = "spot"\ncentre = [0, 0]\nradius = -1\namplitude = 1\n', ["radius"]),
    (
        "stop before start",
        'kind = "gradient"\ngradient = [1, 0, 0]\nstart = 5\nstop = 5\n',
        ["stop", "later than start"],
    ),
    ("negative ramp", 'kind = "gradient"\ngradient = [1, 0, 0]\nramp = -1\n', ["ramp"]),
    (
        "misspelt key",
        'kind = "band"\nwidth = 1\namplitud = 5\n',
        ["temperature_fields.0", "'amplitud'"],
    ),
    ("text for a number", 'kind = "band"\nwidth = "wide"\namplitude = 5\n', ["width"]),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case, text, words", BAD_FIELDS, ids=[b[0] for b in BAD_FIELDS])
def test_bad_fields_are_one_line_exit_2(tmp_path, capsys, command, case, text, words):
    path = write(tmp_path, _field(text))
    assert_file_refused(command, path, tmp_path, capsys, words)


@pytest.mark.parametrize(
    "case, prepare, words",
    [
        ("missing file", lambda d: None, ["does not exist"]),
        ("wrong shape", lambda d: np.save(d / "f.npy", np.zeros((3, 2, 2))), ["shape (3, 2, 2)"]),
        ("not numbers", lambda d: (d / "f.npy").write_text("hello"), ["cannot read"]),
    ],
)
def test_bad_array_files_are_one_line_exit_2(tmp_path, capsys, case, prepare, words):
    prepare(tmp_path)
    path = write(tmp_path, _field('kind = "array"\nfile = "f.npy"\n'))
    code, out, err = cli(["run", str(path), "--out", str(tmp_path / "run"), "--quiet"], capsys)
    assert_one_error_line(code, out, err, "error: ", words)
