"""Benchmark: ``smplmocap convert`` end to end, fidelity per trial, mapping choices, batch rate.

    python bench/convert.py [--runs 7] [--batch-runs 3] [--copies 6] [--skip-peer]
                            [--sections convert,fidelity,mapping,batch]

1. End-to-end convert of CMU 135_06 (3261 frames: parse, forward kinematics, retarget, shape
   fit, save an .npz), median of several runs, body model loaded once (as a batch worker does).
   Peer: the same work with the retarget done frame by frame (what a straightforward imitator
   does: per-frame kinematics, per-frame world->relative rotations and axis-angle, continuity
   against the previous frame). Target: <= 0.5 s.
2. Fidelity of every shared trial (stand-in body, shape fitted): limb bone direction error
   (femur, tibia, foot, humerus, radius), joint position error, flips, NaN, and where the feet
   meet the floor (median over frames of the lowest foot vertex; CMU floors are at y ~ 0).
3. Measurement of the spine/neck/head and hand mapping choices (imitator.SPINE_CANDIDATES,
   HAND_CANDIDATES) with map-independent figures: position error of the torso joints and
   shoulders, head facing error, hand joint position, palm orientation, finger direction.
4. Batch ``-j 2`` vs ``-j 1`` over all shared trials (the set repeated ``--copies`` times so
   that the rate is not all start-up), trials per second, median of runs. Target: close to 2x.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _common import median_time
from scipy.spatial.transform import Rotation

import smplmocap
from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf
from smplmocap.batch.local import ConvertOptions, convert_trial, run_batch
from smplmocap.batch.local import body_model as _model
from smplmocap.body.smpl_motion import SMPLMotion
from smplmocap.geometry.kinematics import compose_chain
from smplmocap.imitator import (
    CMU_JOINT_MAP,
    HAND_CANDIDATES,
    SPINE_CANDIDATES,
    Imitator,
    fidelity,
    smpl_joints,
)
from smplmocap.smpl_model import SMPL_JOINT_NAMES, SMPL_PARENTS

SHARED = ROOT.parent / "shared" / "data"
TRIALS = {
    "02_01": ("cmu/02/walk.asf", "cmu/02/02_01.amc"),
    "07_05": ("cmu/07/07-walk.asf", "cmu/07/07_05-walk.amc"),
    "09_06": ("cmu/09/09-run.asf", "cmu/09/09_06-run.amc"),
    "131_04": ("cmu/131/131-dance.asf", "cmu/131/131_04-dance.amc"),
    "135_06": ("cmu/135/135-martialArts.asf", "cmu/135/135_06-martialArts.amc"),
}
NAMES = list(SMPL_JOINT_NAMES)


# --------------------------------------------------------------------------------------------
# The per-frame peer
# --------------------------------------------------------------------------------------------


def retarget_per_frame(im: Imitator, motion, betas, root_offset, rest_joints=None) -> SMPLMotion:
    """The retarget one frame at a time: FK of that frame, G_k = W_b A_k per joint, relative
    rotations and axis-angle per frame, the 2 pi k equivalent nearest the previous frame.
    rest_joints : (J, 3) the body's rest joints for ``betas`` (default: the imitator's model's)."""
    sk = im.skeleton
    A = im.align_rotmats(betas)
    J = np.asarray(im.model.rest_joints(betas) if rest_joints is None else rest_joints, np.float64)
    F, nj = motion.num_frames, len(im.joint_names)
    pose = np.zeros((F, nj, 3))
    trans = np.zeros((F, 3))
    prev = None
    for f in range(F):
        fk = forward_kinematics(sk, motion.channels[f : f + 1])
        W = fk.glob_rotmats[0]
        G = np.empty((nj, 3, 3))
        for k in range(nj):
            G[k] = W[im.bone_of[k]] @ A[k] if k in im.bone_of else G[im.parents[k]]
        rv = np.empty((nj, 3))
        for k in range(nj):
            rel = G[k] if k == 0 else G[im.parents[k]].T @ G[k]
            r = Rotation.from_matrix(rel).as_rotvec()
            if prev is not None:
                th = np.linalg.norm(r)
                ax = r / th if th > 1e-12 else r
                cands = [ax * (th + 2 * np.pi * n) for n in range(-2, 3)]
                r = min(cands, key=lambda c: float(np.sum((c - prev[k]) ** 2)))
            rv[k] = r
        pose[f] = rv
        prev = rv
        trans[f] = fk.positions[0, 0] + G[0] @ root_offset - J[0]
    return SMPLMotion(pose=pose.astype(np.float32), trans=trans.astype(np.float32), betas=betas)


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def bench_convert(runs: int, skip_peer: bool) -> None:
    asf, amc = (SHARED / p for p in TRIALS["135_06"])
    model = _model(None)
    out_dir = Path(tempfile.mkdtemp(prefix="smplmocap-bench-"))
    counter = iter(range(10**6))

    def ours():
        convert_trial(asf, amc, out_dir / f"o{next(counter)}.npz")

    def peer():
        sk = read_asf(asf)
        motion = read_amc(amc, sk)
        im = Imitator(sk, model)
        betas = im.fit_betas()
        # the pelvis offset of the vectorised run (a per-trial constant, not what is timed)
        smpl = retarget_per_frame(im, motion, betas, off)
        smpl.save(out_dir / f"p{next(counter)}.npz")

    ours()  # warm-up (imports, caches)
    t_ours = median_time(ours, runs)
    motion = smplmocap.load(asf, amc)
    ref = Imitator(motion.skeleton, model).retarget(motion)
    off = ref.extra["root_offset"]
    print(
        "## 1. End-to-end convert of 135_06 (3261 frames: parse, FK, retarget, shape fit, save)\n"
    )
    print("| work | smplmocap (vectorised) | per-frame loop | ratio |")
    print("|---|---|---|---|")
    if skip_peer:
        print(f"| convert 135_06, median of {runs} | {t_ours:.3f} s | (skipped) | |")
    else:
        peer_runs = max(1, min(3, runs))
        t_peer = median_time(peer, peer_runs)
        im = Imitator(motion.skeleton, model)
        check = retarget_per_frame(im, motion, ref.betas, off)
        dpose = float(np.abs(check.pose - ref.pose).max())
        dtrans = float(np.abs(check.trans - ref.trans).max())
        print(
            f"| convert 135_06, median of {runs} (peer {peer_runs}) | {t_ours:.3f} s | {t_peer:.3f} s "
            f"| {t_peer / t_ours:.1f}x faster |"
        )
        print(
            f"\nSame output: max |pose - peer pose| = {dpose:.2e} rad, max |trans - peer| = {dtrans:.2e} m."
        )
    print(f"Target <= 0.5 s: {'met' if t_ours <= 0.5 else 'NOT met'} ({t_ours:.3f} s).\n")


