"""Benchmark: ``convert --batch`` on a Dask cluster against the local pool, same tree, same run.

    PYTHONPATH=. python bench/cluster_batch.py [--copies 5] [--runs 3] [--memory-trials 0]

The tree: every shared CMU trial and BVH file (../shared/data), copied ``--copies`` times
(11 trials a copy). Each run is the command a user types, timed from its start (a subprocess):

- local: ``smplmocap convert --batch TREE -o OUT -j 2``;
- dask:  ``smplmocap convert --batch TREE -o OUT --scheduler-file F`` against a real
  ``dask scheduler`` and two one-thread ``dask worker`` processes (with their nannies, as
  ``dask worker`` starts by default) on 127.0.0.1, started once before the runs.

Runs alternate (local, dask, local, ...) so that background load hits both alike; best of
``--runs`` each, all runs printed. The first dask run pays the workers' imports (their first
trial); it is printed apart. Also printed: trials/s, the overhead per trial (wall time of dask
minus local, over the trials), the client's peak memory (its ``ru_maxrss``), the bytes of input
and output per trial and the model bytes per worker.

``--memory-trials N`` also converts a tree of N trials (copies of 09_06, the shortest CMU trial)
through the cluster and prints the client's peak memory, against a tree of N / 10 trials: what
a 100,000-clip tree costs the client beyond the bounded number of trials in flight.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT / "bench"))

from _common import cpu_name

CMU = [
    ("02", "walk.asf", "02_01.amc"),
    ("07", "07-walk.asf", "07_05-walk.amc"),
    ("09", "09-run.asf", "09_06-run.amc"),
    ("131", "131-dance.asf", "131_04-dance.amc"),
    ("135", "135-martialArts.asf", "135_06-martialArts.amc"),
]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def make_tree(root: Path, copies: int) -> int:
    """Copies of the shared trials: ``root/cK/SS/...`` and ``root/cK/bvh/...``; returns the count."""
    n = 0
    for k in range(copies):
        for subject, asf, amc in CMU:
            d = root / f"c{k}" / subject
            d.mkdir(parents=True)
            shutil.copy(SHARED / "cmu" / subject / asf, d / asf)
            shutil.copy(SHARED / "cmu" / subject / amc, d / amc)
            n += 1
        d = root / f"c{k}" / "bvh"
        d.mkdir(parents=True)
        for bvh in sorted((SHARED / "bvh").glob("*.bvh")):
            shutil.copy(bvh, d / bvh.name)
            n += 1
    return n


def make_small_tree(root: Path, trials: int) -> None:
    """``trials`` copies of 09_06 (141 frames), 100 to a folder, each folder with its ASF."""
    for i in range(trials):
        d = root / f"s{i // 100:04d}"
        if not d.is_dir():
            d.mkdir(parents=True)
            shutil.copy(SHARED / "cmu" / "09" / "09-run.asf", d / "09.asf")
        shutil.copy(SHARED / "cmu" / "09" / "09_06-run.amc", d / f"09_{i:06d}.amc")


def proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) a running process has used so far (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def timed(cmd: list[str]) -> tuple[float, float, float]:
    """(wall seconds from the start, peak RSS in MB, CPU seconds) of one command."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err[-2000:]}")
    return dt, usage.ru_maxrss / 1024, usage.ru_utime + usage.ru_stime


