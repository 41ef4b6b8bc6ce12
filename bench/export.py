"""Benchmark: export CMU 135_06 (3261 frames) to .glb and .bvh; glTF skinning vs full SMPL.

    python bench/export.py [--runs 5] [--model SMPL_FILE] [--trial 135_06]

Prints, for each format, the median wall time of several runs of our exporter (from an in-memory
SMPLMotion to a finished file on disk), the same file produced by the obvious per-frame /
per-joint Python writer (transforms3d conversions, one string or struct.pack per value), and the
ratio. Also prints the vertex difference between the .glb re-read and skinned the glTF way and
the model's full forward pass (SMPL's pose blend shapes and weights past the 4th are what glTF
cannot hold). Target: under 2 s for each export on 2 cores.
"""

from __future__ import annotations

import argparse
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import median_time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import smplmocap
from smplmocap.export import export_bvh, export_glb, gltf_skinned_vertices
from smplmocap.export import gltf as export_gltf
from smplmocap.smpl_model import SMPLModel

TRIALS = {
    "135_06": ("cmu/135/135-martialArts.asf", "cmu/135/135_06-martialArts.amc"),
    "07_05": ("cmu/07/07-walk.asf", "cmu/07/07_05-walk.amc"),
}
SHARED = ROOT.parent / "shared" / "data"


# ---- peers: what a user would write by hand --------------------------------------------------


def naive_quaternions(pose: np.ndarray) -> np.ndarray:
    """Per frame, per joint: transforms3d axis-angle -> quaternion (w, x, y, z) -> (x, y, z, w)."""
    from transforms3d.quaternions import axangle2quat

    out = np.empty(pose.shape[:2] + (4,), np.float32)
    for f in range(pose.shape[0]):
        for j in range(pose.shape[1]):
            r = pose[f, j].astype(np.float64)
            angle = float(np.linalg.norm(r))
            w, x, y, z = axangle2quat(r / angle if angle > 1e-12 else [1.0, 0, 0], angle)
            q = [x, y, z, w]
            if f and np.dot(q, out[f - 1, j]) < 0:
                q = [-c for c in q]
            out[f, j] = struct.unpack("4f", struct.pack("4f", *q))  # one pack per keyframe
    return out


def naive_glb(motion, model, path: Path) -> None:
    """Same file, with the animation keyframes converted frame by frame, joint by joint."""
    orig = export_gltf._quaternions
    export_gltf._quaternions = naive_quaternions
    try:
        export_glb(motion, model, path, overwrite=True)
    finally:
        export_gltf._quaternions = orig


