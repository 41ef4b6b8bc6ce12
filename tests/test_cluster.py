"""``convert --batch --scheduler``: a real ``dask scheduler`` and ``dask worker`` processes on
127.0.0.1, as a user starts them, with workers that cannot see the inputs, the model or the outputs.

The workers run in a mount namespace of their own (``unshare --mount``) with a tmpfs over the
folder that holds every input, model and output of these tests, so that a worker reading a path
of the client's would fail. Every output is compared byte for byte with the local batch's.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT, SHARED_DATA, missing_tool, require_module, require_program

from smplmocap.cli import main
from smplmocap.samples import data_dir

distributed = require_module("distributed", "pip install 'smplmocap[cluster]'")

HOLD_NAME = "held_trial"  # trials whose output name contains this are held once (the test hook)
KILLER_NAME = "killer_trial"  # and this kills its worker, every time


def _unshare() -> list[str] | None:
    """The command prefix that gives a process a mount namespace of its own in which it may mount
    a tmpfs: ``unshare --mount`` (root), else through a user namespace; None when neither works."""
    unshare = require_program("unshare", "util-linux; the workers run in a mount namespace")
    for prefix in ([unshare, "--mount"], [unshare, "--user", "--map-root-user", "--mount"]):
        try:
            probe = subprocess.run(prefix + ["sh", "-c", "mount -t tmpfs none /mnt"],
                                   check=False, capture_output=True, timeout=30)  # fmt: skip
        except (OSError, subprocess.TimeoutExpired):
            continue
        if probe.returncode == 0:
            return prefix
    return None


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), **extra)
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    return env


class Cluster:
    """``dask scheduler`` and ``dask worker`` subprocesses; workers see a tmpfs over ``hidden``."""

    def __init__(self, base: Path, hidden: Path, hold: Path, unshare: list[str]) -> None:
        self.base, self.hidden, self.hold, self.unshare = base, hidden, hold, unshare
        self.file = base / "scheduler.json"
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._start([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                                      "--port", "0", "--no-dashboard", "--scheduler-file", str(self.file)],
                                     "scheduler")  # fmt: skip
        deadline = time.monotonic() + 60
        while not self.file.is_file() and time.monotonic() < deadline:
            assert self.scheduler.poll() is None, self._log("scheduler")
            time.sleep(0.05)
        self.workers: list[subprocess.Popen] = []
        self.n = 0

    def _log(self, name: str) -> str:
        return (self.base / f"{name}.log").read_text(errors="replace")[-3000:]

    def _start(self, cmd: list[str], name: str, env: dict[str, str] | None = None) -> subprocess.Popen:
        log = open(self.base / f"{name}.log", "wb")  # noqa: SIM115 - lives as long as the process
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env or _env(),
                                cwd=self.base, start_new_session=True)  # fmt: skip
        self.procs.append(proc)
        return proc

    def new_scheduler(self, name: str, **env: str) -> Path:
        """Another scheduler (no worker yet); returns its scheduler file."""
        sched_file = self.base / f"{name}.json"
        self._start([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--scheduler-file", str(sched_file)], name, _env(**env))  # fmt: skip
        deadline = time.monotonic() + 60
        while not sched_file.is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sched_file.is_file(), self._log(name)
        return sched_file

    def add_worker(self, scheduler_file: Path | None = None, pythonpath: Path | None = None,
                   nanny: bool = False) -> subprocess.Popen:  # fmt: skip
        """One single-threaded worker, by default without a nanny (a kill -9 really removes it),
        in its own mount namespace with a tmpfs over ``hidden``, its cwd and local directory
        elsewhere."""
        self.n += 1
        scratch = self.base / f"worker{self.n}"
        scratch.mkdir()
        worker = [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(scheduler_file or self.file),
                  "--host", "127.0.0.1", "--nthreads", "1", "--nanny" if nanny else "--no-nanny", "--no-dashboard",
                  "--local-directory", str(scratch)]  # fmt: skip
        script = f"mount -t tmpfs none {shlex.quote(str(self.hidden))} && cd {shlex.quote(str(scratch))} && exec {shlex.join(worker)}"
        env = _env(SMPLMOCAP_CLUSTER_TEST_HOLD=str(self.hold))
        if pythonpath is not None:
            env["PYTHONPATH"] = str(pythonpath)
        proc = self._start([*self.unshare, "sh", "-c", script], f"worker{self.n}", env)
        self.workers.append(proc)
        return proc

    def stop(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    prefix = _unshare()
    if prefix is None:
        missing_tool("unshare --mount with a tmpfs mount (needs root or user namespaces)")
    base = tmp_path_factory.mktemp("cluster")
    hidden, hold = base / "hidden", base / "hold"
    hidden.mkdir()
    hold.mkdir()
    c = Cluster(base, hidden, hold, prefix)
    try:
        c.add_worker()
        c.add_worker()
        c.client = distributed.Client(_address(c.file), timeout=60)
        c.client.wait_for_workers(2, timeout=120)
        yield c
        c.client.close()
    finally:
        c.stop()


def _address(scheduler_file: Path) -> str:
    from smplmocap.batch.cluster import scheduler_address

    return scheduler_address(scheduler_file, timeout=60)


def _tree(root: Path, *, breadth: bool = True, held: bool = False, killer: bool = False) -> Path:
    """The bundled 07_05 trial, a copy with the same bytes, a broken AMC, and (with the shared
    data) a CMU trial of another subject and two BVH files."""
    d = root / "07"
    d.mkdir(parents=True)
    shutil.copy(data_dir() / "07.asf", d / "07.asf")
    shutil.copy(data_dir() / "07_05.amc", d / "07_05.amc")
    shutil.copy(data_dir() / "07_05.amc", d / "07_06.amc")  # same bytes: a task of its own
    if held:
        shutil.copy(data_dir() / "07_05.amc", d / f"07_{HOLD_NAME}.amc")
    elif killer:
        shutil.copy(data_dir() / "07_05.amc", d / f"07_{KILLER_NAME}.amc")
    else:
        (d / "07_bad.amc").write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 zero 0 0 0\n")
    if breadth and SHARED_DATA.is_dir():
        (root / "09").mkdir()
        for name in ("09-run.asf", "09_06-run.amc"):
            shutil.copy(SHARED_DATA / "cmu" / "09" / name, root / "09" / name)
        (root / "bvh").mkdir()
        for name in ("cmu_jumping_jacks.bvh", "mixamo_test_freebvh.bvh"):
            shutil.copy(SHARED_DATA / "bvh" / name, root / "bvh" / name)
    return root


def _outputs(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def _failures(err: str, root: Path) -> list[str]:
    return sorted(ln.strip().replace(str(root), "ROOT") for ln in err.splitlines() if "FAILED" in ln)


def test_batch_on_the_cluster_equals_the_local_batch_byte_for_byte(cluster, tmp_path, capsys):
    src = _tree(cluster.hidden / "in")
    model_dir = cluster.hidden / "model"
    model_dir.mkdir()
    model = shutil.copy(data_dir() / "standin_body.npz", model_dir / "my_body.npz")
    # the workers see none of it: a tmpfs covers the folder in their mount namespace
    seen = cluster.client.run(os.path.exists, str(src / "07" / "07_05.amc"))
    assert seen and not any(seen.values()), seen
    assert not any(cluster.client.run(os.path.exists, str(model)).values())

    local = cluster.hidden / "local"
    assert main(["convert", "--batch", str(src), "-o", str(local), "-m", str(model), "-j", "1", "--no-progress"]) == 1
    local_err = capsys.readouterr().err
    out = cluster.hidden / "out"
    rc = main(["convert", "--batch", str(src), "-o", str(out), "-m", str(model), "--no-progress",
               "--scheduler-file", str(cluster.file)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1, err  # the broken AMC
    expected = _outputs(local)
    assert len(expected) == (5 if SHARED_DATA.is_dir() else 2)
    assert _outputs(out) == expected  # bit-identical, no temporary left
    # the failure names the client's path and says what the local batch says
    assert _failures(err, src) == _failures(local_err, src)
    assert len(_failures(err, src)) == 1 and "07_bad.amc" in _failures(err, src)[0]
    assert "<worker" not in err and "smplmocap-trial-" not in err

    # a rerun skips what exists; only the broken trial is tried again
    rc = main(["convert", "--batch", str(src), "-o", str(out), "-m", str(model), "--no-progress",
               "--scheduler", _address(cluster.file)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 1 and f"0 converted, {len(expected)} skipped (exist), 1 failed" in err, err
    assert _outputs(out) == expected


def test_a_worker_killed_mid_trial_loses_nothing(cluster, tmp_path):
    """The library call with the user's own Client; a test hook holds one trial on its worker
    until that worker has been killed with SIGKILL."""
    from smplmocap.batch import cluster as engine
    from smplmocap.commands.convert import ConvertOptions, run_batch

    src = _tree(cluster.hidden / "kill-in", breadth=False, held=True)
    local = cluster.hidden / "kill-local"
    results, _ = run_batch(src, local, ConvertOptions(), progress=False)
    assert all(r.ok for r in results)
    out = cluster.hidden / "kill-out"
    got: dict[str, object] = {}

    def batch() -> None:
        try:
            got["value"] = engine.run_batch(cluster.client, src, out, progress=False)
        except BaseException as exc:  # noqa: BLE001 - reported below
            got["error"] = exc

    thread = threading.Thread(target=batch, daemon=True)
    thread.start()
    held = cluster.hold / f"07_{HOLD_NAME}.npz.held"
    deadline = time.monotonic() + 120
    while not (held.is_file() and held.read_text()) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert held.is_file(), "the held trial never started"
    pid = int(held.read_text())
    victims = [w for w in cluster.workers if w.pid == pid]
    assert victims, (pid, [w.pid for w in cluster.workers])
    os.kill(pid, signal.SIGKILL)
    victims[0].wait(timeout=30)
    (cluster.hold / f"07_{HOLD_NAME}.npz.release").touch()  # too late for the dead worker; the rerun is not held
    thread.join(timeout=180)
    assert not thread.is_alive()
    assert "error" not in got, got.get("error")
    results, skipped = got["value"]
    assert skipped == 0
    assert sorted(Path(r.amc).name for r in results) == sorted(p.name for p in (src / "07").glob("*.amc"))
    assert all(r.ok for r in results), [r.error for r in results]
    assert _outputs(out) == _outputs(local)
    # the cluster gets its second worker back for the tests after this one
    cluster.workers.remove(victims[0])
    cluster.add_worker()
    cluster.client.wait_for_workers(2, timeout=120)


# ---- what goes wrong gets one line, in a bounded time -----------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line_error(capsys, argv: list[str], budget: float) -> str:
    t0 = time.monotonic()
    rc = main(argv)
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 1, err
    assert len(lines) == 1 and lines[0].startswith("smplmocap convert: error: "), err
    assert elapsed < budget, (elapsed, err)
    return lines[0]


def test_unreachable_scheduler_and_missing_scheduler_file(tmp_path, capsys):
    src = _tree(tmp_path / "in", breadth=False)
    base = ["convert", "--batch", str(src), "-o", str(tmp_path / "out"), "--no-progress", "--timeout", "1"]
    line = _one_line_error(capsys, base + ["--scheduler", f"tcp://127.0.0.1:{_free_port()}"], 15)
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:" in line and "within 1 s" in line
    missing = tmp_path / "nowhere" / "scheduler.json"
    line = _one_line_error(capsys, base + ["--scheduler-file", str(missing)], 15)
    assert str(missing) in line and "not found" in line
    line = _one_line_error(capsys, base + ["--scheduler"], 15)  # nothing configured
    assert "DASK_SCHEDULER_ADDRESS" in line
    line = _one_line_error(capsys, base + ["--scheduler", "nohost"], 15)
    assert "nohost: not a Dask scheduler address" in line
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").rglob("*"))


def test_dask_scheduler_address_from_the_environment(tmp_path, capsys, monkeypatch):
    src = _tree(tmp_path / "in", breadth=False)
    port = _free_port()
    monkeypatch.setenv("DASK_SCHEDULER_ADDRESS", f"tcp://127.0.0.1:{port}")
    import dask

    dask.config.refresh()
    try:
        line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(tmp_path / "o"),
                                        "--timeout", "1", "--scheduler"], 15)  # fmt: skip
    finally:
        monkeypatch.delenv("DASK_SCHEDULER_ADDRESS")
        dask.config.refresh()
    assert f"tcp://127.0.0.1:{port}" in line


def test_missing_extra_names_it(tmp_path, capsys, monkeypatch):
    src = _tree(tmp_path / "in", breadth=False)
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(tmp_path / "o"),
                                    "--scheduler", "tcp://127.0.0.1:1"], 30)  # fmt: skip
    assert "distributed" in line and "pip install 'smplmocap[cluster]'" in line


@pytest.fixture(scope="module")
def bare_scheduler(cluster):
    """A second scheduler, with no worker (until a test adds one)."""
    return cluster.new_scheduler("bare-scheduler")


def test_a_cluster_without_workers_is_one_line_not_a_hang(bare_scheduler, tmp_path, capsys):
    src = _tree(tmp_path / "in", breadth=False)
    line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(tmp_path / "o"),
                                    "--no-progress", "--timeout", "2", "--scheduler-file",
                                    str(bare_scheduler)], 20)  # fmt: skip
    assert "no Dask worker joined the scheduler at tcp://127.0.0.1:" in line and "within 2 s" in line
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").rglob("*.npz"))


@pytest.fixture(scope="module")
def other_smplmocap(tmp_path_factory) -> Path:
    """A folder for PYTHONPATH with a copy of smplmocap whose version differs (the same code
    otherwise)."""
    other = tmp_path_factory.mktemp("other")
    shutil.copytree(ROOT / "smplmocap", other / "smplmocap", ignore=shutil.ignore_patterns("__pycache__"))
    init = other / "smplmocap" / "_version.py"
    text, n = re.subn(r'__version__ = "[^"]+"', '__version__ = "0.0.0.other"', init.read_text())
    assert n == 1
    init.write_text(text)
    return other


VERSION_LINE = re.compile(r"Dask worker tcp://127\.0\.0\.1:\d+ runs smplmocap 0\.0\.0\.other \(the client "
                          r"has \d[^)]*\)")  # fmt: skip


def test_a_worker_with_another_smplmocap_is_refused_before_any_trial(cluster, bare_scheduler, other_smplmocap,
                                                                      tmp_path, capsys):  # fmt: skip
    cluster.add_worker(scheduler_file=bare_scheduler, pythonpath=other_smplmocap)
    with distributed.Client(_address(bare_scheduler), timeout=60) as client:
        client.wait_for_workers(1, timeout=120)
        assert set(client.run(lambda: __import__("smplmocap").__version__).values()) == {"0.0.0.other"}
    src = _tree(tmp_path / "in", breadth=False)
    out = tmp_path / "o"
    line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(out), "--no-progress",
                                    "--timeout", "20", "--scheduler-file", str(bare_scheduler)], 60)  # fmt: skip
    assert VERSION_LINE.search(line), line
    assert not out.exists() or not any(out.rglob("*.npz"))


def _held_tree(root: Path, tag: str, copies: int) -> tuple[Path, Path]:
    """07.asf with ``copies`` copies of 07_05 and one held trial, the largest file, so that it is
    submitted first; returns (tree, the hold folder's file prefix)."""
    d = root / "07"
    d.mkdir(parents=True)
    shutil.copy(data_dir() / "07.asf", d / "07.asf")
    amc = (data_dir() / "07_05.amc").read_bytes()
    for i in range(copies):
        (d / f"07_{10 + i}.amc").write_bytes(amc)
    name = f"07_{HOLD_NAME}_{tag}"
    (d / f"{name}.amc").write_bytes(b"# held by the test hook\n" + amc)
    return root, Path(f"{name}.npz")


def _wait_for(path: Path, budget: float = 120) -> None:
    deadline = time.monotonic() + budget
    while not (path.is_file() and path.read_text()) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert path.is_file(), f"{path} never appeared"


def test_a_worker_joining_later_with_another_smplmocap_stops_the_batch(cluster, other_smplmocap, tmp_path, capsys):
    sched = cluster.new_scheduler("late-scheduler")
    cluster.add_worker(scheduler_file=sched)
    with distributed.Client(_address(sched), timeout=60) as client:
        client.wait_for_workers(1, timeout=120)
    src, name = _held_tree(cluster.hidden / "late-in", "late", 3)
    held = cluster.hold / f"{name}.held"

    def join_while_held() -> None:
        _wait_for(held)  # the good worker is busy with the held trial; one more trial is queued
        cluster.add_worker(scheduler_file=sched, pythonpath=other_smplmocap)

    thread = threading.Thread(target=join_while_held, daemon=True)
    thread.start()
    out = cluster.hidden / "late-out"
    try:
        line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(out), "--no-progress",
                                        "--scheduler-file", str(sched)], 120)  # fmt: skip
    finally:
        (cluster.hold / f"{name}.release").touch()
        thread.join(timeout=60)
    assert VERSION_LINE.search(line) and "the batch stopped" in line, line
    assert not out.exists() or not any(out.rglob("*.npz"))  # the other worker ran none


