"""``smplmocap fidelity ASF AMC [-m MODEL] [-o report.png|report.html]`` (or ``MOTION.bvh``): how
closely the SMPL body follows the capture, as a table on stdout or as a picture.

The picture (matplotlib, the ``plot`` extra) has three panels:

- per-joint errors: limb direction (degrees, mean bar and p95 tick) and position (mm);
- foot heights over time: the capture's lowest foot point and the body's lowest foot vertex per
  foot above the floor, with the capture's foot contacts shaded and glitch frames marked;
- glitches: per bone, the source frames where it turns faster than a body can.

``.html`` holds the same picture (embedded) with the text report. Outputs are written
atomically and never replace a file unless ``--overwrite``.
"""

from __future__ import annotations

import argparse
import base64
import html
import io
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path, check_can_write
from .._optional import require
from ..capture.glitches import glitch_table, limit_per_frame
from ..errors import RetargetError, UsageError
from ..fidelity_report import fidelity
from ..pipeline import input_kind, load_trial
from ..retargeting.contacts import body_foot_points
from ..retargeting.feet import floor_height
from ._args import (
    add_capture_arguments,
    add_model_argument,
    check_positive,
    trial_options,
)

#: picture size in pixels (width, height) and the resolution it is drawn at
SIZE = (1400, 1000)
DPI = 100
KINDS = (".png", ".html")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("asf", help="subject skeleton (.asf), or one motion .bvh or .fbx")
    parser.add_argument("amc", nargs="?", help="motion (.amc; none for a .bvh or .fbx)")
    add_model_argument(parser)
    parser.add_argument(
        "-o", "--output", default=None, metavar="REPORT",
        help="write the picture: report.png, or report.html (picture and text); default: print "
        "the text report",
    )  # fmt: skip
    add_capture_arguments(parser, hands=False)
    parser.add_argument("--overwrite", action="store_true", help="replace an existing report")


# ------------------------------------------------------------------------------------ text


def report_lines(trial, rep) -> list[str]:
    """The text report: summary figures, the per-joint table, the glitches per bone."""
    name = trial.amc_name or trial.asf_name or "?"
    lines = [
        f"trial         {name} ({rep.frames} frames at {trial.fps:g} fps, body {trial.smpl.model_name})",
        (f"limb dirs     mean {rep.limb_direction_mean:.2f} deg, "
         f"p95 {rep.limb_direction_p95:.2f} deg, max {rep.limb_direction_max:.2f} deg"),
        f"positions     mean {rep.position_mean:.1f} mm, p95 {rep.position_p95:.1f} mm",
        (f"limb twist    mean {rep.limb_twist_mean:.1f} deg, max {rep.limb_twist_max:.1f} deg "
         "(SMPL's hinge against the captured limb's bending plane)"),
        (f"pelvis facing mean {rep.pelvis_facing_mean:.1f} deg, max {rep.pelvis_facing_max:.1f} deg"),
        rep.placement_line(),
        f"axis-angle    {rep.flips} flip(s) of joints, {rep.root_jumps} root jump(s) (one per full turn)",
    ]
    for label, fig in (("feet capture", rep.feet_source), ("feet body", rep.feet_body)):
        if fig is not None:
            lines.append(f"{label:<14}{fig.line()}")
    if rep.glitches:
        lines.append(f"glitches      {len(rep.glitches)} span(s) (frames as in the file):")
        lines += [f"  {ln}" for ln in glitch_table(rep.glitches, trial.motion.frame_numbers)]
    elif limit_per_frame(trial.fps) >= 180.0:
        lines.append(f"glitches      not detectable at {trial.fps:g} fps")
    else:
        lines.append("glitches      none")
    return lines + ["", rep.table()]


# --------------------------------------------------------------------------------- picture


