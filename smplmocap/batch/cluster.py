"""``convert --batch`` on a Dask cluster: the client reads the files, the workers convert.

Dask distributed is the engine (``pip install 'smplmocap[cluster]'``); this module only feeds it:

- :func:`connect`    a ``distributed.Client`` for an address, a scheduler file or Dask's own
  configuration (``DASK_SCHEDULER_ADDRESS``, TLS settings included), with every wait bounded;
- :func:`run_batch`  convert a tree through a client the caller has (a notebook's, a
  ``dask_jobqueue.SLURMCluster``'s, or :func:`connect`'s), with the promises of the local batch.

The workers need not see the client's files. For each trial the client reads the input files
(ASF + AMC, or the BVH) and submits their bytes as its own task (a key naming the trial, so that two
files with the same bytes are two tasks); the worker converts them in a private temporary folder
with the code of the local batch and returns the ``.npz`` bytes, which the client writes
atomically. A task's inputs live in its task spec on the scheduler until it finishes, so a worker
killed mid-trial costs nothing but the rerun Dask starts on another worker. When a trial's workers
have died more often than the scheduler's ``distributed.scheduler.allowed-failures`` (3 by
default, so 4 deaths), Dask gives up on it as ``KilledWorker``, and so it does on the trials that
sat queued on those workers beside it: every such trial runs once more at the end of the batch,
alone on the cluster, and only one that kills its workers there too is reported failed.

The body model and the joint-map file travel once to each worker, in a ``WorkerPlugin``
(:class:`BatchPlugin`): the scheduler keeps the plugin and hands it to every worker that joins
later, so no data is lost with a worker (unlike ``scatter(broadcast=True)``, whose copies the
Active Memory Manager drops). The plugin's ``setup`` also compares the worker's smplmocap, NumPy
and SciPy with the client's and records a mismatch: current workers fail the registration (one
line before any trial is sent), a worker joining later refuses every task, which stops the batch.

Bytes on the network: per trial, its input files once to the scheduler and once on to a worker,
plus a few hundred bytes of options, and the ``.npz`` once back to the client; per worker, the
plugin: the model file (nothing for the bundled stand-in, which every installation has) and the
joint map.

Test hooks (never set them in use), with ``SMPLMOCAP_CLUSTER_TEST_HOLD=DIR`` in a worker's
environment: the first task whose output name ``NAME`` contains ``held_trial`` writes its worker's
pid to ``DIR/NAME.held`` and waits until ``DIR/NAME.release`` exists, so that a test can kill that
worker mid-trial or interrupt the client; a task whose output name contains ``killer_trial`` kills
its worker (SIGKILL).
"""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import hashlib
import json
import logging
import os
import signal
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy
import scipy

from .._io import atomic_open, check_can_write
from .._optional import require
from .._version import __version__
from ..errors import ClusterError, SmplmocapError, UsageError
from .local import (
    ConvertOptions,
    Trial,
    TrialResult,
    clean_stale_temps,
    file_size,
    plan_batch,
    progress_bar,
    run_one,
    tick,
)

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_TIMEOUT", "BatchPlugin", "close", "connect", "make_plugin", "run_batch", "versions"]

#: seconds that connecting, reading a scheduler file and waiting for a first worker may take
DEFAULT_TIMEOUT = 30.0

_EXTRA = "cluster"


def _distributed() -> Any:
    return require("distributed", _EXTRA, why="a batch on a Dask cluster")


# --------------------------------------------------------------------------------------------
# Connecting
# --------------------------------------------------------------------------------------------


def scheduler_address(scheduler_file: str | os.PathLike[str], timeout: float = DEFAULT_TIMEOUT) -> str:
    """The address in the JSON file ``dask scheduler --scheduler-file`` writes, waiting up to
    ``timeout`` seconds for it to appear (a job array may start the workers first); raises
    :class:`ClusterError` naming the file when it does not."""
    p = Path(scheduler_file)
    deadline = time.monotonic() + timeout
    while True:
        try:
            address = json.loads(p.read_text(encoding="utf-8"))["address"]
            if isinstance(address, str) and address:
                return address
            reason = "its 'address' is empty"
        except FileNotFoundError:
            reason = "not found"
        except (OSError, ValueError, KeyError, TypeError) as exc:  # half-written, or not one
            reason = f"not a Dask scheduler file ({type(exc).__name__}: {exc})"
        if time.monotonic() >= deadline:
            raise ClusterError(f"{p}: scheduler file {reason} after waiting {timeout:g} s "
                               "(write it with: dask scheduler --scheduler-file FILE)")  # fmt: skip
        time.sleep(0.1)


