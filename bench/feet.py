"""Feet on the floor: contact height, skate and limb directions before and after grounding / --fix-feet.

    python bench/feet.py [--runs 3] [--all]

Trials: the bundled CMU 07_05 walk and the shared CMU walks and runs (../shared/data/cmu:
02_01 walk, 09_06 run; ``--all`` adds the 131_04 dance and 135_06 martial arts for breadth).
Bodies: the bundled stand-in body, and an SMPL-size body (6,890 vertices, 13,776 faces: the
stand-in's generator on a coarser grid, 6,882 vertices, plus 8 edge splits).

Contacts come from the capture (``smplmocap.retargeting.contacts.detect_contacts`` on the foot bone ends).
Methods, each on the same retargeted motion:
- none: the translation as retargeted (the previous behaviour; what a user gets without this);
- naive: the body moved so its lowest vertex is at y = 0 in every frame (the usual quick fix);
- ground: smplmocap's default, one vertical offset per trial;
- fix-feet: ``--fix-feet`` (floor tilt levelled, leg IK pins every contact).
Figures (mm; medians of ``--runs`` for times):
- |h| p95: 95th percentile of |lowest foot vertex height| over contact frames (target with
  fix-feet: <= 10 mm); sink / float: mean and p95 of the depth below / height above the floor;
- skate: mm per frame the lowest foot vertex slides during contact (target: <= the source's +
  1), the source's: the capture's foot bone ends;
- air: mean height (mm) of the body's lowest vertex in frames where no foot is in contact (a
  run's flight), beside the capture's (its lowest foot point above its floor): a method that
  pulls every frame down flattens the flight;
- limb out: mean limb-direction error (degrees) against the capture, leg bones outside their
  foot's contacts (blend frames included), arm bones all frames (target: <= 2); "far": the
  same beyond the blend frames, where the pose is the retargeted one exactly;
- ms: the method's own time (after retargeting), median of runs.
Ratios are none / method and naive / method of |h| p95 (">": the method's below 0.1 mm). Also prints the issue's figure: the
body's lowest vertex (5th-95th percentile over frames) on the stand-in as retargeted.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import smplmocap
from smplmocap import SMPLModel
from smplmocap.asf_amc import forward_kinematics
from smplmocap.imitator import LIMB_JOINTS, Imitator
from smplmocap.retargeting.contacts import foot_figures, foot_vertex_indices, skeleton_foot_points
from smplmocap.retargeting.feet import BLEND_S, capture_contacts, fix_feet, floor_height, ground

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import cpu_name, timed

SHARED = ROOT.parent / "shared" / "data" / "cmu"
TRIALS = {
    "07_05 walk (bundled)": (ROOT / "smplmocap" / "data" / "07.asf", ROOT / "smplmocap" / "data" / "07_05.amc"),
    "02_01 walk": (SHARED / "02" / "walk.asf", SHARED / "02" / "02_01.amc"),
    "09_06 run": (SHARED / "09" / "09-run.asf", SHARED / "09" / "09_06-run.amc"),
}
BREADTH = {
    "131_04 dance": (SHARED / "131" / "131-dance.asf", SHARED / "131" / "131_04-dance.amc"),
    "135_06 martial arts": (SHARED / "135" / "135-martialArts.asf", SHARED / "135" / "135_06-martialArts.amc"),
}


def smpl_size_body() -> SMPLModel:
    """A humanoid with SMPL's array sizes: the stand-in generator at 19 mm (6,882 vertices),
    then 8 edges split at their midpoints (attributes averaged) to reach 6,890 / 13,776."""
    from smplmocap.body.standin import build_standin

    d = build_standin(0.019)
    v, f = d["v_template"], d["f"].astype(np.int64)
    need = 6890 - v.shape[0]
    rows = {k: [d[k]] for k in ("v_template", "shapedirs", "posedirs", "weights")}
    jr = [d["J_regressor"]]
    faces = [tuple(t) for t in f]
    edge_faces: dict[tuple[int, int], list[int]] = {}
    for i, t in enumerate(faces):
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            edge_faces.setdefault((min(a, b), max(a, b)), []).append(i)
    used: set[int] = set()
    n = v.shape[0]
    for i in range(0, len(faces), len(faces) // (need + 1)):
        if need == 0:
            break
        a, b = faces[i][0], faces[i][1]
        fs = edge_faces[(min(a, b), max(a, b))]
        if len(fs) != 2 or used & set(fs):
            continue
        used |= set(fs)
        for k, parts in rows.items():
            parts.append(0.5 * (d[k][a] + d[k][b])[None])
        jr.append(np.zeros((d["J_regressor"].shape[0], 1)))
        for j in fs:
            t = list(faces[j])
            p = t.index(a) if (t[(t.index(a) + 1) % 3] == b) else t.index(b)
            x, y, z = t[p], t[(p + 1) % 3], t[(p + 2) % 3]  # edge x -> y, opposite z
            faces[j] = (x, n, z)
            faces.append((n, y, z))
        n += 1
        need -= 1
    out = dict(d)
    for k, parts in rows.items():
        out[k] = np.concatenate(parts)
    w = out["weights"]
    out["weights"] = w / w.sum(1, keepdims=True)
    out["J_regressor"] = np.concatenate(jr, axis=1)
    out["f"] = np.asarray(faces, np.int32)
    out["is_standin"] = np.array(False)
    out["model_name"] = np.array("SMPL-size synthetic body")
    return SMPLModel.from_dict(out)


def lowest_per_frame(model, smpl) -> np.ndarray:
    return np.asarray(model.forward(smpl.pose, smpl.betas, smpl.trans).vertices[..., 1].min(axis=1), np.float64)


def naive_ground(model, smpl):
    """Every frame moved so the body's lowest vertex is at y = 0."""
    low = lowest_per_frame(model, smpl)
    trans = np.asarray(smpl.trans, np.float64).copy()
    trans[:, 1] -= low
    return replace(smpl, trans=trans.astype(np.float32))


