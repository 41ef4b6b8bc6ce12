"""Benchmark: SMPL and SMPL-X forward passes (with pose blend shapes), smplmocap vs smplx (PyTorch CPU).

Builds synthetic models the size of SMPL (6890 vertices, 13776 faces, 24 joints) and of SMPL-X
(10,475 vertices, 20,908 faces, 55 joints, 10 shape + 10 expression components), with random
dense posedirs, <= 4 skin weights per vertex and a sparse J_regressor, writes them in the
official layouts (SMPL .pkl, SMPL-X .npz), and times both libraries loading the same file, at
batch sizes 1, 8, 16, 32, 64, 256 and 4096, float32. The SMPL-X rows pose all 55 joints
(axis-angle hands, smplx with ``use_pca=False, flat_hand_mean=True``) with shared betas and a per-frame expression;
smplx's SMPL-X forward also computes its face landmarks, which are part of what it costs a user:

- smplmocap with its default backend (``"auto"``: the optional Numba kernels when Numba is
  installed, at the batch sizes where they are faster; ``backend_for`` in the header says which);
- smplmocap with the Numba kernels forced (``set_backend("numba")``), with ``--all-backends``;
- smplmocap with NumPy alone (``set_backend("numpy")``), what a user without Numba gets;
- smplx (PyTorch, CPU, 2 threads), where torch and smplx are installed
  (``pip install 'smplmocap[bench]'``).

Each of the three runs in a process of its own, so that their thread pools (OpenBLAS, PyTorch's
OpenMP) never spin against each other; the parent alternates between them, round after round,
with a short pause between turns, so that load from elsewhere on a noisy machine hits all of
them alike. A turn starts with one untimed call (below 1000 frames; after a pause the first
calls run measurably slower on this VM, for every library), then times single calls; the
figure is the median over all calls of all rounds.
Before timing, the parent checks that the three give the same vertices.

Run: ``python bench/smpl_forward.py [--quick] [--all-backends] [--batches 1 8 32 256 4096]
[--models smpl smplx]``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import cpu_name

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from smplmocap.body.families import SMPLX
from smplmocap.smpl_model import SMPL_PARENTS, SMPLModel

#: family -> (vertices, faces, joints)
SIZES = {"smpl": (6890, 13776, 24), "smplx": (10475, 20908, 55)}
N_VERTS, N_FACES = SIZES["smpl"][:2]


def smplx_parents() -> np.ndarray:
    """SMPL-X's tree: SMPL's 22 body joints, jaw and eyes under the head, each finger a chain of
    three from its wrist (left hand, then right)."""
    par = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15]
    for wrist in (20, 21):
        for _ in range(5):
            par += [wrist, len(par), len(par) + 1]
    return np.array(par)


def synthetic_model(family: str = "smpl", seed: int = 0) -> SMPLModel:
    """A random model with SMPL's or SMPL-X's sizes (not a body: only the array sizes and
    sparsity matter)."""
    rng = np.random.default_rng(seed)
    n, m, nj = SIZES[family]
    v = rng.normal(scale=0.3, size=(n, 3))
    w = np.zeros((n, nj))
    for k in range(4):
        w[np.arange(n), rng.integers(0, nj, n)] += rng.random(n)
    w /= w.sum(1, keepdims=True)
    jr = rng.random((nj, n)) * (rng.random((nj, n)) < 0.02)
    jr /= jr.sum(1, keepdims=True)
    faces = rng.integers(0, n, size=(m, 3)).astype(np.int32)
    extra = {}
    if family == "smplx":
        extra = {"expr_dirs": rng.normal(scale=0.01, size=(n, 3, 10)),
                 "hand_components": tuple(rng.normal(size=(45, 45)) for _ in range(2)),
                 "hand_mean": tuple(rng.normal(scale=0.2, size=45) for _ in range(2))}  # fmt: skip
    return SMPLModel(
        v_template=v, shapedirs=rng.normal(scale=0.01, size=(n, 3, 10)),
        posedirs=rng.normal(scale=0.01, size=(n, 3, 9 * (nj - 1))), J_regressor=jr, weights=w,
        parents=SMPL_PARENTS if family == "smpl" else smplx_parents(), faces=faces, gender="neutral",
        dtype=np.float64, **extra,
    )  # fmt: skip


def synthetic_smpl(seed: int = 0) -> SMPLModel:
    """A random model with SMPL's sizes."""
    return synthetic_model("smpl", seed)