def connect(address: str | None = None, *, scheduler_file: str | os.PathLike[str] | None = None,
            timeout: float = DEFAULT_TIMEOUT) -> Any:  # fmt: skip
    """A ``distributed.Client`` connected to a running scheduler; never starts a cluster.

    address : ``tcp://host:port`` (or ``tls://``...); None or "": Dask's configuration
        (``DASK_SCHEDULER_ADDRESS`` or ``scheduler-address`` in a Dask config file).
    scheduler_file : the JSON file of ``dask scheduler --scheduler-file`` (instead of address).
    timeout : seconds for the file to appear and for the connection.
    Security (TLS) comes from Dask's configuration (``distributed.comm.tls``), as for any client.
    Raises :class:`ClusterError` (one line) when nothing answers in time, and
    :class:`UsageError` when no address is given or configured.
    """
    distributed = _distributed()
    dask = require("dask", _EXTRA, why="a batch on a Dask cluster")
    if scheduler_file is not None:
        address = scheduler_address(scheduler_file, timeout)
    elif not address:
        address = dask.config.get("scheduler-address", None)
        if not address:
            raise UsageError("--scheduler without an address needs DASK_SCHEDULER_ADDRESS or Dask's "
                             "'scheduler-address' setting; give --scheduler tcp://HOST:PORT or "
                             "--scheduler-file FILE")  # fmt: skip
    addressing = require("distributed.comm.addressing", _EXTRA, why="a batch on a Dask cluster")
    try:
        if addressing.parse_address(str(address))[0] in ("tcp", "tls", "ws", "wss"):
            addressing.get_address_host_port(str(address))  # before a Client exists that could not close
    except (ValueError, TypeError) as exc:
        raise ClusterError(f"{address}: not a Dask scheduler address ({_one_line(exc)})") from None
    try:
        # Dask keeps the last messages of each connection for debugging (1,000 by default), and
        # each task message holds a trial's input bytes: 0.6 GB of a client's memory at 585 KiB
        # a trial. None are kept here.
        with _quiet_dask(), dask.config.set({"distributed.admin.low-level-log-length": 0}):
            return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
                           f"({_one_line(exc)})") from None  # fmt: skip
    except (ValueError, TypeError) as exc:  # a malformed address
        raise ClusterError(f"{address}: not a Dask scheduler address ({_one_line(exc)})") from None


def close(client: Any, timeout: float = 10.0) -> None:
    """Close a client made by :func:`connect` without letting a dead scheduler hang the exit."""
    try:
        with _quiet_dask():
            client.close(timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - closing is the last thing a batch does
        log.debug("closing the Dask client: %s", exc)


class _quiet_dask:
    """Keep distributed's own loggers from printing tracebacks while a failure here is turned
    into one line (they log every failed connection attempt)."""

    def __enter__(self) -> None:
        self.levels = {}
        for name in ("distributed", "distributed.client", "distributed.core", "distributed.comm"):
            lg = logging.getLogger(name)
            self.levels[name] = lg.level
            lg.setLevel(logging.CRITICAL)

    def __exit__(self, *exc: object) -> None:
        for name, level in self.levels.items():
            logging.getLogger(name).setLevel(level)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) < 300 else text[:297] + "..."


def _wait_for_workers(client: Any, timeout: float) -> None:
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError):
        raise ClusterError(f"no Dask worker joined the scheduler at {client.scheduler.address} within "
                           f"{timeout:g} s (start some with: dask worker {client.scheduler.address})"
                           ) from None  # fmt: skip


# --------------------------------------------------------------------------------------------
# Versions and the plugin
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def _code_digest() -> str:
    """Hash of the package's Python files and bundled data: two installations of the same version
    from other sources (a changed checkout) give other outputs, and differ here."""
    root = Path(__file__).resolve().parents[1]  # the package: every module and its data
    h = hashlib.blake2b(digest_size=16)
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and p.suffix not in (".pyc", ".pyo"):
            h.update(str(p.relative_to(root)).encode() + b"\0")
            h.update(p.read_bytes())
    return h.hexdigest()


def versions() -> dict[str, str]:
    """What must match between the client and a worker for equal outputs."""
    return {"smplmocap": __version__, "NumPy": numpy.__version__, "SciPy": scipy.__version__,
            "code": _code_digest()}  # fmt: skip