def test_ctrl_c_cancels_what_is_still_queued(cluster, tmp_path):
    from smplmocap.batch import cluster as engine

    src, name = _held_tree(cluster.hidden / "int-in", "int", 5)
    held = cluster.hold / f"{name}.held"
    out = cluster.hidden / "int-out"

    def interrupt() -> None:
        _wait_for(held)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: KeyboardInterrupt in the main thread

    thread = threading.Thread(target=interrupt, daemon=True)
    thread.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            engine.run_batch(cluster.client, src, out, progress=False)
        # cancelled: none is waiting for a worker, running or finished any more (a task the worker
        # is still inside stays known to the scheduler, "released", until that worker is out)
        states = cluster.client.run_on_scheduler(
            lambda dask_scheduler: {str(k): ts.state for k, ts in dask_scheduler.tasks.items()
                                    if "smplmocap-convert" in str(k)}
        )  # fmt: skip
        left = sorted(k for k, state in states.items() if state not in ("released", "forgotten"))
    finally:
        (cluster.hold / f"{name}.release").touch()
        thread.join(timeout=60)
    assert left == [], states  # nothing of the batch is left queued on the scheduler
    written = sorted(p.name for p in out.rglob("*") if p.is_file()) if out.exists() else []
    assert len(written) < 6 and all(not n.startswith(".") for n in written), written  # no partial file
    # a rerun finishes the rest (through the local batch's function, given the client)
    from smplmocap.commands.convert import ConvertOptions, run_batch

    results, skipped = run_batch(src, out, ConvertOptions(), progress=False, client=cluster.client)
    assert skipped == len(written) and all(r.ok for r in results) and len(results) + skipped == 6