def write_smplx_npz(model: SMPLModel, path: Path) -> None:
    """The SMPLX_*.npz layout: the model's keys plus the face landmark tables smplx reads."""
    rng = np.random.default_rng(5)
    d = model.to_dict()
    d.update(gender=np.array(model.gender), lmk_faces_idx=rng.integers(0, len(model.faces), 51),
             lmk_bary_coords=rng.dirichlet([1, 1, 1], size=51))  # fmt: skip
    np.savez(path, **d)


def inputs(batch: int, family: str = "smpl") -> tuple[np.ndarray, ...]:
    """The same pose (B, 3J), betas (10,), trans (B, 3) and, for SMPL-X, expression (B, 10),
    float32, in every worker."""
    rng = np.random.default_rng(1000 + batch)
    nj = SIZES[family][2]
    pose = rng.normal(scale=0.4, size=(batch, 3 * nj)).astype(np.float32)
    betas = rng.normal(size=10).astype(np.float32)
    trans = rng.normal(size=(batch, 3)).astype(np.float32)
    expression = rng.normal(size=(batch, 10)).astype(np.float32) if family == "smplx" else None
    return pose, betas, trans, expression


# ---- workers ----------------------------------------------------------------------------------


def _make_runner(lib: str, model_file: str, batch: int, torch_threads: int):
    """A zero-argument callable doing one forward pass of ``batch`` frames, and its vertices."""
    family = "smplx" if "SMPLX" in Path(model_file).name else "smpl"
    pose, betas, trans, expr = inputs(batch, family)
    if lib in ("auto", "numba", "numpy"):
        from smplmocap import smpl_model

        smpl_model.set_backend(lib)
        model = SMPLModel.load(model_file, dtype=np.float32)
        assert model.family == family
        if batch == 1:  # the viewer's per-frame path
            e0 = None if expr is None else expr[0]
            run = lambda: model.pose_frame(pose[0], betas, trans[0], expression=e0)
            verts = lambda: run()[0][None]
        else:
            run = lambda: model.forward(pose, betas, trans, expression=expr)
            verts = lambda: run().vertices
        return run, verts
    import smplx
    import torch

    torch.set_num_threads(torch_threads)
    tp, tt = torch.from_numpy(pose), torch.from_numpy(trans)
    tb = torch.from_numpy(np.tile(betas, (batch, 1)))
    if family == "smpl":
        sm = smplx.SMPL(model_path=model_file, batch_size=batch, num_betas=10)
        kw = {"global_orient": tp[:, :3], "body_pose": tp[:, 3:]}
    else:
        sm = smplx.SMPLX(model_path=model_file, ext="npz", batch_size=batch, num_betas=10,
                         num_expression_coeffs=10, use_pca=False, flat_hand_mean=True)  # fmt: skip
        part = {name: tp[:, 3 * s.start : 3 * s.stop] for name, s in
                ((n, SMPLX.segment(n)) for n, _, _ in SMPLX.segments)}  # fmt: skip
        kw = {"global_orient": part["global_orient"], "body_pose": part["body"], "jaw_pose": part["jaw"],
              "leye_pose": part["left_eye"], "reye_pose": part["right_eye"],
              "left_hand_pose": part["left_hand"], "right_hand_pose": part["right_hand"],
              "expression": torch.from_numpy(expr)}  # fmt: skip
    sm.eval()

    def run():
        with torch.no_grad():
            return sm(betas=tb, transl=tt, **kw)

    return run, lambda: run().vertices.numpy()


def _worker(conn, lib: str, model_file: str, torch_threads: int) -> None:
    """Serve ("setup", batch) -> info, ("verts",) -> array, ("time", calls, warmup) -> [s], ("stop",)."""
    run = verts = None
    while True:
        msg = conn.recv()
        if msg[0] == "stop":
            return
        try:
            if msg[0] == "setup":
                run, verts = _make_runner(lib, model_file, msg[1], torch_threads)
                run()  # warm up (Numba loads its cache or compiles here)
                conn.send(("ok", _describe(lib, msg[1])))
            elif msg[0] == "verts":
                conn.send(("ok", verts()))
            elif msg[0] == "time":
                for _ in range(msg[2]):  # untimed warm-up calls: the turn starts after a pause
                    run()
                times = []
                for _ in range(msg[1]):
                    t0 = time.perf_counter()
                    run()
                    times.append(time.perf_counter() - t0)
                conn.send(("ok", times))
        except Exception as exc:  # noqa: BLE001 - reported to the parent
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