def version_mismatch(mine: dict[str, str], client: dict[str, str]) -> str | None:
    """The one-line difference between a worker's :func:`versions` and the client's, or None."""
    diffs = [f"{k} {mine.get(k)} (the client has {v})" for k, v in client.items()
             if k != "code" and mine.get(k) != v]  # fmt: skip
    if not diffs and mine.get("code") != client.get("code"):
        diffs = [f"smplmocap {mine.get('smplmocap')} from other files than the client's (the code differs)"]
    if not diffs:
        return None
    return "runs " + ", ".join(diffs) + "; install the same versions on the workers as on the client"


@dataclass(frozen=True)
class _File:
    """An input file travelling by value: its client path (for messages), name and bytes."""

    path: str
    data: bytes

    @property
    def name(self) -> str:
        return Path(self.path).name

    def __repr__(self) -> str:
        return f"_File({self.path!r}, {len(self.data):,} bytes)"


def _hash(data: bytes) -> str:
    return hashlib.blake2b(data, digest_size=16).hexdigest()


class BatchPlugin:
    """The per-batch set-up of every worker: the body model and joint map (by value, once per
    worker, also to workers that join later) and the client's versions to check against.

    Its ``setup`` writes the files into the worker's local directory (one folder per content
    hash) and records a version mismatch in ``mismatch`` (also raising it, so that registering
    the plugin fails for the workers present). A subclass of ``distributed.WorkerPlugin`` is
    made on first use (:func:`_plugin_class`), so that importing this module needs no Dask.
    """

    def __init__(self, name: str, model: _File | None, joint_map: _File | None,
                 client_versions: dict[str, str]) -> None:  # fmt: skip
        self.name = name
        self.model = model
        self.joint_map = joint_map
        self.client_versions = client_versions
        self.client_model = model.path if model is not None else None
        self.client_joint_map = joint_map.path if joint_map is not None else None
        self.mismatch: str | None = None
        self.model_path: str | None = None
        self.joint_map_path: str | None = None
        self.scratch: str | None = None

    def setup(self, worker: Any) -> None:
        self.scratch = str(worker.local_directory)
        self.mismatch = version_mismatch(versions(), self.client_versions)
        if self.mismatch:
            self.mismatch = f"Dask worker {worker.address} {self.mismatch}"
            raise ClusterError(self.mismatch)
        self.model_path = self._place(self.model)
        self.joint_map_path = self._place(self.joint_map)
        self.model = self.joint_map = None  # on disk now; the scheduler keeps the plugin's copy

    def _place(self, f: _File | None) -> str | None:
        if f is None:
            return None
        folder = Path(self.scratch or tempfile.gettempdir()) / f"smplmocap-{_hash(f.data)}"
        path = folder / f.name  # the client's file name: readers look at its suffix
        if not path.is_file():
            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".part-")
            with os.fdopen(fd, "wb") as fh:
                fh.write(f.data)
            os.replace(tmp, path)
        return str(path)


@functools.lru_cache(maxsize=1)
def _plugin_class() -> type:
    distributed = _distributed()

    class _Plugin(BatchPlugin, distributed.WorkerPlugin):
        pass

    _Plugin.__qualname__ = _Plugin.__name__ = "BatchWorkerPlugin"
    globals()["BatchWorkerPlugin"] = _Plugin  # picklable by reference, as smplmocap.batch.cluster.BatchWorkerPlugin
    return _Plugin


def __getattr__(name: str) -> Any:  # the plugin class, made when a worker unpickles one
    if name == "BatchWorkerPlugin":
        return _plugin_class()
    raise AttributeError(name)


# --------------------------------------------------------------------------------------------
# The task (runs on a worker)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Job:
    """One trial as sent: an AMC trial has ``asf`` and ``amc``; a BVH trial ``asf`` only."""

    asf: _File
    amc: _File | None
    out: str  # the client's output path (for messages and the temporary output's name)
    options: Any  # ConvertOptions, with model and joint_map left for the plugin to fill

    @property
    def nbytes(self) -> int:
        return len(self.asf.data) + (len(self.amc.data) if self.amc is not None else 0)