class DaskCluster:
    def __init__(self, base: Path, workers: int = 2) -> None:
        self.file = base / "scheduler.json"
        self.procs = []
        log = open(base / "dask.log", "wb")  # noqa: SIM115
        self.procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(self.file)],
            env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True))  # fmt: skip
        while not self.file.is_file():
            time.sleep(0.05)
        time.sleep(0.5)
        for i in range(workers):
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(self.file),
                 "--host", "127.0.0.1", "--nthreads", "1", "--no-dashboard",
                 "--local-directory", str(base / f"w{i}")],
                env=_env(), stdout=log, stderr=subprocess.STDOUT, start_new_session=True))  # fmt: skip
        from distributed import Client

        with Client(json.loads(self.file.read_text())["address"], timeout=60) as c:
            c.wait_for_workers(workers, timeout=120)

    def stop(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--copies", type=int, default=5, help="copies of the 11 shared trials (default 5: 55)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--memory-trials", type=int, default=0, help="also measure the client on N small trials")
    args = ap.parse_args()
    if not SHARED.is_dir():
        raise SystemExit(f"needs the shared data at {SHARED}")
    import numpy

    from smplmocap import __version__

    tmp = Path(tempfile.mkdtemp(prefix="smplmocap-cluster-bench-"))
    try:
        tree = tmp / "tree"
        n = make_tree(tree, args.copies)
        files = [p for p in tree.rglob("*") if p.suffix in (".amc", ".bvh")]
        in_bytes = sum(p.stat().st_size for p in files) + sum(
            (p.parent / a).stat().st_size for p in files if p.suffix == ".amc"
            for a in [next(x.name for x in p.parent.iterdir() if x.suffix == ".asf")])  # fmt: skip
        print(f"CPU: {cpu_name()}; {os.cpu_count()} CPUs; Python {sys.version.split()[0]}, NumPy "
              f"{numpy.__version__}, smplmocap {__version__}")  # fmt: skip
        import distributed

        print(f"distributed {distributed.__version__}; tree: {n} trials ({args.copies} copies of "
              f"the 11 shared CMU and BVH trials); load average {os.getloadavg()[0]:.2f}\n")  # fmt: skip
        cluster = DaskCluster(tmp)
        s0 = proc_cpu(cluster.procs[0].pid)
        time.sleep(5)
        idle = (proc_cpu(cluster.procs[0].pid) - s0) / 5  # the scheduler's own ticking, per second
        base = [sys.executable, "-m", "smplmocap", "convert", "--batch", str(tree), "--no-progress"]
        times: dict[str, list[float]] = {"local": [], "dask": []}
        rss: dict[str, list[float]] = {"local": [], "dask": []}
        cpu: dict[str, list[float]] = {"client": [], "scheduler": []}
        out_bytes = 0
        try:
            for r in range(args.runs + 1):  # run 0 of dask: the workers' first trials (imports)
                for kind in ("local", "dask"):
                    if kind == "local" and r == 0:
                        continue
                    out = tmp / f"out-{kind}-{r}"
                    extra = ["-j", "2"] if kind == "local" else ["--scheduler-file", str(cluster.file)]
                    s0 = proc_cpu(cluster.procs[0].pid)
                    dt, mb, c = timed(base + ["-o", str(out)] + extra)
                    if kind == "dask" and r > 0:
                        cpu["client"].append(c)
                        cpu["scheduler"].append(proc_cpu(cluster.procs[0].pid) - s0 - idle * dt)
                    if kind == "dask" and r == 0:
                        cold = dt
                        out_bytes = sum(p.stat().st_size for p in out.rglob("*.npz"))
                    else:
                        times[kind].append(dt)
                        rss[kind].append(mb)
                    shutil.rmtree(out)
            loc, dsk = min(times["local"]), min(times["dask"])
            print(f"| {n} trials, best of {args.runs} | wall s | trials/s | client peak RSS MB |")
            print("|---|---|---|---|")
            print(f"| local pool `-j 2` | {loc:.2f} | {n / loc:.2f} | {max(rss['local']):.0f} (largest process) |")
            print(f"| dask: scheduler + 2 one-thread workers | {dsk:.2f} | {n / dsk:.2f} | {max(rss['dask']):.0f} |")
            print(f"\ndask / local wall time: {dsk / loc:.2f}x (goal <= 1.3x); overhead per trial "
                  f"{(dsk - loc) / n * 1000:+.1f} ms")  # fmt: skip
            print(f"first dask run (the workers' imports in their first trials): {cold:.2f} s")
            print(f"all runs, s: local {[round(x, 2) for x in times['local']]}, dask "
                  f"{[round(x, 2) for x in times['dask']]}; load average now {os.getloadavg()[0]:.2f}")  # fmt: skip
            print(f"bytes per trial: {in_bytes / n / 1024:.0f} KiB of input (AMC + its ASF, or the BVH) "
                  f"client -> scheduler -> worker, {out_bytes / n / 1024:.0f} KiB of .npz back; "
                  "model per worker: 0 (the bundled stand-in; -m FILE: the file's size, once)")  # fmt: skip
            import statistics

            c_cli = statistics.median(cpu["client"]) / n
            c_sch = statistics.median(cpu["scheduler"]) / n
            print(f"scheduler CPU when idle: {idle * 1000:.0f} ms/s (subtracted below)")
            print(f"CPU per trial (median): client {c_cli * 1000:.1f} ms (start-up included), scheduler "
                  f"{c_sch * 1000:.1f} ms: ceilings of {1 / c_cli:.0f} and {1 / c_sch:.0f} trials/s")  # fmt: skip
            if args.memory_trials:
                marks = []
                for count in (max(1, args.memory_trials // 10), args.memory_trials):
                    small, small_out = tmp / f"small-{count}", tmp / f"small-out-{count}"
                    make_small_tree(small, count)
                    s0 = proc_cpu(cluster.procs[0].pid)
                    dt, mb, c = timed(base[:5] + [str(small), "--no-progress", "-o", str(small_out),
                                                 "--scheduler-file", str(cluster.file)])  # fmt: skip
                    marks.append((count, c, proc_cpu(cluster.procs[0].pid) - s0 - idle * dt))
                    print(f"client peak RSS, {count} trials (09_06 copies): {mb:.0f} MB ({dt:.1f} s, "
                          f"{count / dt:.1f} trials/s)")  # fmt: skip
                    shutil.rmtree(small)
                    shutil.rmtree(small_out)
                (n0, c0, s0), (n1, c1, s1) = marks
                dc, ds = (c1 - c0) / (n1 - n0), (s1 - s0) / (n1 - n0)
                print(f"marginal CPU per trial (09_06, 141 frames, 108 KiB): client {dc * 1000:.1f} ms, "
                      f"scheduler {ds * 1000:.1f} ms: ceilings of {1 / dc:.0f} and {1 / ds:.0f} trials/s")  # fmt: skip
        finally:
            cluster.stop()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