def test_the_client_killed_leaves_no_partial_output_and_a_rerun_resumes(cluster, tmp_path, capsys):
    src, name = _held_tree(cluster.hidden / "ck-in", "ck", 3)
    out = cluster.hidden / "ck-out"
    proc = subprocess.Popen([sys.executable, "-m", "smplmocap", "convert", "--batch", str(src), "-o", str(out),
                             "--no-progress", "--scheduler-file", str(cluster.file)], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)  # fmt: skip
    try:
        _wait_for(cluster.hold / f"{name}.held")
        deadline = time.monotonic() + 120
        while not list(out.rglob("07_1*.npz")) and time.monotonic() < deadline:
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGKILL)  # the client, in the middle of the batch
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        (cluster.hold / f"{name}.release").touch()
    local = cluster.hidden / "ck-local"
    assert main(["convert", "--batch", str(src), "-o", str(local), "--no-progress"]) == 0
    expected = _outputs(local)
    # a hidden temporary may stay behind a kill -9 (the next batch removes it); no output is partial
    written = {n: data for n, data in _outputs(out).items() if not Path(n).name.startswith(".")}
    assert 1 <= len(written) < 4, written
    assert all(data == expected[n] for n, data in written.items())
    capsys.readouterr()
    rc = main(["convert", "--batch", str(src), "-o", str(out), "--no-progress", "--scheduler-file", str(cluster.file)])
    err = capsys.readouterr().err
    assert rc == 0 and f"{4 - len(written)} converted, {len(written)} skipped (exist)" in err, err
    assert _outputs(out) == expected  # and no temporary left