def _test_hook(job: _Job) -> None:
    """The test hooks of the module docstring; nothing happens unless their variable is set."""
    folder = os.environ.get("SMPLMOCAP_CLUSTER_TEST_HOLD")
    if not folder:
        return
    name = Path(job.out).name
    if "killer_trial" in name:  # a trial that kills every worker running it
        os.kill(os.getpid(), signal.SIGKILL)
    if "held_trial" not in name:
        return
    try:
        fd = os.open(os.path.join(folder, name + ".held"), os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:  # held once already: run normally
        return
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    while not os.path.exists(os.path.join(folder, name + ".release")):
        time.sleep(0.02)


def convert_remote(plugin_name: str, job: _Job) -> tuple:
    """Convert one trial on a worker: ``("ok", npz bytes, frames, seconds, despiked)``,
    ``("error", one-line reason naming the client's paths, seconds)`` or ``("refused", reason)``
    when this worker may not run the batch (versions, or its set-up failed)."""
    worker = _distributed().get_worker()
    plugin = worker.plugins.get(plugin_name)
    if plugin is None or plugin.mismatch or plugin.scratch is None:
        why = plugin.mismatch if plugin is not None and plugin.mismatch else (
            f"Dask worker {worker.address} has not got the batch's set-up (see its log)")
        return ("refused", why)
    _test_hook(job)
    with tempfile.TemporaryDirectory(prefix="smplmocap-trial-", dir=plugin.scratch) as tmp:
        names: dict[str, str] = {}  # temporary path -> the client's, for messages

        def put(f: _File, sub: str) -> Path:
            p = Path(tmp, sub, f.name)
            p.parent.mkdir()
            p.write_bytes(f.data)
            names[str(p)] = f.path
            return p

        asf = put(job.asf, "a")
        amc = put(job.amc, "b") if job.amc is not None else asf
        out = Path(tmp, "o", Path(job.out).name)
        out.parent.mkdir()
        names[str(out)] = job.out
        options = dataclasses.replace(job.options, model=plugin.model_path)
        if plugin.joint_map_path is not None:  # a joint-map file of the client's, now here
            options = dataclasses.replace(options, joint_map=plugin.joint_map_path)
        for local, f in ((plugin.model_path, plugin.client_model), (plugin.joint_map_path, plugin.client_joint_map)):
            if local is not None and f is not None:
                names[local] = f
        res = run_one(Trial(amc=amc, asf=asf, out=out), options)
        if not res.ok:
            error = res.error
            for local in sorted(names, key=len, reverse=True):
                error = error.replace(local, names[local])
            return ("error", error.replace(tmp, "<worker temporary folder>"), res.seconds)
        return ("ok", out.read_bytes(), res.frames, res.seconds, res.despiked)


# --------------------------------------------------------------------------------------------
# The batch (runs on the client)
# --------------------------------------------------------------------------------------------


def _read_file(path: Any, what: str) -> _File:
    p = Path(os.fspath(path)).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"{p}: {what} file not found")
    return _File(str(p), p.read_bytes())


def make_plugin(options: Any) -> Any:
    """The :class:`BatchPlugin` (a ``distributed.WorkerPlugin``) for a batch with ``options``:
    the model file (none for the bundled stand-in) and the joint-map file, with a name of its
    own per batch."""
    if options.model is not None and not isinstance(options.model, (str, os.PathLike)):
        raise UsageError("a batch on a Dask cluster takes the body model as a file path")
    model = _read_file(options.model, "body model") if options.model is not None else None
    jm = options.joint_map
    joint_map = _read_file(jm, "joint map") if isinstance(jm, (str, os.PathLike)) else None
    name = f"smplmocap-batch-{uuid.uuid4().hex[:12]}"
    return _plugin_class()(name, model, joint_map, versions())


class _Workers:
    """The cluster's thread count, asked of the scheduler at most once a second, and the bound
    on how long it may stay zero."""

    def __init__(self, client: Any, timeout: float) -> None:
        self.client, self.timeout = client, timeout
        self.asked = 0.0
        self.threads = 0
        self.last_seen = time.monotonic()

    def count(self) -> int:
        now = time.monotonic()
        if now - self.asked >= 1.0:
            try:
                with _quiet_dask():
                    self.threads = sum(self.client.nthreads().values())
            except Exception as exc:  # noqa: BLE001 - closed, timed out, ...
                raise ClusterError(f"lost the Dask scheduler at {self.client.scheduler.address} "
                                   f"({type(exc).__name__}: {_one_line(exc)}); the outputs written "
                                   "are kept, a rerun finishes the rest") from None  # fmt: skip
            self.asked = now
            if self.threads:
                self.last_seen = now
        return self.threads

    def check(self, left: int) -> None:
        if self.count() == 0 and time.monotonic() - self.last_seen > self.timeout:
            raise ClusterError(f"no Dask worker on the scheduler at {self.client.scheduler.address} for "
                               f"{self.timeout:g} s; {left} trial(s) not converted (a rerun "
                               "finishes them)")  # fmt: skip