def _describe(lib: str, batch: int) -> str:
    if lib in ("auto", "numba", "numpy"):
        from smplmocap.body._parallel import backend_for, numpy_openblas

        fns = numpy_openblas()
        threads = fns[0]() if fns else "?"
        return (f"smplmocap set_backend({lib!r}): batch {batch} runs on {backend_for(batch)}, "
                f"numpy {np.__version__}, OpenBLAS threads {threads}")  # fmt: skip
    import torch

    return f"smplx, torch {torch.__version__} ({torch.get_num_threads()} threads)"


class Worker:
    def __init__(self, ctx, lib: str, model_file: Path, torch_threads: int) -> None:
        self.lib = lib
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_worker, args=(child, lib, str(model_file), torch_threads), daemon=True
        )
        self.proc.start()

    def ask(self, *msg):
        self.conn.send(msg)
        status, value = self.conn.recv()
        if status != "ok":
            raise SystemExit(f"{self.lib} worker failed: {value}")
        return value

    def stop(self) -> None:
        self.conn.send(("stop",))
        self.proc.join(timeout=10)


# ---- the run ----------------------------------------------------------------------------------


def calls_per_turn(batch: int, quick: bool) -> tuple[int, int]:
    """(rounds, calls per turn) for a batch size: about 0.1-0.5 s of work per turn."""
    if batch == 1:
        return (5 if quick else 7), 400
    if batch <= 32:
        return (5 if quick else 7), 40
    if batch <= 256:
        return (5 if quick else 7), 5
    return (3 if quick else 5), 1


