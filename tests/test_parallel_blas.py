"""BLAS thread control of the forward pass (:mod:`smplmocap.body._parallel`): NumPy's OpenBLAS goes to
one thread inside ``single_threaded_blas`` and back after; SciPy's keeps its threads; without
threadpoolctl nothing is switched and the forward pass still runs."""

from __future__ import annotations

import ctypes
import glob
import os
import subprocess
import sys
import threading

import numpy as np
import pytest
from conftest import ROOT, require_module

from smplmocap.body import _parallel


def _numpy_openblas_by_hand():
    """get_num_threads of the OpenBLAS in the ``numpy.libs`` folder of a NumPy wheel, loaded with
    ctypes from its symbol names (independent of threadpoolctl), or skip when NumPy has none."""
    site = os.path.dirname(os.path.dirname(np.__file__))
    paths = sorted(glob.glob(os.path.join(site, "numpy.libs", "*openblas*.so*")))
    if not paths:
        pytest.skip("this NumPy carries no OpenBLAS of its own (not a manylinux wheel)")
    lib = ctypes.CDLL(paths[0])  # already loaded by NumPy: the same library
    for name in ("scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_",
                 "scipy_openblas_get_num_threads", "openblas_get_num_threads"):  # fmt: skip
        fn = getattr(lib, name, None)
        if fn is not None:
            fn.restype = ctypes.c_int
            return fn
    pytest.fail(f"{paths[0]}: no get_num_threads symbol")


def test_numpys_openblas_is_switched_to_one_thread_and_back():
    threadpoolctl = require_module("threadpoolctl", "pip install threadpoolctl")
    by_hand = _numpy_openblas_by_hand()
    fns = _parallel.numpy_openblas()
    assert fns is not None
    others = [lib for lib in threadpoolctl.ThreadpoolController().select(user_api="blas").lib_controllers
              if "numpy" not in lib.filepath]  # fmt: skip
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):  # two threads before, anywhere
        assert by_hand() == fns[0]() == 2
        with _parallel.single_threaded_blas() as ok:
            assert ok and by_hand() == 1
            with _parallel.single_threaded_blas() as inner:  # nested: one switch
                assert inner and by_hand() == 1
            assert by_hand() == 1  # still inside the outer block
            assert all(lib.get_num_threads() == 2 for lib in others)  # SciPy's keeps its threads
        assert by_hand() == 2


def test_concurrent_blocks_restore_the_count_once_the_last_leaves():
    threadpoolctl = require_module("threadpoolctl", "pip install threadpoolctl")
    by_hand = _numpy_openblas_by_hand()
    entered, release = threading.Barrier(3), threading.Event()

    def block():
        with _parallel.single_threaded_blas():
            entered.wait()
            release.wait()

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        threads = [threading.Thread(target=block, daemon=True) for _ in range(2)]
        for t in threads:
            t.start()
        try:
            entered.wait(timeout=30)
            inside = by_hand()  # both worker threads are in their blocks
        finally:
            release.set()
            for t in threads:
                t.join(timeout=30)
        assert inside == 1
        assert by_hand() == 2


def test_a_block_in_a_worker_thread_switches_the_process_wide_pool():
    """threadpoolctl 3.8 ignores a change from any thread but the first to make one; a forward
    pass on a worker thread (after one on the main thread) must still get one BLAS thread."""
    threadpoolctl = require_module("threadpoolctl", "pip install threadpoolctl")
    by_hand = _numpy_openblas_by_hand()
    seen = []

    def block():
        with _parallel.single_threaded_blas():
            seen.append(by_hand())

    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):  # the main thread first
        with _parallel.single_threaded_blas():
            seen.append(by_hand())
        t = threading.Thread(target=block)
        t.start()
        t.join(timeout=30)
        seen.append(by_hand())
    assert seen == [1, 1, 2]


def test_without_threadpoolctl_nothing_is_switched_and_the_forward_pass_runs():
    code = (
        "import sys; sys.modules['threadpoolctl'] = None\n"
        "import numpy as np\n"
        "from smplmocap.body import _parallel\n"
        "from smplmocap.smpl_model import SMPLModel\n"
        "assert _parallel.numpy_openblas() is None\n"
        "with _parallel.single_threaded_blas() as ok:\n"
        "    assert ok is False\n"
        "m = SMPLModel.load()\n"
        "out = m.forward(np.full((300, 72), 0.1))\n"
        "print(out.vertices.shape)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "SMPLMOCAP_THREADS": "2"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, check=False)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("(300, ")
