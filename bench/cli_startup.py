"""Benchmark: how long the command line takes to answer ``--version`` and ``--help``.

    python bench/cli_startup.py [--runs 21] [--baseline /work/main]

Each figure is the median wall time of RUNS fresh interpreters running
``python -m smplmocap.cli --version`` (or ``--help``), for this tree and for a baseline tree
(default: the main worktree beside this one, ``PYTHONPATH=BASELINE``), against the floor an
interpreter costs at all (``python -c pass``). The runs are interleaved (one of each per round),
so that a machine busy with other work slows every column alike. Printed: the CPU, the medians,
the ratio to the baseline and the time above the floor. Target: at most 0.3 s each.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import cpu_name

ROOT = Path(__file__).resolve().parents[1]


def _once(cmd: list[str], env: dict[str, str], cwd: str) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True)  # fmt: skip
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=21, help="interpreters started per figure (median)")
    ap.add_argument("--baseline", type=Path, default=ROOT.parents[1] / "main",
                    help="the tree to compare with (default: /work/main)")  # fmt: skip
    args = ap.parse_args(argv)
    if not (args.baseline / "smplmocap" / "cli.py").is_file():
        ap.error(f"{args.baseline}: no smplmocap tree there (give --baseline)")
    trees = {"this tree": ROOT, "baseline": args.baseline.resolve()}
    env0 = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    cases: dict[tuple[str, str], tuple[list[str], dict[str, str]]] = {
        ("floor", "python -c pass"): ([sys.executable, "-c", "pass"], env0)
    }
    for flag in ("--version", "--help"):
        for label, tree in trees.items():
            cases[(label, flag)] = ([sys.executable, "-m", "smplmocap.cli", flag],
                                    {**env0, "PYTHONPATH": str(tree)})  # fmt: skip
    times: dict[tuple[str, str], list[float]] = {key: [] for key in cases}
    # the working directory is outside both trees: `python -m` puts it first on sys.path
    with tempfile.TemporaryDirectory(prefix="cli_startup_") as cwd:
        for cmd, env in cases.values():  # warm the file cache and the bytecode of both trees
            _once(cmd, env, cwd)
        for _ in range(args.runs):
            for key, (cmd, env) in cases.items():
                times[key].append(_once(cmd, env, cwd))
    med = {key: statistics.median(t) for key, t in times.items()}
    floor = med[("floor", "python -c pass")]
    print(f"CPU: {cpu_name()} ({os.cpu_count()} logical), Python {platform.python_version()}, "
          f"load average {os.getloadavg()[0]:.2f}")  # fmt: skip
    print(f"median of {args.runs} runs, wall time of a fresh interpreter each")
    print(f"  floor (python -c pass):               {floor:6.3f} s")
    for flag in ("--version", "--help"):
        ours, base = med[("this tree", flag)], med[("baseline", flag)]
        print(f"  smplmocap {flag:<9}  this tree {ours:6.3f} s  baseline ({args.baseline}) "
              f"{base:6.3f} s  ratio {base / ours:5.2f}x faster; above the floor "
              f"{ours - floor:6.3f} s vs {base - floor:6.3f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
