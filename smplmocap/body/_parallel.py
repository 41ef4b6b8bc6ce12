"""Process-wide machinery of the body-model forward pass: backend choice, worker threads, BLAS threads.

Everything here is state of the process, not of a model, so that models stay immutable and can be
shared across threads:

- the backend: the optional Numba kernels (:mod:`smplmocap.body._kernels`) or NumPy alone, chosen by
  :func:`set_backend` or ``$SMPLMOCAP_BACKEND``; under ``"auto"`` :func:`backend_for` picks per
  batch size;
- one worker pool, :func:`run_in_parts`, which splits a range of frames over it (rebuilt in a
  forked child, which has none of the parent's threads);
- :func:`single_threaded_blas`, which switches NumPy's OpenBLAS (found by threadpoolctl among the
  libraries this process has loaded) to one thread for a block, so that one pipeline per core
  can run.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import logging
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .._optional import optional, require
from ..errors import MissingDependencyError

log = logging.getLogger(__name__)

__all__ = [
    "BACKENDS",
    "backend",
    "backend_for",
    "default_workers",
    "kernels_for",
    "numpy_openblas",
    "run_in_parts",
    "set_backend",
    "single_threaded_blas",
]

BACKENDS = ("auto", "numba", "numpy")

#: Batch sizes (inclusive frame ranges) that "auto" runs on the Numba kernels; the others run on
#: NumPy alone. Set from bench/smpl_forward.py (each backend in its own process, so that one's
#: spinning BLAS threads never slow the other) over batches of 1 to 4096 frames on 2 cores:
#: - one frame (SMPLModel.pose_frame): the compiled prep replaces about 40 small NumPy calls;
#: - 2 to 31 frames: both run one pipeline around the threaded pose-blend GEMM; the compiled
#:   skinning, split over the cores, was as fast or faster, and steadier under load;
#: - 32 to 128 frames: one single-threaded pipeline per core over vertex ranges (the model's
#:   ``_VERTEX_SPLIT_FRAMES``), which reads the pose blend shapes once per call, led NumPy's one
#:   threaded pipeline and the frame pipelines on both the SMPL and the SMPL-X sizes;
#: - more frames: one pipeline per core with the compiled sparse skinning leads clearly.
#: So every size runs on Numba. A range measured faster on NumPy is left out of these ranges.
_AUTO_NUMBA_FRAMES: tuple[tuple[int, int], ...] = ((1, 1 << 62),)

_STATE: dict[str, Any] = {"choice": None, "kernels": None, "resolved": False}


def _choice() -> str:
    choice = _STATE["choice"] or os.environ.get("SMPLMOCAP_BACKEND", "auto").strip().lower() or "auto"
    if choice not in BACKENDS:
        log.warning("SMPLMOCAP_BACKEND=%r is not one of auto, numba, numpy; using auto", choice)
        choice = "auto"
    return choice


def _kernels() -> Any:
    """The :mod:`smplmocap.body._kernels` module, or None when the choice is NumPy or Numba is missing."""
    if _STATE["resolved"]:
        return _STATE["kernels"]
    choice = _choice()
    kernels: Any = None
    if choice == "numba":
        require("numba", "fast", why="the numba backend")
    if choice != "numpy" and optional("numba") is not None:
        # the compiled kernels are Numba's: loaded through _optional, as Numba itself
        kernels = require(f"{__package__}._kernels", "fast", why="the numba backend", package="numba")
    elif choice == "auto":
        log.debug("Numba is not installed; the SMPL forward pass uses NumPy only")
    _STATE.update(kernels=kernels, resolved=True, auto=choice == "auto")
    return kernels


def kernels_for(frames: int) -> Any:
    """The compiled kernels module to use for a batch of ``frames`` frames, or None for NumPy."""
    kernels = _kernels()
    if kernels is None or not _STATE["auto"]:
        return kernels
    return kernels if any(lo <= frames <= hi for lo, hi in _AUTO_NUMBA_FRAMES) else None


def backend() -> str:
    """The forward-pass backend in use: ``"numba"`` (the optional compiled kernels) or ``"numpy"``.

    ``"numba"`` when Numba is installed (``pip install 'smplmocap[fast]'``), unless
    ``SMPLMOCAP_BACKEND=numpy`` is set or :func:`set_backend` chose otherwise. Under ``"auto"``
    the batch sizes left out of ``_AUTO_NUMBA_FRAMES`` run on NumPy; :func:`backend_for` tells.
    Both give the same results to float rounding.
    """
    return "numpy" if _kernels() is None else "numba"


def backend_for(frames: int) -> str:
    """The backend that runs a forward pass of ``frames`` frames: ``"numba"`` or ``"numpy"``."""
    return "numpy" if kernels_for(frames) is None else "numba"


def set_backend(name: str) -> str:
    """Choose the forward-pass backend: ``"auto"``, ``"numba"`` or ``"numpy"``; returns :func:`backend`.

    Raises :class:`~smplmocap.errors.MissingDependencyError` for ``"numba"`` without Numba, and
    then keeps the previous choice.
    """
    name = str(name).strip().lower()
    if name not in BACKENDS:
        raise ValueError(f"backend {name!r} is not one of 'auto', 'numba', 'numpy'")
    previous = dict(_STATE)
    _STATE.update(choice=name, resolved=False)
    try:
        return backend()
    except MissingDependencyError:
        _STATE.clear()
        _STATE.update(previous)
        raise


# ---- worker threads ----------------------------------------------------------------------------

_POOL: ThreadPoolExecutor | None = None
_BLAS_LOCK = threading.Lock()
_BLAS_STATE = {"depth": 0, "saved": 0}


def default_workers() -> int:
    """Threads for batched forward passes: $SMPLMOCAP_THREADS, else min(2, CPUs)."""
    env = os.environ.get("SMPLMOCAP_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, min(2, os.cpu_count() or 1))


def _after_fork_in_child() -> None:
    """A forked child has none of the parent's worker threads: start afresh."""
    global _POOL, _BLAS_LOCK
    _POOL = None
    _BLAS_LOCK = threading.Lock()
    _BLAS_STATE["depth"] = 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers < workers:
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="smplmocap")
    return _POOL