def bench_fidelity() -> None:
    model = _model(None)
    feet = np.isin(
        np.argmax(model.weights, axis=1),
        [NAMES.index(n) for n in ("left_ankle", "right_ankle", "left_foot", "right_foot")],
    )
    print(
        "## 2. Fidelity per shared trial (stand-in body, shape fitted; limits: limb mean <= 2 deg, p95 <= 5 deg, position mean <= 30 mm)\n"
    )
    print(
        "| trial | frames | limb dir mean (deg) | limb dir p95 | all-bone dir mean | pos mean (mm) | pos p95 | flips | NaN | max abs beta | feet floor (median lowest foot vertex, mm) | pos mean, no shape fit |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, (a, b) in TRIALS.items():
        motion = smplmocap.load(SHARED / a, SHARED / b)
        im = Imitator(motion.skeleton, model)
        smpl = im.retarget(motion)
        rep = fidelity(motion.skeleton, motion, smpl, model)
        rep0 = fidelity(motion.skeleton, motion, im.retarget(motion, fit_shape=False), model)
        frames = np.arange(0, smpl.num_frames, 4)
        v = model.forward(smpl.pose[frames], smpl.betas, smpl.trans[frames]).vertices
        floor = float(np.median(v[:, feet, 1].min(axis=1))) * 1000
        print(
            f"| {name} | {rep.frames} | {rep.limb_direction_mean:.3f} | {rep.limb_direction_p95:.3f} | "
            f"{rep.direction_mean:.2f} | {rep.position_mean:.1f} | {rep.position_p95:.1f} | {rep.flips} | "
            f"{rep.any_nan} | {np.abs(smpl.betas).max():.2f} | {floor:+.0f} | {rep0.position_mean:.1f} |"
        )
    print(
        "\nPer-joint table, 07_05 (direction: SMPL bone vs its ASF bone; position: SMPL joint vs its capture point):\n"
    )
    motion = smplmocap.load(*(SHARED / p for p in TRIALS["07_05"]))
    smpl = Imitator(motion.skeleton, model).retarget(motion)
    print("```")
    print(fidelity(motion.skeleton, motion, smpl, model).table())
    print("```\n")


def _head_facing_deg(smpl, fk, sk) -> np.ndarray:
    """Angle between the SMPL head's forward (+z of its world rotation) and the ASF head's."""
    rel = (
        Rotation.from_rotvec(smpl.pose.reshape(-1, 3).astype(np.float64))
        .as_matrix()
        .reshape(-1, 24, 3, 3)
    )
    glob = compose_chain(rel, np.asarray(SMPL_PARENTS))
    a = glob[:, NAMES.index("head"), :, 2]
    b = fk.glob_rotmats[:, sk.bone_index("head"), :, 2]
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))