def foot_heights(trial, rep) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(capture, body) lowest foot height above the floor per frame and foot, (F, 2) metres
    each, or None where there are no feet (no contacts in the report)."""
    contacts = rep.contacts
    if contacts is None:
        return None, None

    smpl = trial.smpl
    left, right = body_foot_points(trial.model, smpl.pose, smpl.betas, smpl.trans)
    body = np.stack([left[..., 1].min(axis=1), right[..., 1].min(axis=1)], axis=1)
    return np.asarray(contacts.heights, np.float64), body - floor_height(contacts)


def draw(trial, rep):
    """The report as a matplotlib ``Figure`` (no pyplot: no window, no global state)."""
    figure = require("matplotlib.figure", "plot", why="the fidelity picture", package="matplotlib")
    fig = figure.Figure(figsize=(SIZE[0] / DPI, SIZE[1] / DPI), dpi=DPI, layout="constrained")
    ax_j, ax_f, ax_g = fig.subplots(3, 1, height_ratios=[1.1, 1.0, 0.7])
    name = trial.amc_name or trial.asf_name or "trial"
    fig.suptitle(
        f"{name}: limb directions {rep.limb_direction_mean:.2f} deg mean "
        f"(p95 {rep.limb_direction_p95:.2f}), positions {rep.position_mean:.1f} mm mean, "
        f"{len(rep.glitches)} glitch span(s), {rep.flips} flip(s)"
    )
    _joint_panel(ax_j, rep)
    _feet_panel(ax_f, trial, rep)
    _glitch_panel(ax_g, trial, rep)
    return fig


def _joint_panel(ax, rep) -> None:
    joints = rep.joints
    x = np.arange(len(joints))
    mean = np.array([j.direction_mean for j in joints])
    p95 = np.array([j.direction_p95 for j in joints])
    ax.bar(x - 0.2, np.nan_to_num(mean), 0.4, color="tab:blue", label="direction mean (deg)")
    ax.errorbar(x - 0.2, np.nan_to_num(mean), yerr=[np.zeros_like(mean), np.nan_to_num(p95 - mean)],
                fmt="none", ecolor="navy", capsize=3, label="direction p95")  # fmt: skip
    ax.set_ylabel("direction error (deg)")
    ax.set_xticks(x, [j.joint for j in joints], rotation=45, ha="right", fontsize=8)
    ax.set_xlim(-0.7, len(joints) - 0.3)
    pos = ax.twinx()
    pos.bar(x + 0.2, [j.position_mean for j in joints], 0.4, color="tab:orange",
            label="position mean (mm)")  # fmt: skip
    pos.set_ylabel("position error (mm)")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = pos.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8)
    ax.set_title("per-joint error (bars: mean; ticks: p95)", fontsize=10)


def _glitch_frames(rep) -> list[tuple[int, int]]:
    return sorted({(g.first, g.last) for g in rep.glitches})


def _feet_panel(ax, trial, rep) -> None:
    F = rep.frames
    t = np.arange(F) / trial.fps
    src, body = foot_heights(trial, rep)
    ax.set_title("lowest foot point above the floor (shaded: the capture's foot contacts, green "
                 "left, purple right; red: glitch frames)", fontsize=10)  # fmt: skip
    if src is None:
        ax.text(0.5, 0.5, "no feet mapped: no foot heights", ha="center", transform=ax.transAxes)
    else:
        colours = ("tab:green", "tab:purple")
        for side, label in enumerate(("left", "right")):
            c = colours[side]
            ax.plot(t, src[:, side] * 1000, color=c, lw=0.8, ls="--", label=f"{label} capture")
            ax.plot(t, body[:, side] * 1000, color=c, lw=1.4, label=f"{label} body")
            for a, b in rep.contacts.runs(side):  # frames a .. b - 1
                ax.axvspan(a / trial.fps, b / trial.fps, color=c, alpha=0.13, lw=0)
        ax.axhline(0.0, color="black", lw=0.6)
        # a glitch can throw a foot a metre: scale to the bulk of the trial, glitches are marked
        both = np.concatenate([src, body]).ravel() * 1000
        both = both[np.isfinite(both)]
        if both.size:
            lo, hi = np.percentile(both, [0.5, 99.5])
            pad = 0.15 * max(hi - lo, 1.0)
            ax.set_ylim(min(lo - pad, -50.0), max(hi + pad, 100.0))
        ax.legend(loc="upper right", fontsize=8, ncol=4, framealpha=0.9)
    for a, b in _glitch_frames(rep):
        ax.axvspan(t[a], t[b] + 1 / trial.fps, color="red", alpha=0.35, lw=0)
    ax.set_ylabel("height (mm)")
    ax.set_xlim(0, F / trial.fps)
    ax.set_xlabel("time (s)")


def _glitch_panel(ax, trial, rep) -> None:
    F = rep.frames
    bones = sorted({g.bone for g in rep.glitches})
    ax.set_title("glitches: source frames where a bone turns faster than a body can", fontsize=10)
    ax.set_xlim(0, F / trial.fps)
    ax.set_xlabel("time (s)")
    if not bones:
        ax.set_yticks([])
        ax.text(0.5, 0.5, "no glitches", ha="center", va="center", transform=ax.transAxes)
        return
    for row, bone in enumerate(bones):
        spans = [(g.first / trial.fps, max(g.frames, 2) / trial.fps) for g in rep.glitches
                 if g.bone == bone]  # fmt: skip
        ax.broken_barh(spans, (row - 0.35, 0.7), color="red")
    ax.set_yticks(range(len(bones)), bones, fontsize=8)
    ax.set_ylim(-0.6, len(bones) - 0.4)


def write_report(trial, rep, path: str | Path, *, overwrite: bool = False) -> Path:
    """Draw the report into ``path`` (.png, or .html with the text report), atomically."""
    p = Path(path)
    kind = p.suffix.lower()
    fig = draw(trial, rep)
    with atomic_path(p, overwrite=overwrite) as tmp:
        if kind == ".png":
            fig.savefig(tmp, format="png", dpi=DPI)
        else:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=DPI)
            png = base64.b64encode(buf.getvalue()).decode("ascii")
            title = html.escape(trial.amc_name or trial.asf_name or "trial")
            text = html.escape("\n".join(report_lines(trial, rep)))
            tmp.write_text(
                f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>fidelity: {title}"
                f"</title></head>\n<body><h1>fidelity: {title}</h1>\n"
                f"<img alt='fidelity report' src='data:image/png;base64,{png}'>\n"
                f"<pre>{text}</pre>\n</body></html>\n",
                encoding="utf-8",
            )
    return p


# ------------------------------------------------------------------------------ entry point


def run(args: argparse.Namespace) -> int:
    check_positive(args, "fps", "scale")
    if args.amc is None and input_kind(args.asf) not in ("bvh", "fbx"):
        raise UsageError(f"{args.asf}: need the motion too: ASF AMC, or one .bvh or .fbx file")
    out = None
    if args.output is not None:
        out = Path(args.output)
        if out.suffix.lower() not in KINDS:
            raise UsageError(f"{out}: the report is a .png or .html file")
        check_can_write(out, overwrite=args.overwrite)  # before the slow work
        require("matplotlib", "plot", why="the fidelity picture")
    trial = load_trial(args.asf, args.amc, args.model, **trial_options(args))
    if trial.smpl is None:
        raise RetargetError(f"{args.asf}: {trial.message}")
    rep: Any = fidelity(trial.motion, trial.smpl, trial.model)
    if out is None:
        print("\n".join(report_lines(trial, rep)))
        return 0
    write_report(trial, rep, out, overwrite=args.overwrite)
    print(f"smplmocap fidelity: wrote {out}", file=sys.stderr)
    return 0