def run_in_parts(fn: Callable[[int, int], Any], total: int, parts: int) -> None:
    """Call ``fn(lo, hi)`` over ``parts`` contiguous ranges of ``range(total)``: the first range in
    this thread, the others on the worker pool at the same time; returns when all are done."""
    parts = max(1, min(parts, total))
    bounds = [round(i * total / parts) for i in range(parts + 1)]
    jobs = [_pool(parts - 1).submit(fn, lo, hi) for lo, hi in itertools.pairwise(bounds[1:])] if parts > 1 else []
    fn(bounds[0], bounds[1])
    for job in jobs:
        job.result()


# ---- BLAS threads ------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def numpy_openblas() -> tuple[Callable[[], int | None], Callable[[int], Any]] | None:
    """(get_num_threads, set_num_threads) of the OpenBLAS that NumPy's matmul uses, or None.

    Found by threadpoolctl among the libraries this process has loaded: the OpenBLAS inside
    NumPy's own install (SciPy ships another, which keeps its threads). Used to run the batched
    forward pass as one single-threaded BLAS pipeline per core: on two cores that beats one
    pipeline with two-threaded GEMMs, because NumPy's elementwise steps then run on both cores
    too. None without threadpoolctl (a dependency of the package, imported through
    :mod:`smplmocap._optional` so that the core still imports with NumPy and SciPy alone) or
    when NumPy uses another BLAS: the forward pass then runs one pipeline on the BLAS's threads.
    """
    threadpoolctl = optional("threadpoolctl")
    if threadpoolctl is None:
        log.debug("threadpoolctl is not installed: BLAS threads are left as they are")
        return None
    np_dir = os.path.dirname(os.path.dirname(np.__file__))
    openblas = threadpoolctl.ThreadpoolController().select(internal_api="openblas")
    libs = [lib for lib in openblas.lib_controllers if "numpy" in lib.filepath]
    if not libs:
        return None
    lib = min(libs, key=lambda lib: not lib.filepath.startswith(np_dir))  # NumPy's own first
    # threadpoolctl >= 3.8 lets only one "controlling" thread change a process-wide OpenBLAS pool
    # and ignores the others; here the switch is shared by every thread that runs a forward pass
    # (under _BLAS_LOCK: the first to enter sets, the last to leave restores, not always the same
    # thread), so each change is made from whichever thread makes it, leaving no thread in control.
    release = getattr(type(lib), "clear_controlling_thread", None)

    def set_num_threads(n: int) -> None:
        if release is not None:
            release(force=True)
        lib.set_num_threads(n)
        if release is not None:
            release(force=True)

    return lib.get_num_threads, set_num_threads


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[bool]:
    """Make NumPy's OpenBLAS single-threaded for the block; yields False if that is not possible.

    Nested and concurrent blocks share one switch: the thread count is saved by the first to enter
    and restored by the last to leave.
    """
    fns = numpy_openblas()
    if fns is None:
        yield False
        return
    get, set_ = fns
    with _BLAS_LOCK:
        if _BLAS_STATE["depth"] == 0:
            _BLAS_STATE["saved"] = int(get() or 0)
            set_(1)
        _BLAS_STATE["depth"] += 1
    try:
        yield True
    finally:
        with _BLAS_LOCK:
            _BLAS_STATE["depth"] -= 1
            if _BLAS_STATE["depth"] == 0 and _BLAS_STATE["saved"] > 1:
                set_(_BLAS_STATE["saved"])