def naive_bvh(motion, model, path: Path) -> None:
    """The obvious BVH writer: our hierarchy text, then per frame, per joint transforms3d
    axis-angle -> matrix -> ZXY Euler, each value formatted and written on its own."""
    from transforms3d.axangles import axangle2mat
    from transforms3d.euler import mat2euler

    from smplmocap.export.bvh import _depth_first, bvh_text

    header = bvh_text(motion, model, frames="0:1").split("MOTION")[0]
    parents = np.asarray(model.parents)
    order = _depth_first(parents)
    j0 = np.asarray(model.rest_joints(motion.betas))[0]
    with open(path, "w") as fh:
        fh.write(header)
        fh.write(f"MOTION\nFrames: {motion.num_frames}\nFrame Time: {1.0 / motion.fps:.10f}\n")
        for f in range(motion.num_frames):
            vals = [float(x) for x in (j0 + motion.trans[f])]
            for j in order:
                r = motion.pose[f, j].astype(np.float64)
                angle = float(np.linalg.norm(r))
                m = axangle2mat(r / angle if angle > 1e-12 else [1.0, 0, 0], angle)
                # transforms3d 'rzxy' = rotating frame z, x, y: R = Rz Rx Ry
                z, x, y = mat2euler(m, "rzxy")
                vals += [np.degrees(z), np.degrees(x), np.degrees(y)]
            fh.write(" ".join(f"{v:.6f}" for v in vals) + "\n")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--peer-runs", type=int, default=3)
    ap.add_argument("--trial", default="135_06", choices=sorted(TRIALS))
    ap.add_argument(
        "--model", default=None, help="SMPL model file (default: bundled stand-in body)"
    )
    args = ap.parse_args()

    asf, amc = (SHARED / p for p in TRIALS[args.trial])
    if not asf.exists():
        print(f"shared data not found at {SHARED}", file=sys.stderr)
        return 1
    model = SMPLModel.load(args.model)
    t0 = time.perf_counter()
    motion = smplmocap.retarget(smplmocap.load(asf, amc), model=model)
    t_retarget = time.perf_counter() - t0
    tmp = Path(tempfile.mkdtemp(prefix="smplmocap-bench-"))

    rows = []
    ours_glb = median_time(
        lambda: export_glb(motion, model, tmp / "a.glb", overwrite=True), args.runs
    )
    peer_glb = median_time(lambda: naive_glb(motion, model, tmp / "b.glb"), args.peer_runs)
    rows.append(("export .glb", ours_glb, "per-frame/per-joint transforms3d keyframes", peer_glb))
    ours_bvh = median_time(
        lambda: export_bvh(motion, model, tmp / "a.bvh", overwrite=True), args.runs
    )
    peer_bvh = median_time(lambda: naive_bvh(motion, model, tmp / "b.bvh"), args.peer_runs)
    rows.append(("export .bvh", ours_bvh, "per-frame/per-joint transforms3d + f-strings", peer_bvh))

    # the peers must produce the same motion, or the comparison means nothing
    from smplmocap.export import bvh_joint_positions, read_bvh

    a = bvh_joint_positions(read_bvh(tmp / "a.bvh"))
    b = bvh_joint_positions(read_bvh(tmp / "b.bvh"))
    va, _ = gltf_skinned_vertices(tmp / "a.glb", np.arange(0, motion.num_frames, 97))
    vb, _ = gltf_skinned_vertices(tmp / "b.glb", np.arange(0, motion.num_frames, 97))

    print(
        f"trial {args.trial}: {motion.num_frames} frames @ {motion.fps:g} Hz, model: {model.name}"
    )
    print(f"(parse + retarget, not included below: {t_retarget:.2f} s)")
    print()
    print(
        f"| task | ours (median of {args.runs}) | peer | peer time (median of {args.peer_runs}) | peer / ours |"
    )
    print("|---|---|---|---|---|")
    for task, ours, peer, tp in rows:
        print(f"| {task} | {ours:.3f} s | {peer} | {tp:.3f} s | {tp / ours:.1f}x |")
    print()
    print(f"peer outputs agree with ours: BVH joints max {np.abs(a - b).max():.2e} m, "
          f"glTF vertices max {np.abs(va - vb).max():.2e} m")  # fmt: skip
    print(
        f"file sizes: .glb {(tmp / 'a.glb').stat().st_size / 1e6:.1f} MB, .bvh {(tmp / 'a.bvh').stat().st_size / 1e6:.1f} MB"
    )
    target = "met" if max(ours_glb, ours_bvh) < 2.0 else "MISSED"
    print(f"target < 2 s each: {target}")

    # glTF skinning vs full SMPL forward on a real trial (every 4th frame of the whole trial)
    keys = np.arange(0, motion.num_frames, 4)
    verts, joints = gltf_skinned_vertices(tmp / "a.glb", keys)
    d = np.empty(verts.shape[:2])
    jd = 0.0
    for s in range(0, keys.size, 128):  # chunked forward pass
        k = keys[s : s + 128]
        out = model.forward(motion.pose[k], motion.betas, motion.trans[k])
        d[s : s + 128] = np.linalg.norm(
            verts[s : s + 128] - np.asarray(out.vertices, np.float64), axis=-1
        )
        jd = max(jd, float(np.abs(joints[s : s + 128] - np.asarray(out.joints, np.float64)).max()))
    nnz = int((np.asarray(model.weights) > 1e-8).sum(1).max())
    pd = float(np.abs(np.asarray(model.posedirs)).max())
    print()
    print(
        f"glTF skinning vs SMPLModel.forward ({args.trial}, {keys.size} frames, {verts.shape[1]} vertices):"
    )
    print(f"  vertex distance mean {d.mean() * 1e3:.4f} mm, p99 {np.percentile(d, 99) * 1e3:.4f} mm, "
          f"max {d.max() * 1e3:.4f} mm; joints max {jd * 1e3:.4f} mm")  # fmt: skip
    print(f"  (this model: max {nnz} skinning weights per vertex, max |posedirs| {pd:.3g}; glTF keeps 4 weights "
          "and no pose blend shapes)")  # fmt: skip
    import shutil

    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
