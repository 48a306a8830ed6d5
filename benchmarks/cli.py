"""Benchmark of the command line's start-up: wall time of ``gelbots --help``, ``gelbots CMD
--help``, ``gelbots --version`` and ``gelbots examples`` in a fresh interpreter each.

Every command runs ``--repeat`` times (``python -c "from gelbots.cli import main; main()" ...``,
the console script's entry point, with the package of ``--src`` first on the path, so that an
older checkout can be timed the same way; a command it lacks shows "n/a"); the table gives the
median and the fastest run, and ``import jax`` alone for comparison (the help must not pay
for it). Target: every ``--help`` under 1 s on a quiet machine. Prints the table with the load
averages before and after and, last, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

TARGET_S = 1.0
COMMANDS = (
    ("--help",),
    ("walk", "--help"),
    ("run", "--help"),
    ("sweep", "--help"),
    ("swell-cube", "--help"),
    ("--version",),
    ("examples",),
)


ENTRY = "from gelbots.cli import main; main()"


def wall_times(argv: list[str], src: Path, repeat: int) -> list[float] | None:
    """Seconds of ``repeat`` runs of ``argv`` (a Python command line) with ``src`` on the path;
    None if it fails."""
    env = os.environ | {"PYTHONPATH": str(src)}
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        done = subprocess.run(argv, env=env, capture_output=True, text=True)
        times.append(time.perf_counter() - start)
        if done.returncode != 0:
            return None
    return times


def main() -> None:
    """Parse the options, time every command, print the table and the JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--src",
        type=Path,
        default=Path(__file__).resolve().parents[1] / "src",
        help="Directory holding the gelbots package to time (default: this checkout's src).",
    )
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    rows = {}
    for command in COMMANDS:
        times = wall_times([sys.executable, "-c", ENTRY, *command], args.src, args.repeat)
        rows["gelbots " + " ".join(command)] = times
    rows["python -c 'import jax' (reference)"] = wall_times(
        [sys.executable, "-c", "import jax"], args.src, args.repeat
    )
    load_after = os.getloadavg()[0]
    print(f"{'command':<40} {'median s':>9} {'fastest s':>10}")
    for name, times in rows.items():
        if times is None:
            print(f"{name:<40} {'n/a':>9} {'n/a':>10}")
        else:
            print(f"{name:<40} {statistics.median(times):>9.3f} {min(times):>10.3f}")
    helps = [statistics.median(t) for name, t in rows.items() if t and name.endswith("--help")]
    print(
        f"slowest --help (median) {max(helps):.3f} s; target < {TARGET_S:g} s; "
        f"load average {load_before:.2f} before, {load_after:.2f} after; {os.cpu_count()} CPUs"
    )
    result = {
        "benchmark": "cli",
        "src": str(args.src),
        "repeat": args.repeat,
        "median_s": {name: t and statistics.median(t) for name, t in rows.items()},
        "fastest_s": {name: t and min(t) for name, t in rows.items()},
        "slowest_help_median_s": max(helps),
        "target_s": TARGET_S,
        "load_average_1min": [load_before, load_after],
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