def limb_errors(skeleton, fk, model, smpl) -> dict[str, np.ndarray]:
    """Joint name -> (F,) degrees between the posed SMPL limb bone and its capture bone."""
    im = Imitator(skeleton, model)
    out = model.forward(smpl.pose, smpl.betas, smpl.trans)
    J = np.asarray(out.joints, np.float64)
    W = np.asarray(fk.glob_rotmats, np.float64)
    names = im.joint_names
    errs = {}
    for name in LIMB_JOINTS:
        k = names.index(name)
        b = im.bone_of[k]
        child = next(c for c in range(24) if im.parents[c] == k)
        s = J[:, child] - J[:, k]
        c = W[:, b] @ np.asarray(skeleton.directions[b], np.float64)  # (F, 3) the rig segment
        cos = np.sum(s * c, -1) / np.linalg.norm(s, axis=-1) / np.linalg.norm(c, axis=-1)
        errs[name] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return errs


def limb_outside(errs: dict[str, np.ndarray], contact: np.ndarray, grow: int = 0) -> float:
    if grow:
        kernel = np.ones(2 * grow + 1)
        contact = np.stack([np.convolve(contact[:, i], kernel, mode="same") > 0 for i in range(2)], axis=1)
    vals = []
    for name, e in errs.items():
        if name.startswith(("left_hip", "left_knee", "left_ankle")):
            vals.append(e[~contact[:, 0]])
        elif name.startswith(("right_hip", "right_knee", "right_ankle")):
            vals.append(e[~contact[:, 1]])
        else:
            vals.append(e)
    return float(np.mean(np.concatenate(vals)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--all", action="store_true", help="also the dance and martial-arts trials")
    args = ap.parse_args(argv)
    print(f"CPU: {cpu_name()}; Python {platform.python_version()}; NumPy {np.__version__}")
    standin = SMPLModel.load(None)
    big = smpl_size_body()
    print(f"bodies: stand-in ({standin.num_vertices} vertices), SMPL-size ({big.num_vertices} vertices, "
          f"{len(big.faces)} faces)\n")  # fmt: skip
    trials = dict(TRIALS, **(BREADTH if args.all else {}))
    header = (f"{'trial':<21}{'body':<10}{'method':<9}{'|h| p95':>8}{'sink':>11}{'float':>11}"
              f"{'skate':>7}{'src':>6}{'air':>6}{'src':>5}{'limb out':>9}{'far':>6}{'ms':>7}"
              f"{'none/x':>8}{'naive/x':>8}")  # fmt: skip
    asf, amc = TRIALS["07_05 walk (bundled)"]
    walk = smplmocap.load(asf, amc)
    for bname, model, issue in (("stand-in", standin, "-35 to +31"),
                                ("SMPL-size", big, "-52 to +43 on its 6,890-vertex body")):  # fmt: skip
        low = lowest_per_frame(model, smplmocap.retarget(walk, model, ground=False)) * 1000
        print(f"issue's figure: 07_05 on the {bname} body as retargeted, lowest body vertex "
              f"{np.percentile(low, 5):+.0f} mm to {np.percentile(low, 95):+.0f} mm (5th-95th "
              f"percentile over frames; the issue measured {issue})")  # fmt: skip
    print()
    print(header)
    verdicts = []
    summary: dict[str, list[tuple[float, float, float, float]]] = {}
    for tname, (asf, amc) in trials.items():
        if not Path(amc).is_file():
            print(f"{tname}: {amc} missing, skipped")
            continue
        motion = smplmocap.load(asf, amc)
        for bname, model in (("stand-in", standin), ("SMPL-size", big)):
            raw = smplmocap.retarget(motion, model, ground=False)
            im = Imitator(motion.skeleton, model)
            fk = forward_kinematics(motion.skeleton, motion, scale=im.scale)
            contacts = capture_contacts(motion.skeleton, fk.positions, motion.fps)
            left, right = skeleton_foot_points(motion.skeleton, fk.positions)
            src = foot_figures(left, right, contacts.contact, floor=contacts)
            if bname == "stand-in":
                print(f"  {tname} capture: {contacts!r}")
            flight = ~contacts.contact.any(axis=1)
            src_air = float(np.mean(contacts.heights[flight].min(axis=1))) * 1000 if flight.any() else float("nan")
            methods = {
                "none": (lambda r=raw: r),
                "naive": (lambda m=model, r=raw: naive_ground(m, r)),
                "ground": (lambda m=model, r=raw, c=contacts: ground(r, m, c)),
                "fix-feet": (lambda m=model, r=raw, c=contacts: fix_feet(r, m, c)),
            }
            li, ri = foot_vertex_indices(model)
            floor = floor_height(contacts)
            blend = round(BLEND_S * motion.fps)
            rows = {}
            for mname, fn in methods.items():
                result, seconds = timed(fn, args.runs)
                ms = seconds * 1000.0
                v = model.forward(result.pose, result.betas, result.trans).vertices
                figs = foot_figures(v[:, li], v[:, ri], contacts.contact, floor=floor)
                air = float(np.mean(v[flight, :, 1].min(axis=1)) - floor) * 1000 if flight.any() else float("nan")
                errs = limb_errors(motion.skeleton, fk, model, result)
                limb = limb_outside(errs, contacts.contact)
                far = limb_outside(errs, contacts.contact, grow=blend + 1)
                rows[mname] = (figs, limb, far, air, ms)

            def ratio(a: float, b: float) -> str:
                return f">{a / 0.1:.0f}" if b < 0.1 else f"{a / b:.1f}"

            for mname, (figs, limb, far, air, ms) in rows.items():
                print(f"{tname:<21}{bname:<10}{mname:<9}{figs.abs_p95:8.1f}"
                      f"{figs.penetration_mean:5.1f}/{figs.penetration_p95:<5.1f}"
                      f"{figs.float_mean:5.1f}/{figs.float_p95:<5.1f}{figs.skate_mean:7.2f}"
                      f"{src.skate_mean:6.2f}{air:6.0f}{src_air:5.0f}{limb:9.2f}{far:6.2f}{ms:7.0f}"
                      f"{ratio(rows['none'][0].abs_p95, figs.abs_p95):>8}"
                      f"{ratio(rows['naive'][0].abs_p95, figs.abs_p95):>8}")  # fmt: skip
            if tname in TRIALS:
                for mname, (figs, limb, _, _, ms) in rows.items():
                    summary.setdefault(mname, []).append((figs.abs_p95, figs.skate_mean - src.skate_mean, limb, ms))
                figs, limb, far, _, _ = rows["fix-feet"]
                ok = figs.abs_p95 <= 10 and figs.skate_mean <= src.skate_mean + 1 and limb <= 2
                ok = ok and abs(far - rows["none"][2]) < 1e-6
                verdicts.append((tname, bname, ok, figs.abs_p95, figs.skate_mean - src.skate_mean, limb, far - rows["none"][2]))
    print(f"\nmedians over the walks and runs ({len(summary.get('none', []))} trial-body pairs):")
    print(f"  {'method':<9}{'|h| p95 mm':>11}{'skate - src':>12}{'limb out':>9}{'ms':>7}{'none/x':>8}{'naive/x':>8}")
    med = {m: [statistics.median(c) for c in zip(*v)] for m, v in summary.items()}
    for mname, (h, ds, limb, ms) in med.items():
        r1 = med["none"][0] / max(h, 0.1)
        r2 = med["naive"][0] / max(h, 0.1)
        mark = ">" if h < 0.1 else ""
        print(f"  {mname:<9}{h:11.1f}{ds:+12.2f}{limb:9.2f}{ms:7.0f}{mark + f'{r1:.1f}':>8}{mark + f'{r2:.1f}':>8}")
    print("\ntargets with --fix-feet (walks and runs): |h| p95 <= 10 mm, skate <= source + 1 mm/frame, "
          "limb-direction error outside contacts <= 2 deg mean and unchanged beyond the blend frames")  # fmt: skip
    for tname, bname, ok, h, ds, limb, dfar in verdicts:
        print(f"  {'met   ' if ok else 'MISSED'} {tname:<21}{bname:<10} |h| p95 {h:5.1f} mm, skate "
              f"{ds:+.2f} mm/frame vs source, limb out {limb:.2f} deg (change beyond blend {dfar:+.1e})")  # fmt: skip
    return 0 if all(v[2] for v in verdicts) else 1


if __name__ == "__main__":
    sys.exit(main())