def _palm_deg(smpl, fk, sk, side) -> tuple[float, float]:
    rel = (
        Rotation.from_rotvec(smpl.pose.reshape(-1, 3).astype(np.float64))
        .as_matrix()
        .reshape(-1, 24, 3, 3)
    )
    glob = compose_chain(rel, np.asarray(SMPL_PARENTS))
    s = side[0]
    # palm normal: SMPL hands are palm-down (-y) in the rest pose, so are CMU's (W = I)
    a = glob[:, NAMES.index(f"{side}_wrist")] @ np.array([0.0, -1.0, 0.0])
    b = fk.glob_rotmats[:, sk.bone_index(f"{s}hand")] @ np.array([0.0, -1.0, 0.0])
    palm = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))
    # finger direction: SMPL hand leaf (+x / -x in rest) vs the ASF fingers bone direction
    x = np.array([1.0, 0, 0]) if side == "left" else np.array([-1.0, 0, 0])
    bone = sk.bones[sk.bone_index(f"{s}fingers")]
    c = glob[:, NAMES.index(f"{side}_hand")] @ x
    d = fk.glob_rotmats[:, sk.bone_index(f"{s}fingers")] @ bone.direction
    fing = np.degrees(np.arccos(np.clip(np.sum(c * d, axis=-1), -1, 1)))
    return float(palm.mean()), float(fing.mean())