def _ready(ac: Any, wait: float) -> list:
    """The futures of ``ac`` that have finished, waiting up to ``wait`` s for the first."""
    deadline = time.monotonic() + wait
    cond = getattr(ac, "thread_condition", None)
    while not ac.has_ready():
        left = deadline - time.monotonic()
        if left <= 0:
            return []
        if cond is not None:
            with cond:
                cond.wait(timeout=min(left, 0.05))
        else:  # pragma: no cover - another distributed
            time.sleep(min(left, 0.01))
    return list(ac.next_batch(block=False))


def run_batch(client: Any, in_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str],
              options: Any = None, *, progress: bool = True, stream: Any = None,
              timeout: float = DEFAULT_TIMEOUT, in_flight: int | None = None) -> tuple[list, int]:  # fmt: skip
    """Convert every trial under ``in_dir`` into ``out_dir`` on the Dask cluster of ``client``.

    The promises of the local batch (:func:`smplmocap.batch.local.run_batch`): outputs that
    exist are skipped (unless ``options.overwrite``) so a rerun finishes what is left; each output
    is written atomically by this process; a bad trial is a failed :class:`TrialResult` naming the
    client's path and the batch goes on; Ctrl-C cancels what is still queued. The ``.npz`` bytes
    are those of the local batch when the workers have the same libraries.

    options : a :class:`~smplmocap.batch.local.ConvertOptions` (default: its defaults).
    timeout : seconds to wait for a first worker, and for one to come back when all have left.
    in_flight : trials submitted at once (default twice the cluster's threads, at least 2):
        what bounds the memory of the client and the scheduler.
    Returns (results of the trials attempted, number skipped as existing). Raises
    :class:`ClusterError` for a cluster that cannot run the batch.
    """
    distributed = _distributed()
    options = options if options is not None else ConvertOptions()
    out_root = Path(out_dir)
    todo, skipped = plan_batch(in_dir, out_root, options)
    results: list = []
    if not todo:
        return results, skipped
    _wait_for_workers(client, timeout)
    plugin = make_plugin(options)
    _register(client, plugin)
    bar = progress_bar(len(todo), progress, stream)
    try:
        _drive(client, distributed, plugin, todo, options, results, bar, timeout, in_flight)
    finally:
        if bar is not None:
            bar.close()
        _unregister(client, plugin.name)
        clean_stale_temps(out_root)
    return results, skipped


def _register(client: Any, plugin: Any) -> None:
    try:
        with _quiet_dask():
            client.register_plugin(plugin, name=plugin.name)
    except ClusterError:
        _unregister(client, plugin.name)
        raise
    except Exception as exc:  # noqa: BLE001 - a worker could not even unpickle it
        _unregister(client, plugin.name)
        raise ClusterError(f"a Dask worker cannot take the batch's set-up ({type(exc).__name__}: "
                           f"{_one_line(exc)}); install smplmocap, as on the client, on every "
                           "worker") from None  # fmt: skip


def _unregister(client: Any, name: str) -> None:
    try:
        with _quiet_dask():
            client.unregister_worker_plugin(name)
    except Exception as exc:  # noqa: BLE001 - the batch is over either way
        log.debug("could not remove the worker plugin %s: %s", name, exc)