def memory_10k(model: SMPLModel) -> tuple[float, float]:
    """Peak traced memory (MB) of a 10,000-frame forward pass, and the result's size (MB)."""
    import tracemalloc

    pose = np.random.default_rng(2).normal(scale=0.4, size=(10_000, 72)).astype(np.float32)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        out = model.forward(pose)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    size = out.vertices.nbytes + out.joints.nbytes + out.glob_transforms.nbytes
    return peak / 1e6, size / 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer rounds")
    ap.add_argument("--batches", type=int, nargs="*", default=[1, 8, 16, 32, 64, 256, 4096])
    ap.add_argument(
        "--torch-threads", type=int, default=2, help="torch.set_num_threads (default 2)"
    )
    ap.add_argument("--pause", type=float, default=0.3, help="seconds between turns (default 0.3)")
    ap.add_argument("--all-backends", action="store_true", help="also time the Numba kernels forced")
    ap.add_argument("--models", nargs="*", choices=sorted(SIZES), default=["smpl", "smplx"],
                    help="body models to time (default: smpl smplx)")
    ap.add_argument("--smplx-max-batch", type=int, default=1024,
                    help="largest SMPL-X batch (default 1024: smplx.SMPLX holds (B, N, 4, 4) "
                         "transforms, 2.7 GB at 4096 frames)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="smpl_bench_"))
    try:
        return _run(args, tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _have(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def _run(args: argparse.Namespace, tmp: Path) -> int:
    for family in args.models:
        _run_family(args, tmp, family)
        print()
    return 0


def _model_file(tmp: Path, family: str) -> tuple[Path, SMPLModel]:
    """Write the synthetic model of ``family`` in its official layout; the file and the model
    smplmocap loads from it (float32)."""
    if family == "smplx":
        model_file = tmp / "SMPLX_SYNTH_NEUTRAL.npz"
        write_smplx_npz(synthetic_model("smplx"), model_file)
        return model_file, SMPLModel.load(model_file, dtype=np.float32)
    model_file = tmp / "SMPL_SYNTH_NEUTRAL.pkl"
    synth = synthetic_smpl()
    synth.save_pkl(model_file)  # the official layout (J_regressor sparse, kintree root 2**32-1)
    synth.save_npz(model_file.with_suffix(".npz"))  # the smplx .npz layout
    ours = SMPLModel.load(model_file, dtype=np.float32)
    same = SMPLModel.load(model_file.with_suffix(".npz"), dtype=np.float32)
    assert np.array_equal(same.posedirs, ours.posedirs) and np.array_equal(same.weights, ours.weights)
    return model_file, ours


def _run_family(args: argparse.Namespace, tmp: Path, family: str) -> None:
    batches = [b for b in args.batches if family == "smpl" or b <= args.smplx_max_batch]
    if family == "smplx" and len(batches) < len(args.batches):
        batches.append(args.smplx_max_batch)
    args = argparse.Namespace(**{**vars(args), "batches": sorted(set(batches))})
    model_file, ours = _model_file(tmp, family)
    libs = ["auto"] + (["numba"] if args.all_backends and _have("numba") else []) + ["numpy"]
    if _have("smplx") and _have("torch"):
        libs.append("smplx")
    ctx = mp.get_context("spawn")
    workers = {lib: Worker(ctx, lib, model_file, args.torch_threads) for lib in libs}
    nv, nf, nj = SIZES[family]
    extra = ", 10 shape + 10 expression components (expression per frame)" if family == "smplx" else ""
    print(f"model: {model_file.name} ({ours.name}: {nv} vertices, {nf} faces, {nj} joints, "
          f"{9 * (nj - 1)} dense posedirs{extra}), float32")  # fmt: skip
    print(f"CPU: {cpu_name()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; "
          "one process per library")  # fmt: skip
    times: dict[tuple[str, int], list[float]] = {}
    try:
        for b in args.batches:
            for lib, w in workers.items():
                desc = w.ask("setup", b)
                if b == args.batches[0] or lib == "auto":
                    print(f"  {lib}: {desc}")
            ref = None
            for lib, w in workers.items():  # the same answer first (float32 noise), then the time
                v = w.ask("verts")
                ref = v if ref is None else ref
                err = float(np.abs(v - ref).max())
                if err > 1e-4:
                    raise SystemExit(f"{lib} and {libs[0]} disagree by {err} m at batch {b}")
            rounds, calls = calls_per_turn(b, args.quick)
            for _ in range(rounds):
                for lib, w in workers.items():
                    time.sleep(args.pause)  # let the other processes' spinning threads go idle
                    times.setdefault((lib, b), []).extend(
                        w.ask("time", calls, 1 if b < 1000 else 0)
                    )
            print(f"  batch {b}: {rounds} rounds x {calls} calls each", flush=True)
    finally:
        for w in workers.values():
            w.stop()

    med = {key: statistics.median(v) for key, v in times.items()}
    smplx_name = "smplx.SMPLX" if family == "smplx" else "smplx"
    names = {"auto": "smplmocap", "numba": "smplmocap Numba", "numpy": "smplmocap NumPy-only", "smplx": smplx_name}
    print()
    print(f"{ours.name}: median seconds per call over all rounds; load average now "
          f"{os.getloadavg()[0]:.2f}")  # fmt: skip
    head = "| batch | " + " | ".join(f"{names[lib]} fps (ms/call)" for lib in libs)
    ratios = [lib for lib in libs if lib != "smplx"] if "smplx" in libs else []
    head += "".join(f" | {names[lib]} / {smplx_name}" for lib in ratios) + " |"
    print(head)
    print("|---:" * (1 + len(libs) + len(ratios)) + "|")
    for b in args.batches:
        row = f"| {b} | " + " | ".join(
            f"{b / med[lib, b]:,.0f} ({med[lib, b] * 1e3:.3f})" for lib in libs
        )
        row += "".join(f" | {med['smplx', b] / med[lib, b]:.2f}x" for lib in ratios) + " |"
        print(row)
    print()
    print("spread (10th / 90th percentile ms per call): " + "; ".join(
        f"{names[lib]} b{b}: {np.percentile(times[lib, b], 10) * 1e3:.3f} / {np.percentile(times[lib, b], 90) * 1e3:.3f}"
        for b in args.batches for lib in libs if lib != "smplx"))  # fmt: skip
    peak = None
    if family == "smpl":
        peak, size = memory_10k(ours)
        print()
        print(f"10,000 frames in one forward call: peak {peak:,.0f} MB traced (the result itself is "
              f"{size:,.0f} MB)")  # fmt: skip
    print("batch 1 uses SMPLModel.pose_frame (the viewer's per-frame path); others SMPLModel.forward.")
    print()
    main_lib = libs[0]
    print(f"{ours.name} targets ({names[main_lib]}, set_backend({main_lib!r}); medians above):")
    verdicts = []
    if family == "smpl":
        if 1 in args.batches:
            t1 = med[main_lib, 1] * 1e3
            verdicts.append((t1 <= 0.5, f"single frame <= 0.5 ms: {t1:.3f} ms"))
        for b in args.batches:
            if b >= 256:
                fps = b / med[main_lib, b]
                verdicts.append((fps >= 8000, f">= 8,000 frames/s at batch {b}: {fps:,.0f}"))
    if "smplx" in libs:
        for b in args.batches:
            r = med["smplx", b] / med[main_lib, b]
            verdicts.append((r >= 2.0, f">= 2x {smplx_name} at batch {b}: {r:.2f}x"))
    else:
        print("  (smplx not installed: the ratio targets were not measured)")
    if peak is not None:
        verdicts.append((peak < 2000, f"10,000 frames in well under 2 GB: {peak:,.0f} MB"))
    for ok, text in verdicts:
        print(f"  {'PASS' if ok else 'FAIL'}  {text}")


if __name__ == "__main__":
    raise SystemExit(main())