def bench_mapping() -> None:
    model = _model(None)
    torso = ["spine1", "spine2", "spine3", "neck", "head", "left_shoulder", "right_shoulder"]
    print(
        "## 3. Mapping choices, measured (mean over the 5 shared trials; positions vs the same capture points for every choice)\n"
    )
    print("Spine / neck / head:\n")
    print(
        "| choice | spine1 | spine2 | spine3 | neck | head | shoulders | torso pos mean (mm) | head facing error (deg) | all joints pos mean (mm) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    loaded = {n: smplmocap.load(SHARED / a, SHARED / b) for n, (a, b) in TRIALS.items()}
    fks = {n: forward_kinematics(m.skeleton, m) for n, m in loaded.items()}
    for cname, cand in SPINE_CANDIDATES.items():
        jm = dict(CMU_JOINT_MAP, **cand)
        per = {j: [] for j in torso}
        face, allp = [], []
        for n, motion in loaded.items():
            smpl = Imitator(motion.skeleton, model, joint_map=jm).retarget(motion)
            rep = fidelity(motion.skeleton, motion, smpl, model)
            for j in torso:
                per[j].append(rep.joint(j).position_mean)
            face.append(float(_head_facing_deg(smpl, fks[n], motion.skeleton).mean()))
            allp.append(rep.position_mean)
        vals = [float(np.mean(per[j])) for j in torso]
        sh = (vals[5] + vals[6]) / 2
        print(
            f"| {cname} | "
            + " | ".join(f"{v:.1f}" for v in vals[:5])
            + f" | {sh:.1f} | {np.mean(vals):.1f} | "
            f"{np.mean(face):.1f} | {np.mean(allp):.1f} |"
        )
    print(
        "\nTorso alignment (how spine1..neck are aligned; bends = mean SMPL relative rotation over frames):\n"
    )
    print(
        "| alignment | all joints pos mean (mm) | worst trial (mm) | torso pos mean (mm) | spine3 bend (deg) | neck bend (deg) | head bend (deg) |"
    )
    print("|---|---|---|---|---|---|---|")
    C = ("left_collar", "right_collar")
    variants = {
        "default: aim spine1, spine3 (<= 15 deg), collars; spine2, neck inherit": {},
        "aim every torso joint (no limit)": {
            "aim": ("spine1", "spine2", "spine3", "neck", *C),
            "inherit": (),
            "aim_limit": {},
        },
        "match every torso bone direction": {"aim": (), "inherit": ()},
        "torso keeps SMPL rest orientation, collars aimed": {
            "aim": C,
            "inherit": (),
            "orient": ("spine1", "spine2", "spine3", "neck"),
        },
    }
    for vname, kw in variants.items():
        pm, tor, bends = [], [], []
        for n, motion in loaded.items():
            smpl = Imitator(motion.skeleton, model, **kw).retarget(motion)
            rep = fidelity(motion.skeleton, motion, smpl, model)
            pm.append(rep.position_mean)
            tor.append(np.mean([rep.joint(j).position_mean for j in torso]))
            bends.append(
                [
                    np.degrees(np.linalg.norm(smpl.pose[:, NAMES.index(j)], axis=-1)).mean()
                    for j in ("spine3", "neck", "head")
                ]
            )
        b = np.mean(bends, axis=0)
        print(
            f"| {vname} | {np.mean(pm):.1f} | {max(pm):.1f} | {np.mean(tor):.1f} | {b[0]:.0f} | {b[1]:.0f} | {b[2]:.0f} |"
        )
    caps = []
    for n, motion in loaded.items():
        sk = motion.skeleton
        W = fks[n].glob_rotmats
        for bn in ("thorax", "lowerneck", "upperneck", "head"):
            i = sk.bone_index(bn)
            L = np.einsum("fji,fjk->fik", W[:, sk.parents[i]], W[:, i])
            caps.append(
                (
                    bn,
                    np.degrees(np.linalg.norm(Rotation.from_matrix(L).as_rotvec(), axis=-1)).mean(),
                )
            )
    cm = {
        bn: np.mean([v for b2, v in caps if b2 == bn])
        for bn in ("thorax", "lowerneck", "upperneck", "head")
    }
    print(
        "\nThe capture's own mean bends (ASF relative rotations): "
        + ", ".join(f"{k} {v:.0f} deg" for k, v in cm.items())
        + "."
    )
    print("\nHands (thumbs have no SMPL joint):\n")
    print(
        "| choice | wrist pos (mm) | hand pos (mm) | palm normal error (deg) | finger direction error (deg) |"
    )
    print("|---|---|---|---|---|")
    for cname, cand in HAND_CANDIDATES.items():
        jm = dict(CMU_JOINT_MAP, **cand)
        wr, hd, palm, fing = [], [], [], []
        for n, motion in loaded.items():
            smpl = Imitator(motion.skeleton, model, joint_map=jm).retarget(motion)
            J = smpl_joints(model, smpl.pose, smpl.betas, smpl.trans)
            pts = Imitator(motion.skeleton, model).asf_joint_positions(
                fks[n]
            )  # same capture points
            for side in ("left", "right"):
                wr.append(
                    np.linalg.norm(
                        J[:, NAMES.index(f"{side}_wrist")] - pts[:, NAMES.index(f"{side}_wrist")],
                        axis=-1,
                    ).mean()
                    * 1000
                )
                hd.append(
                    np.linalg.norm(
                        J[:, NAMES.index(f"{side}_hand")] - pts[:, NAMES.index(f"{side}_hand")],
                        axis=-1,
                    ).mean()
                    * 1000
                )
                p, f = _palm_deg(smpl, fks[n], motion.skeleton, side)
                palm.append(p)
                fing.append(f)
        print(
            f"| {cname} | {np.mean(wr):.1f} | {np.mean(hd):.1f} | {np.mean(palm):.1f} | {np.mean(fing):.1f} |"
        )
    print()


def _tree(root: Path, copies: int) -> Path:
    src = root / "in"
    for c in range(copies):
        for name, (a, b) in TRIALS.items():
            d = src / f"{name.split('_')[0]}_{c}"
            d.mkdir(parents=True, exist_ok=True)
            asf = SHARED / a
            target = d / asf.name
            if not target.exists():
                target.symlink_to(asf)
            (d / (SHARED / b).name).symlink_to(SHARED / b)
    return src


def bench_batch(runs: int, copies: int) -> None:
    import os

    tmp = Path(tempfile.mkdtemp(prefix="smplmocap-batch-"))
    src = _tree(tmp, copies)
    n = copies * len(TRIALS)
    import resource

    def cpu() -> float:
        a = resource.getrusage(resource.RUSAGE_SELF)
        b = resource.getrusage(resource.RUSAGE_CHILDREN)
        return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime

    rates: dict[int, list[float]] = {1: [], 2: []}
    cpus: dict[int, list[float]] = {1: [], 2: []}
    load_before = os.getloadavg()[0]
    for r in range(runs):
        for jobs in (1, 2):  # interleaved, so that background load hits both alike
            out = tmp / f"out-j{jobs}-{r}"
            c0, t0 = cpu(), time.perf_counter()
            results, _ = run_batch(src, out, ConvertOptions(), jobs=jobs, progress=False)
            dt = time.perf_counter() - t0
            cpus[jobs].append((cpu() - c0) / n)
            assert all(x.ok for x in results) and len(results) == n, [
                x.error for x in results if not x.ok
            ]
            rates[jobs].append(n / dt)
    r1, r2 = statistics.median(rates[1]), statistics.median(rates[2])
    print(
        f"## 4. Batch over all shared trials ({len(TRIALS)} trials x {copies} copies = {n}, median of {runs} runs)\n"
    )
    print("| work | -j 2 | -j 1 (peer) | ratio |")
    print("|---|---|---|---|")
    print(f"| batch convert, trials/s | {r2:.2f} | {r1:.2f} | {r2 / r1:.2f}x |")
    c1, c2 = statistics.median(cpus[1]), statistics.median(cpus[2])
    print(f"| CPU seconds per trial (all processes) | {c2:.3f} | {c1:.3f} | {c2 / c1:.2f}x |")
    print(
        f"\n{os.cpu_count()} CPUs; 1-minute load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after "
        "(other work on the machine takes cores away from -j 2)."
    )
    print(
        f"All runs, trials/s: -j 1 {[round(x, 2) for x in rates[1]]}, -j 2 {[round(x, 2) for x in rates[2]]}\n"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--batch-runs", type=int, default=3)
    ap.add_argument("--copies", type=int, default=6)
    ap.add_argument("--skip-peer", action="store_true")
    ap.add_argument("--sections", default="convert,fidelity,mapping,batch", help="comma-separated")
    args = ap.parse_args()
    if not SHARED.is_dir():
        print(f"shared data not found at {SHARED}", file=sys.stderr)
        return 1
    sections = set(args.sections.split(","))
    if "convert" in sections:
        bench_convert(args.runs, args.skip_peer)
    if "fidelity" in sections:
        bench_fidelity()
    if "mapping" in sections:
        bench_mapping()
    if "batch" in sections:
        bench_batch(args.batch_runs, args.copies)
    return 0


if __name__ == "__main__":
    sys.exit(main())
