"""Benchmark: CMU 135_06 to SMPL-X end to end (read the model file, read the trial, retarget,
shape fit, write the .npz).

    python bench/convert_families.py [--runs 7] [--peer-runs 1] [--skip-peer]

The body is a synthetic SMPL-X file with SMPL-X's 10,475 vertices (tests/family_models.py), in
both official layouts: 20 ``shapedirs`` columns (10 shape + 10 expression: 10 betas) and 400
(300 + 100: 300 betas, each fitted), as ``.npz`` and as ``.pkl``. Two figures per body: end to
end with the model file read on every call, as a fresh process reads it (the OS file cache
warm), and the retarget alone with the model read once, as a batch worker converts many trials.
Peer: the same work as a user without smplmocap writes it with smplx for the body
(``smplx.SMPLX`` built from the same file, its rest joints and joint shape directions, its
forward for the rest joints) and a straightforward reference: per-frame kinematics and
axis-angle with continuity against the previous frame, the shape fit by Gauss-Newton with
scipy's ``lsq_linear(method="bvls")`` for the bounds, the mean hand written into the fingers,
``np.savez``. The peer's construction is timed on its own (``--runs`` times) and added to its
work (``--peer-runs``, slow); its work from a ``.pkl`` is the same as from the ``.npz``, so only
the construction is timed again. Target: under 1 s end to end. Prints the CPU and the load
average, medians, ratios and how far the two outputs are apart.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import pickle
import platform
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from _common import cpu_name, median_time
from convert import SHARED, TRIALS, retarget_per_frame
from family_models import smplx_dict, write_smplx_npz, write_smplx_pkl

import smplmocap
from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.batch.local import ConvertOptions, convert_trial
from smplmocap.batch.local import body_model as _model
from smplmocap.imitator import Imitator
from smplmocap.pipeline import resolve_model

#: layout -> (shapedirs columns, betas fitted)
LAYOUTS = {"SMPL-X 1.0 (10 betas)": (20, 10), "SMPL-X 1.1 (300 betas)": (400, 300)}


class _Py2Pickler(pickle._Pickler):
    """Python's own (pure-Python) pickler writing bytes and ASCII text as Python 2 did
    (``BINSTRING``): the official model pickles were written by Python 2, and Python 3's
    protocol 2 stores bytes as UTF-8 text instead, which costs a decoding pass to read."""

    dispatch = pickle._Pickler.dispatch.copy()

    def _binstring(self, data: bytes) -> None:
        n = len(data)
        self.write(pickle.SHORT_BINSTRING + bytes([n]) + data if n < 256
                   else pickle.BINSTRING + struct.pack("<i", n) + data)  # fmt: skip

    def save_bytes(self, obj: bytes) -> None:
        self._binstring(obj)
        self.memoize(obj)

    def save_str(self, obj: str) -> None:
        if not obj.isascii():
            return pickle._Pickler.save_str(self, obj)
        self._binstring(obj.encode())
        self.memoize(obj)
        return None

    dispatch[bytes] = save_bytes
    dispatch[str] = save_str


def write_smplx_py2_pkl(path: Path, n: int, shape_cols: int, seed: int, dtype=np.float64) -> None:
    """The SMPL-X ``.pkl`` of tests/family_models.py pickled as Python 2 wrote the official files."""
    d = smplx_dict(n, shape_cols, seed, dtype)
    d = {k: (v.item() if isinstance(v, np.ndarray) and v.dtype == object else v) for k, v in d.items()}
    d["J_regressor"] = sp.csc_matrix(d["J_regressor"])
    buf = io.BytesIO()
    _Py2Pickler(buf, protocol=2).dump(d)
    path.write_bytes(buf.getvalue())


def peer_body(path: Path, num_betas: int):
    """smplx's SMPL-X body and what the peer takes from it: (J0 (55, 3), joint shape dirs (55, 3, B))."""
    import smplx
    import torch

    with contextlib.redirect_stdout(io.StringIO()):  # smplx prints a warning for 10 components
        body = smplx.SMPLX(model_path=str(path), ext=path.suffix[1:], num_betas=num_betas, use_pca=False,
                           flat_hand_mean=True, use_face_contour=False, dtype=torch.float64)  # fmt: skip
    jr = body.J_regressor.numpy()
    sd = body.shapedirs.numpy()  # (N, 3, B)
    return body, np.einsum("jn,nkb->jkb", jr, sd)


