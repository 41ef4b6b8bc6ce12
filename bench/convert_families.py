"""Benchmark: CMU 135_06 to SMPL-X end to end (read, retarget, shape fit, write the .npz).

    python bench/convert_families.py [--runs 7] [--peer-runs 1] [--skip-peer]

The body is a synthetic SMPL-X file with SMPL-X's 10,475 vertices (tests/family_models.py), in
both official layouts: 20 ``shapedirs`` columns (10 shape + 10 expression: 10 betas) and 400
(300 + 100: 300 betas, each fitted). The model is read once, as a batch worker reads it; reading
it is timed on its own row. Peer: the same work as a user without smplmocap writes it with smplx
for the body (rest joints and joint shape directions from ``smplx.SMPLX``) and a straightforward
reference: per-frame kinematics and axis-angle with continuity against the previous frame, the
shape fit by Gauss-Newton with scipy's ``lsq_linear(method="bvls")`` for the bounds, the mean
hand written into the fingers, ``np.savez``. Target: under 1 s. Prints the CPU, medians, ratios
and how far the two outputs are apart.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "bench"))

from bvh_parse_fk import _cpu
from convert import SHARED, TRIALS, median_time, retarget_per_frame
from family_models import write_smplx_npz

import smplmocap
from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.commands.convert import ConvertOptions, _model, convert_trial
from smplmocap.imitator import Imitator
from smplmocap.pipeline import resolve_model

#: layout -> (shapedirs columns, betas fitted)
LAYOUTS = {"SMPL-X 1.0 (10 betas)": (20, 10), "SMPL-X 1.1 (300 betas)": (400, 300)}


def peer_body(path: Path, num_betas: int):
    """smplx's SMPL-X body and what the peer takes from it: (J0 (55, 3), joint shape dirs (55, 3, B))."""
    import smplx
    import torch

    body = smplx.SMPLX(model_path=str(path), ext="npz", num_betas=num_betas, use_pca=False,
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


def bench(runs: int, peer_runs: int, skip_peer: bool) -> None:
    asf, amc = (SHARED / p for p in TRIALS["135_06"])
    tmp = Path(tempfile.mkdtemp(prefix="smplmocap-bench-smplx-"))
    counter = iter(range(10**6))
    print(f"CPU: {_cpu()}; Python {platform.python_version()}\n")
    print("## 135_06 (3261 frames) to SMPL-X end to end: read, retarget, shape fit, write .npz\n")
    print("| body | smplmocap | smplx + reference | ratio |")
    print("|---|---|---|---|")
    notes = []
    for label, (cols, nb) in LAYOUTS.items():
        path = tmp / f"SMPLX_NEUTRAL_{cols}.npz"
        write_smplx_npz(path, n=10475, shape_cols=cols, seed=3, dtype=np.float32)
        t0 = time.perf_counter()
        model = resolve_model(path)
        t_load = time.perf_counter() - t0
        assert (model.num_vertices, model.num_joints, model.num_betas) == (10475, 55, nb)
        options = ConvertOptions(model=str(path))
        _model(str(path))  # read once, as a batch worker does

        def ours(options=options):
            convert_trial(asf, amc, tmp / f"o{next(counter)}.npz", options)

        ours()  # warm-up
        t_ours = median_time(ours, runs)
        motion = smplmocap.load(asf, amc)
        ref = smplmocap.retarget(motion, model)
        if skip_peer:
            print(f"| {label}, median of {runs} | {t_ours:.3f} s | (skipped) | |")
        else:
            body, dirs = peer_body(path, nb)
            hands = np.concatenate([m.reshape(15, 3) for m in model.hand_mean])  # (30, 3)
            off = ref.extra["root_offset"]  # a per-trial constant, not what is timed

            def peer(body=body, dirs=dirs, hands=hands, off=off, model=model):
                sk = read_asf(asf)
                mo = read_amc(amc, sk)
                im = Imitator(sk, model)  # the mapping rules only (joints, bones, alignment)
                pairs, L = im.segments()
                betas = peer_fit(peer_rest_joints(body, np.zeros(dirs.shape[-1])), dirs, pairs, L)
                smpl = retarget_per_frame(
                    im, mo, betas, off, rest_joints=peer_rest_joints(body, betas)
                )
                pose = smpl.pose.copy()
                pose[:, 25:] = hands
                np.savez(tmp / f"p{next(counter)}.npz", poses=pose.reshape(len(pose), -1),
                         trans=smpl.trans, betas=betas)  # fmt: skip
                return pose, smpl.trans, betas

            t_peer = median_time(peer, peer_runs)
            pose, trans, betas = peer()
            print(f"| {label}, median of {runs} (peer {peer_runs}) | {t_ours:.3f} s | {t_peer:.3f} s "
                  f"| {t_peer / t_ours:.0f}x faster |")  # fmt: skip
            notes.append(
                f"{label}: max |pose - peer| {np.abs(pose - ref.pose).max():.1e} rad, "
                f"|trans - peer| {np.abs(trans - ref.trans).max():.1e} m, "
                f"|betas - peer| {np.abs(betas - ref.betas).max():.1e}"
            )
        notes.append(f"{label}: reading the model file (once per process) {t_load:.2f} s")
        target = "met" if t_ours < 1.0 else "NOT met"
        notes.append(f"{label}: target under 1 s {target} ({t_ours:.3f} s)")
    print()
    for n in notes:
        print(f"- {n}")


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
