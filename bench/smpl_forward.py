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


def time_per_call(fn, *, min_time: float = 0.2) -> float:
    """Seconds per call of ``fn``, from a loop that runs for at least ``min_time`` (>= 1 call)."""
    n = 0
    t0 = time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t0
        if dt >= min_time:
            return dt / n


def interleaved_medians(fns: list, *, repeat: int, min_time: float = 0.2) -> list[list[float]]:
    """Time every function ``repeat`` times, alternating between them (so that load from other
    processes on a noisy machine hits all of them alike); returns the per-run times of each."""
    for fn in fns:
        fn()  # warm up
    runs: list[list[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, fn in enumerate(fns):
            runs[i].append(time_per_call(fn, min_time=min_time))
    return runs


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
    """(batch, per-run seconds per call for smplmocap, the same for smplx or None), interleaved."""
    pose = (rng.normal(scale=0.4, size=(b, 72))).astype(np.float32)
    betas = rng.normal(size=10).astype(np.float32)
    trans = rng.normal(size=(b, 3)).astype(np.float32)
    big = b >= 1000
    min_time = 0.0 if big else 0.2
    if b == 1:
        run_ours = lambda: ours.pose_frame(pose[0], betas, trans[0])
    else:
        run_ours = lambda: ours.forward(pose, betas, trans)
    if not have_smplx:
        (t_ours,) = interleaved_medians([run_ours], repeat=repeat, min_time=min_time)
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
    if b == 1:
        err = max(err, float(np.abs(ref_v[0] - ours.pose_frame(pose[0], betas, trans[0])[0]).max()))
    if err > 1e-4:
        raise SystemExit(f"smplx and smplmocap disagree by {err} m at batch {b}")
    t_ours, t_ref = interleaved_medians([run_ours, run_ref], repeat=3 if big else repeat,
                                        min_time=min_time)  # fmt: skip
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
    print(f"medians of {repeat} interleaved runs (3 at batch >= 1000); load average now "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip
    print("| batch | smplmocap fps | smplmocap ms/call | smplx fps | smplx ms/call | ratio |")
    print("|---:|---:|---:|---:|---:|---:|")
    med = {}
    for b, runs_ours, runs_ref in rows:
        t_ours = statistics.median(runs_ours)
        t_ref = None if runs_ref is None else statistics.median(runs_ref)
        med[b] = (t_ours, t_ref)
        if t_ref is None:
            print(f"| {b} | {b / t_ours:,.0f} | {t_ours * 1e3:.3f} | n/a | n/a | n/a |")
        else:
            print(f"| {b} | {b / t_ours:,.0f} | {t_ours * 1e3:.3f} | {b / t_ref:,.0f} | {t_ref * 1e3:.3f} | "
                  f"{t_ref / t_ours:.2f}x |")  # fmt: skip
    print()
    print("run-to-run spread of smplmocap (min / max ms per call): " + "; ".join(
        f"batch {b}: {min(r) * 1e3:.3f} / {max(r) * 1e3:.3f}" for b, r, _ in rows))  # fmt: skip
    peak, size = memory_10k(ours)
    print()
    print(f"10,000 frames in one forward call: peak {peak:,.0f} MB traced (the result itself is {size:,.0f} MB)")
    print("batch 1 uses SMPLModel.pose_frame (the viewer's per-frame path); others SMPLModel.forward.")
    print()
    print("targets (medians above):")
    verdicts = []
    if 1 in med:
        t1 = med[1][0] * 1e3
        verdicts.append((t1 <= 0.5, f"single frame <= 0.5 ms: {t1:.3f} ms"))
    for b in (256, 4096):
        if b in med:
            fps = b / med[b][0]
            verdicts.append((fps >= 8000, f">= 8,000 frames/s at batch {b}: {fps:,.0f}"))
    if have_smplx:
        for b, (t_ours, t_ref) in med.items():
            verdicts.append((t_ref / t_ours >= 2.0, f">= 2x smplx at batch {b}: {t_ref / t_ours:.2f}x"))
    else:
        print("  (smplx not installed: the ratio targets were not measured)")
    for ok, text in verdicts:
        print(f"  {'PASS' if ok else 'FAIL'}  {text}")
    if peak > 2000:
        print(f"  FAIL  10,000 frames in well under 2 GB: {peak:,.0f} MB")
    else:
        print(f"  PASS  10,000 frames in well under 2 GB: {peak:,.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