def peer_rest_joints(body, betas: np.ndarray) -> np.ndarray:
    """(55, 3) rest joints posed by smplx at zero pose with ``betas``."""
    import torch

    with torch.no_grad():
        out = body(betas=torch.from_numpy(np.asarray(betas, np.float64)[None]), return_verts=False)
    return out.joints.numpy()[0, :55]


def peer_fit(J0, dirs, pairs, L, reg=1e-5, limit=3.0, iterations=4):
    """The shape fit as commonly written: Gauss-Newton on the lengths, bounded least squares."""
    from scipy.optimize import lsq_linear

    B = dirs.shape[-1]
    seg = np.asarray(pairs)
    dJ0, dS = J0[seg[:, 0]] - J0[seg[:, 1]], dirs[seg[:, 0]] - dirs[seg[:, 1]]
    beta = np.zeros(B)
    for _ in range(iterations):
        d = dJ0 + dS @ beta
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)
        A = np.einsum("si,sib->sb", u, dS)
        y = L - np.einsum("si,si->s", u, dJ0)
        M, rhs = np.vstack([A, np.sqrt(reg) * np.eye(B)]), np.concatenate([y, np.zeros(B)])
        x = lsq_linear(M, rhs, bounds=(-limit, limit), method="bvls").x
        done, beta = np.max(np.abs(x - beta)) < 1e-6, x
        if done:
            break
    return beta


def _load() -> str:
    return "load average {:.1f} {:.1f} {:.1f}".format(*os.getloadavg())


