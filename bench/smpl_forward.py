"""Benchmark: SMPL forward pass (with pose blend shapes), smplmocap NumPy vs smplx (PyTorch CPU).

Builds a synthetic model the size of SMPL (6890 vertices, 13776 faces, random dense posedirs,
<= 4 skin weights per vertex, sparse J_regressor), writes it in the official .pkl layout, and
times both libraries loading that same file, at batch sizes 1, 32, 256 and 4096, float32.
Prints frames per second (median of several runs) and the ratio. smplx is optional
(``pip install 'smplmocap[bench]'``); without it only smplmocap's figures are printed.

Run: ``python bench/smpl_forward.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from smplmocap.smpl_model import SMPL_PARENTS, SMPLModel

N_VERTS = 6890
N_FACES = 13776


def synthetic_smpl(seed: int = 0) -> SMPLModel:
    """A random model with SMPL's sizes (not a body: only the array sizes and sparsity matter)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(scale=0.3, size=(N_VERTS, 3))
    w = np.zeros((N_VERTS, 24))
    for k in range(4):
        w[np.arange(N_VERTS), rng.integers(0, 24, N_VERTS)] += rng.random(N_VERTS)
    w /= w.sum(1, keepdims=True)
    jr = rng.random((24, N_VERTS)) * (rng.random((24, N_VERTS)) < 0.02)
    jr /= jr.sum(1, keepdims=True)
    faces = rng.integers(0, N_VERTS, size=(N_FACES, 3)).astype(np.int32)
    return SMPLModel(
        v_template=v, shapedirs=rng.normal(scale=0.01, size=(N_VERTS, 3, 10)),
        posedirs=rng.normal(scale=0.01, size=(N_VERTS, 3, 207)), J_regressor=jr, weights=w,
        parents=SMPL_PARENTS, faces=faces, gender="neutral", dtype=np.float64,
    )  # fmt: skip


def median_time(fn, *, repeat: int, min_time: float = 0.2) -> float:
    """Median over ``repeat`` runs of the time of one call (each run loops for >= min_time)."""
    fn()  # warm up
    times = []
    for _ in range(repeat):
        n = 0
        t0 = time.perf_counter()
        while True:
            fn()
            n += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        times.append(dt / n)
    return statistics.median(times)


def blas_info() -> str:
    try:
        from threadpoolctl import threadpool_info

        return ", ".join(f"{d.get('internal_api')} {d.get('architecture')} x{d.get('num_threads')}"
                         for d in threadpool_info())  # fmt: skip
    except ImportError:
        from smplmocap.smpl_model import _numpy_openblas

        fns = _numpy_openblas()
        return f"NumPy's OpenBLAS x{fns[0]()}" if fns else "unknown (threadpoolctl not installed)"


def bench_batch(b: int, ours: SMPLModel, model_file: Path, rng, repeat: int, have_smplx: bool):
    """(batch, seconds per call for smplmocap, seconds per call for smplx or None)."""
    pose = (rng.normal(scale=0.4, size=(b, 72))).astype(np.float32)
    betas = rng.normal(size=10).astype(np.float32)
    trans = rng.normal(size=(b, 3)).astype(np.float32)
    big = b >= 1000
    if b == 1:
        t_ours = median_time(lambda: ours.pose_frame(pose[0], betas, trans[0]), repeat=repeat)
    else:
        t_ours = median_time(lambda: ours.forward(pose, betas, trans), repeat=repeat,
                             min_time=0.0 if big else 0.2)  # fmt: skip
    if not have_smplx:
        return b, t_ours, None
    import smplx
    import torch

    sm = smplx.SMPL(model_path=str(model_file), batch_size=b, num_betas=10)
    sm.eval()
    tp = torch.from_numpy(pose)
    tb = torch.from_numpy(np.tile(betas, (b, 1)))
    tt = torch.from_numpy(trans)

    def run_ref():
        with torch.no_grad():
            return sm(betas=tb, global_orient=tp[:, :3], body_pose=tp[:, 3:], transl=tt)

    # the same answer first (vertices within float32 noise), then the time
    ref_v = run_ref().vertices.numpy()
    mine = ours.forward(pose, betas, trans).vertices
    err = float(np.abs(ref_v - mine).max())
    if err > 1e-4:
        raise SystemExit(f"smplx and smplmocap disagree by {err} m at batch {b}")
    t_ref = median_time(run_ref, repeat=2 if big else repeat, min_time=0.0 if big else 0.2)
    return b, t_ours, t_ref


