"""Progress lines of long runs (gelbots.run.progress): the fraction and ETA of a run of
several phases, the cadence, the lines on stderr when the command line's output is not a
terminal, and the Python API's opt-in through logging at INFO."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest
from cli_helpers import invoke_cli
from test_config import CUBE

from gelbots.run import progress
from gelbots.run.progress import PROGRESS_LOGGER, ProgressLog, format_duration


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_fraction_and_eta_over_phases(caplog):
    clock = FakeClock()
    log = ProgressLog("run", [100.0, 300.0], every_s=5.0, clock=clock)
    log(0.0, None, {})  # the start: 0 % done
    assert log.fraction(50.0) == pytest.approx(0.25)  # half of phase 1 of 2
    clock.now += 10.0
    with caplog.at_level(logging.INFO, logger=PROGRESS_LOGGER):
        log(50.0, None, {})
    # 25 % in 10 s: 75 % left takes 30 s
    assert caplog.messages == ["run: t = 50 tau0, step 1/2, 25 % done, 10 s elapsed, ETA 30 s"]
    log.step_end(SimpleNamespace(index=0, t_end=60.0), None)  # phase 1 ended early at rest
    assert log.fraction(60.0) == pytest.approx(0.5)
    assert log.fraction(210.0) == pytest.approx(0.75)  # half of the 300 tau0 of phase 2
    assert log.fraction(1e9) == pytest.approx(1.0)


def test_lines_come_every_few_seconds_and_resume_counts_from_its_start(caplog):
    clock = FakeClock()
    log = ProgressLog("r", [100.0, 100.0], phase=1, phase_start=200.0, every_s=5.0, clock=clock)
    with caplog.at_level(logging.INFO, logger=PROGRESS_LOGGER):
        log(200.0, None, {})  # resumed half way: 50 %
        for t in (210.0, 220.0, 230.0):
            clock.now += 2.0
            log(t, None, {})
    # one line at 6 s, none at 2 and 4 s: 30 of the 100 tau0 of phase 2 is 65 % of the run,
    # 15 % of it in 6 s since the resume, so the 35 % left take 14 s
    assert caplog.messages == ["r: t = 230 tau0, step 2/2, 65 % done, 6 s elapsed, ETA 14 s"]


def test_format_duration():
    assert [format_duration(s) for s in (4.2, 75, 7300, float("inf"))] == [
        "4 s",
        "1 min 15 s",
        "2 h 01 min",
        "?",
    ]


def test_run_prints_progress_lines_when_output_is_not_a_terminal(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(progress, "LOG_EVERY_S", 0.0)  # a line after every observation
    (tmp_path / "cube.toml").write_text(CUBE, encoding="utf-8")
    code, out, err = invoke_cli(
        monkeypatch, capsys, "run", str(tmp_path / "cube.toml"), "--out", str(tmp_path / "r")
    )
    assert code == 0, err
    lines = [line for line in err.splitlines() if " tau0, step 1/1, " in line]
    assert lines and "% done" in lines[-1] and "ETA" in lines[-1]
    assert str(tmp_path / "r") in lines[-1]
    assert not logging.getLogger(PROGRESS_LOGGER).handlers  # removed after the command


def test_the_python_api_logs_progress_at_info(tmp_path, monkeypatch, caplog):
    from gelbots import scenario_run
    from gelbots.scenarios import registry

    monkeypatch.setattr(progress, "LOG_EVERY_S", 0.0)
    (tmp_path / "cube.toml").write_text(CUBE, encoding="utf-8")
    cfg = registry.load_scenario(tmp_path / "cube.toml", ())
    with caplog.at_level(logging.INFO, logger=PROGRESS_LOGGER):
        scenario_run.run_scenario(cfg, tmp_path / "api", False)
    assert any("% done" in m and "ETA" in m for m in caplog.messages)