def bench(runs: int, peer_runs: int, skip_peer: bool) -> None:
    asf, amc = (SHARED / p for p in TRIALS["135_06"])
    tmp = Path(tempfile.mkdtemp(prefix="smplmocap-bench-smplx-"))
    counter = iter(range(10**6))
    print(f"CPU: {cpu_name()} ({os.cpu_count()} cores); Python {platform.python_version()}; {_load()}\n")
    print("## 135_06 (3261 frames) to SMPL-X end to end: read the model, read the trial, retarget, "
          "shape fit, write .npz\n")  # fmt: skip
    print("| body, file | smplmocap, model read each time | smplmocap, model in memory "
          "| smplx + reference (SMPLX() + work) | ratio end to end / model in memory |")  # fmt: skip
    print("|---|---:|---:|---:|---:|")
    notes = []
    for label, (cols, nb) in LAYOUTS.items():
        peer_work = None
        for ext, write, dtype in (("npz", write_smplx_npz, np.float32), ("pkl", write_smplx_py2_pkl, np.float64)):
            path = tmp / f"SMPLX_NEUTRAL_{cols}.{ext}"
            write(path, n=10475, shape_cols=cols, seed=3, dtype=dtype)
            options = ConvertOptions(model=str(path))

            def ours_cold(options=options):  # a fresh process: the model file is read again
                _model.cache_clear()
                convert_trial(asf, amc, tmp / f"o{next(counter)}.npz", options)

            def ours_warm(options=options):  # a batch worker: the model read once
                convert_trial(asf, amc, tmp / f"o{next(counter)}.npz", options)

            ours_cold()  # warm-up (and the OS file cache)
            t_cold = median_time(ours_cold, runs)
            t_read = median_time(lambda path=path: resolve_model(path), runs)
            model = _model(str(path))
            assert (model.num_vertices, model.num_joints, model.num_betas) == (10475, 55, nb)
            t_warm = median_time(ours_warm, runs)
            what = f"{label}, .{ext} ({np.dtype(dtype).name}{', Python 2 pickle' if ext == 'pkl' else ''})"
            notes.append(f"{what}: reading the model file alone {t_read:.3f} s; end to end under 1 s "
                         f"{'met' if t_cold < 1.0 else 'NOT met'} ({t_cold:.3f} s)")  # fmt: skip
            if skip_peer:
                print(f"| {what} | {t_cold:.3f} s | {t_warm:.3f} s | (skipped) | |")
                continue
            build_runs = max(1, min(runs, 3))
            t_build = median_time(lambda path=path, nb=nb: peer_body(path, nb), build_runs)
            if peer_work is None:
                peer_work = _peer_work(asf, amc, path, nb, model, peer_runs, tmp, counter, notes, label)
            t_peer = t_build + peer_work
            print(f"| {what} | {t_cold:.3f} s | {t_warm:.3f} s | {t_peer:.1f} s ({t_build:.2f} + "
                  f"{peer_work:.1f}) | {t_peer / t_cold:.0f}x / {peer_work / t_warm:.0f}x |")  # fmt: skip
            notes.append(f"{what}: smplx.SMPLX construction {t_build:.2f} s (median of {build_runs})")
        py3 = tmp / f"SMPLX_NEUTRAL_{cols}_py3.pkl"
        write_smplx_pkl(py3, n=10475, shape_cols=cols, seed=3)
        t_py3 = median_time(lambda py3=py3: resolve_model(py3), runs)
        notes.append(f"{label}, .pkl (float64) pickled by Python 3 with protocol 2 (bytes as UTF-8 "
                     f"text): reading the model file alone {t_py3:.3f} s")  # fmt: skip
    print(f"\nMedians of {runs} runs (the peer's work: {peer_runs}); {_load()} at the end.\n")
    for n in notes:
        print(f"- {n}")


def _peer_work(asf, amc, path, nb, model, peer_runs, tmp, counter, notes, label) -> float:
    """Median seconds of the peer's work with its body built (not timed); notes how far apart."""
    ref = smplmocap.retarget(smplmocap.load(asf, amc), model)
    body, dirs = peer_body(path, nb)
    hands = np.concatenate([m.reshape(15, 3) for m in model.hand_mean])  # (30, 3)
    off = ref.extra["root_offset"]  # a per-trial constant, not what is timed

    def peer():
        sk = read_asf(asf)
        mo = read_amc(amc, sk)
        im = Imitator(sk, model)  # the mapping rules only (joints, bones, alignment)
        pairs, L = im.segments()
        betas = peer_fit(peer_rest_joints(body, np.zeros(dirs.shape[-1])), dirs, pairs, L)
        smpl = retarget_per_frame(im, mo, betas, off, rest_joints=peer_rest_joints(body, betas))
        pose = smpl.pose.copy()
        pose[:, 25:] = hands
        np.savez(tmp / f"p{next(counter)}.npz", poses=pose.reshape(len(pose), -1),
                 trans=smpl.trans, betas=betas)  # fmt: skip
        return pose, smpl.trans, betas

    t = median_time(peer, peer_runs)
    pose, trans, betas = peer()
    notes.append(f"{label}: max |pose - peer| {np.abs(pose - ref.pose).max():.1e} rad, "
                 f"|trans - peer| {np.abs(trans - ref.trans).max():.1e} m, "
                 f"|betas - peer| {np.abs(betas - ref.betas).max():.1e}")  # fmt: skip
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--peer-runs", type=int, default=1)
    ap.add_argument("--skip-peer", action="store_true")
    args = ap.parse_args()
    if not SHARED.is_dir():
        print(f"shared data not found at {SHARED}", file=sys.stderr)
        return 1
    bench(args.runs, args.peer_runs, args.skip_peer)
    return 0


if __name__ == "__main__":
    sys.exit(main())