def test_a_trial_that_keeps_killing_its_workers_fails_alone(cluster, tmp_path, capsys):
    """allowed-failures 0 here (3 by default): the first death ends the trial as KilledWorker
    (and any trial queued on those workers beside it); each such trial runs once more alone at
    the end, where only the killer dies again. The nannies restart the workers.

    A nanny starts its worker with OPENBLAS_NUM_THREADS=1 (Dask's ``pre-spawn-environ``), and
    the forward pass's GEMMs round differently on one BLAS thread than on two: the local batch
    compared with runs in a process started so too."""

    sched = cluster.new_scheduler("killer-scheduler", DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="0")
    cluster.add_worker(scheduler_file=sched, nanny=True)
    cluster.add_worker(scheduler_file=sched, nanny=True)
    src = _tree(cluster.hidden / "killer-in", breadth=False, killer=True)
    local = cluster.hidden / "killer-local"
    one_thread = {k: "1" for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    subprocess.run([sys.executable, "-m", "smplmocap", "convert", "--batch", str(src), "-o", str(local),
                    "--no-progress"], env=_env(**one_thread), check=True, capture_output=True)  # fmt: skip
    capsys.readouterr()
    out = cluster.hidden / "killer-out"
    rc = main(["convert", "--batch", str(src), "-o", str(out), "--no-progress", "--scheduler-file", str(sched)])
    err = capsys.readouterr().err
    assert rc == 1, err
    failed = [ln for ln in err.splitlines() if "FAILED" in ln]
    assert len(failed) == 1, err
    assert f"FAILED {src / '07' / f'07_{KILLER_NAME}.amc'}: KilledWorker: " in failed[0]
    assert "died once" in failed[0] and "also when it ran alone" in failed[0]
    expected = _outputs(local)
    del expected[f"07/07_{KILLER_NAME}.npz"]
    assert _outputs(out) == expected


def test_a_worker_without_smplmocap_is_one_line(cluster, tmp_path, capsys):
    """A worker whose Python cannot import smplmocap (a finder in front refuses it)."""
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text(
        "import sys\n\n\nclass _Hide:\n    @staticmethod\n    def find_spec(name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'smplmocap':\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n\n\n"
        "sys.meta_path.insert(0, _Hide)\n"
    )  # fmt: skip
    sched = cluster.new_scheduler("nosmplmocap-scheduler")
    cluster.add_worker(scheduler_file=sched, pythonpath=hide)
    with distributed.Client(_address(sched), timeout=60) as client:
        client.wait_for_workers(1, timeout=120)
        found = client.run(lambda: bool(__import__("smplmocap")), on_error="return")
    assert found and all(isinstance(v, ModuleNotFoundError) for v in found.values()), found
    src = _tree(tmp_path / "in", breadth=False)
    out = tmp_path / "o"
    line = _one_line_error(capsys, ["convert", "--batch", str(src), "-o", str(out), "--no-progress",
                                    "--scheduler-file", str(sched)], 60)  # fmt: skip
    assert "a Dask worker cannot take the batch's set-up" in line and "smplmocap" in line, line
    assert not out.exists() or not any(out.rglob("*.npz"))


def test_the_model_travels_in_the_plugin_not_in_each_trial(tmp_path):
    """What goes over the network: the task of a trial carries its input files and options, the
    model file travels once per worker in the plugin (no cluster needed to see it)."""
    import pickle

    from smplmocap.batch.cluster import _prepare, make_plugin
    from smplmocap.commands.convert import ConvertOptions, discover

    src = _tree(tmp_path / "in", breadth=False)
    model = shutil.copy(data_dir() / "standin_body.npz", tmp_path / "body.npz")
    options = ConvertOptions(model=str(model))
    plugin = make_plugin(options)
    assert plugin.model.data == Path(model).read_bytes() and plugin.client_model == str(model)
    assert len(pickle.dumps(plugin)) > Path(model).stat().st_size
    remote = dataclasses.replace(options, model=None)
    for t in discover(src, tmp_path / "out"):
        job = _prepare(t, options, remote)
        if t.asf is None:
            continue
        inputs = t.amc.stat().st_size + (t.asf.stat().st_size if t.asf != t.amc else 0)
        assert job.nbytes == inputs
        assert inputs < len(pickle.dumps(job)) < inputs + 2000  # the files and a few options
    assert make_plugin(ConvertOptions()).model is None  # the bundled body: every worker has it