def memory_10k(ours: SMPLModel) -> tuple[float, float]:
    """Peak traced memory (MB) of a 10,000-frame forward pass, and the result's size (MB)."""
    import tracemalloc

    pose = np.random.default_rng(2).normal(scale=0.4, size=(10_000, 72)).astype(np.float32)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        out = ours.forward(pose)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    size = out.vertices.nbytes + out.joints.nbytes + out.glob_transforms.nbytes
    return peak / 1e6, size / 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--batches", type=int, nargs="*", default=[1, 32, 256, 4096])
    ap.add_argument("--torch-threads", type=int, default=2, help="torch.set_num_threads (default 2)")
    args = ap.parse_args(argv)
    repeat = 3 if args.quick else 5
    tmp = Path(tempfile.mkdtemp(prefix="smpl_bench_"))
    try:
        return _run(args, repeat, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run(args: argparse.Namespace, repeat: int, tmp: Path) -> int:
    model_file = tmp / "SMPL_SYNTH_NEUTRAL.pkl"
    synth = synthetic_smpl()
    synth.save_pkl(model_file)  # the official layout (J_regressor sparse, kintree root 2**32-1)
    synth.save_npz(model_file.with_suffix(".npz"))  # the smplx .npz layout
    ours = SMPLModel.load(model_file, dtype=np.float32)
    same = SMPLModel.load(model_file.with_suffix(".npz"), dtype=np.float32)
    assert np.array_equal(same.posedirs, ours.posedirs) and np.array_equal(same.weights, ours.weights)
    rng = np.random.default_rng(1)

    try:
        import smplx  # noqa: F401
        import torch

        torch.set_num_threads(args.torch_threads)
        have_smplx = True
    except ImportError:
        have_smplx = False

    print(f"model: {model_file.name} ({N_VERTS} vertices, {N_FACES} faces, 207 dense posedirs), float32")
    print(f"numpy {np.__version__}; BLAS: {blas_info()}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE')}; "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
    if have_smplx:
        print(f"torch {torch.__version__} ({torch.get_num_threads()} threads), smplx on the same file")
    rows = []
    for b in args.batches:
        rows.append(bench_batch(b, ours, model_file, rng, repeat, have_smplx))
        print(f"  batch {b}: done", flush=True)
    print()
    print("| batch | smplmocap fps | smplmocap ms/call | smplx fps | smplx ms/call | ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    for b, t_ours, t_ref in rows:
        fps = b / t_ours
        if t_ref is None:
            print(f"| {b} | {fps:,.0f} | {t_ours * 1e3:.3f} | n/a | n/a | n/a |")
        else:
            print(f"| {b} | {fps:,.0f} | {t_ours * 1e3:.3f} | {b / t_ref:,.0f} | {t_ref * 1e3:.3f} | "
                  f"{t_ref / t_ours:.2f}x |")  # fmt: skip
    peak, size = memory_10k(ours)
    print()
    print(f"10,000 frames in one forward call: peak {peak:,.0f} MB traced (the result itself is {size:,.0f} MB)")
    print("batch 1 uses SMPLModel.pose_frame (the viewer's per-frame path); others SMPLModel.forward.")
    print("targets: >= 2x smplx at every batch, >= 8000 fps batched, <= 0.5 ms single frame")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
