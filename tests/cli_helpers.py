"""Shared helpers of the CLI tests: run ``gelbots`` in-process through :func:`gelbots.cli.main`,
or as a subprocess that is interrupted once it has written a checkpoint."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from gelbots.cli import main
from gelbots.io import latest_checkpoint, load_checkpoint

#: The console script of this environment.
GELBOTS = Path(sys.executable).with_name("gelbots")


def invoke_cli(monkeypatch, capsys, *argv):
    """Run ``gelbots <argv>``; return (exit code, stdout, stderr).

    A normal return is exit code 0; ``SystemExit`` gives its integer code (None is 0, any
    other payload 1).
    """
    monkeypatch.setattr(sys, "argv", ["gelbots", *argv])
    try:
        main()
        code = 0
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def subprocess_env(cache: Path) -> dict:
    """The environment of a ``gelbots`` subprocess: a JAX compilation cache in ``cache``
    that keeps every program, so that later processes of a test compile less."""
    return os.environ | {
        "JAX_COMPILATION_CACHE_DIR": str(cache),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
    }


def start_gelbots(argv, cache: Path) -> subprocess.Popen:
    """``gelbots <argv>`` started as a subprocess (pipes for stdout and stderr)."""
    return subprocess.Popen(
        [str(GELBOTS), *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=subprocess_env(cache),
    )


def run_gelbots(argv, cache: Path, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """``gelbots <argv>`` run to its end as a subprocess (output captured)."""
    return subprocess.run(
        [str(GELBOTS), *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=subprocess_env(cache),
    )


def wait_for_checkpoint(process: subprocess.Popen, directory: Path, timeout: float = 90.0):
    """Wait until ``directory`` holds a valid checkpoint while ``process`` still runs."""
    deadline = time.monotonic() + timeout
    while latest_checkpoint(directory) is None:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.05)
    assert process.poll() is None, "the run ended before it could be interrupted"


def interrupt_after_checkpoint(process: subprocess.Popen, checkpoints: Path, sig: int) -> None:
    """Send ``sig`` once the run has written a checkpoint into ``checkpoints``, and check the
    stop: a non-zero exit; for SIGTERM exit 143, a message naming --resume and a last
    checkpoint written for the interrupt."""
    wait_for_checkpoint(process, checkpoints)
    process.send_signal(sig)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode != 0
    if sig == signal.SIGTERM:
        assert process.returncode == 128 + signal.SIGTERM, stderr
        assert "stopped: interrupted by SIGTERM" in stderr and "--resume" in stderr
        _, metadata = load_checkpoint(latest_checkpoint(checkpoints))
        assert metadata["reason"] == "interrupted"