def _drive(client, distributed, plugin, todo, options, results, bar, timeout, in_flight) -> None:
    remote = dataclasses.replace(
        options, model=None,
        joint_map=None if isinstance(options.joint_map, (str, os.PathLike)) else options.joint_map,
    )  # fmt: skip
    # longest first (AMC size ~ frames), so that no long trial is left running alone at the end
    queue: Iterator = iter(sorted(todo, key=lambda t: -file_size(t.amc)))
    token = uuid.uuid4().hex[:8]
    workers = _Workers(client, timeout)
    ac = distributed.as_completed(loop=client.loop)
    running: dict[Any, Any] = {}
    left = len(todo)
    submitted = 0
    # trials that came back KilledWorker: a worker that died ran them, or only held them queued
    # beside the trial that killed it; each runs once more at the end, alone on the cluster
    suspects: list = []
    alone: set = set()
    try:
        while True:
            limit = 1 if alone else in_flight or max(2, 2 * workers.count())
            while len(running) < limit:
                t = next(queue, None)
                if t is None and suspects and not running:
                    t = suspects.pop(0)
                    alone.add(t.out)
                if t is None:
                    break
                job = _prepare(t, options, remote)
                if not isinstance(job, _Job):
                    results.append(job)
                    left -= 1
                    tick(bar, job)
                    continue
                submitted += 1  # the key names the trial: equal files are tasks of their own
                key = f"smplmocap-convert-{token}-{submitted}-{t.out.name}"
                fut = client.submit(convert_remote, plugin.name, job, key=key, pure=False)
                running[fut] = t
                ac.add(fut)
            if not running:
                return
            done = _ready(ac, 1.0)
            if not done:
                workers.check(left)
                continue
            for fut in done:
                t = running.pop(fut)
                res = _collect(distributed, fut, t, options)
                if res.error.startswith(_KILLED) and t.out not in alone:
                    suspects.append(t)
                    continue
                if res.error.startswith(_KILLED):
                    res = dataclasses.replace(res, error=res.error + ", also when it ran alone")
                results.append(res)
                left -= 1
                tick(bar, res)
    except BaseException:  # Ctrl-C, SIGTERM, a refused worker: nothing queued may still run
        if running:
            with _quiet_dask():
                try:
                    client.cancel(list(running))
                except Exception as exc:  # noqa: BLE001
                    log.debug("could not cancel %d task(s): %s", len(running), exc)
        raise


_KILLED = "KilledWorker: "


def _prepare(t: Any, options: Any, remote: Any) -> Any:
    """The :class:`_Job` of a trial, or its failed result when it cannot be sent (no ASF beside
    the AMC, an output that cannot be written, an input that cannot be read)."""
    if t.asf is None:
        return run_one(t, options)  # the local batch's message, without a worker
    try:
        check_can_write(t.out, overwrite=options.overwrite)
        bvh = t.amc.suffix.lower() == ".bvh"
        asf = _File(str(t.asf), t.asf.read_bytes())
        amc = None if bvh else _File(str(t.amc), t.amc.read_bytes())
    except (SmplmocapError, OSError) as exc:
        return TrialResult(str(t.amc), False, 0, 0.0, f"{type(exc).__name__}: {exc}")
    return _Job(asf=asf, amc=amc, out=str(t.out), options=remote)


def _collect(distributed: Any, fut: Any, t: Any, options: Any) -> Any:
    """The result of a finished task, its output written (atomically)."""
    try:
        out = fut.result()
    except distributed.KilledWorker as exc:
        n = exc.allowed_failures + 1 if isinstance(exc.allowed_failures, int) else 0
        tries = "once" if n == 1 else f"{n} times" if n else "several times"
        return TrialResult(str(t.amc), False, 0, 0.0,
                           f"{_KILLED}the Dask worker running it died {tries} (killed, or out of "
                           "memory: the scheduler's allowed-failures)")  # fmt: skip
    except ImportError as exc:  # the task could not be unpickled: no smplmocap there
        raise ClusterError(f"a Dask worker cannot run the batch ({type(exc).__name__}: "
                           f"{_one_line(exc)}); install smplmocap, as on the client, on every "
                           "worker") from None  # fmt: skip
    except (Exception, asyncio.CancelledError) as exc:  # noqa: BLE001 - cancelled on the cluster, lost, ...
        return TrialResult(str(t.amc), False, 0, 0.0, f"{type(exc).__name__}: {_one_line(exc)}")
    finally:
        fut.release()
    if out[0] == "refused":
        raise ClusterError(f"{out[1]}; the batch stopped before running a trial there (the outputs "
                           "written are kept; a rerun finishes the rest)")  # fmt: skip
    if out[0] == "error":
        return TrialResult(str(t.amc), False, 0, out[2], out[1])
    _, data, frames, seconds, despiked = out
    try:
        with atomic_open(t.out, "wb", overwrite=options.overwrite) as fh:
            fh.write(data)
    except (SmplmocapError, OSError) as exc:
        return TrialResult(str(t.amc), False, 0, seconds, f"{type(exc).__name__}: {exc}")
    return TrialResult(str(t.amc), True, frames, seconds, despiked=despiked)
