"""``smplmocap convert``: ASF/AMC to AMASS-style SMPL ``.npz``, one trial or a whole tree.

Single trial::

    smplmocap convert 07.asf 07_05.amc -o 07_05.npz [-m MODEL] [--fps HZ] [--up y|z]
                      [--layout smpl|smplh|smplx] [--out-fps HZ] [--no-fit-shape] [--scale S]
                      [--despike] [--overwrite]

``--layout`` picks the file layout (default: the model's family): ``smpl`` (poses (F, 72)),
``smplh`` (AMASS SMPL+H G) or ``smplx`` (AMASS SMPL-X G); the AMASS layouts are Z-up unless
``--up y``. ``--out-fps`` resamples (slerp) before writing.

Batch (CMU layout ``SS/SS.asf`` + ``SS/SS_TT.amc``, or any folder where one ASF sits beside its
AMCs)::

    smplmocap convert --batch IN_DIR -o OUT_DIR [-j N] [--overwrite]
    smplmocap convert --batch IN_DIR -o OUT_DIR --scheduler [tcp://HOST:PORT] | --scheduler-file FILE
                      [--timeout S]

``--scheduler`` / ``--scheduler-file`` run the batch on a Dask cluster (:mod:`smplmocap.batch.cluster`;
``pip install 'smplmocap[cluster]'``): the workers need not see the files.

Every output is written atomically (hidden temporary file, renamed when complete). A batch
skips outputs that exist, carries on past bad trials, reports a summary of the failures on
stderr and exits 1 if any trial failed; an interrupted batch leaves no partial output and a rerun
finishes the rest.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from ..batch.cluster import DEFAULT_TIMEOUT, close, connect
from ..batch.cluster import run_batch as run_on_cluster
from ..batch.local import (  # re-exported: the batch lived here
    ConvertOptions,
    Trial,
    TrialResult,
    body_model,
    convert_repaired,
    convert_trial,
    discover,
    find_asf,
    note_layout,
    output_layout,
    plan_batch,
)
from ..batch.local import run_batch as run_local_batch
from ..errors import UsageError
from ..pipeline import input_kind
from ._args import (
    add_capture_arguments,
    add_model_argument,
    add_out_fps_argument,
    check_positive,
    feet_options,
    number,
)

__all__ = [
    "ConvertOptions",
    "Trial",
    "TrialResult",
    "add_arguments",
    "convert_trial",
    "discover",
    "find_asf",
    "output_layout",
    "plan_batch",
    "run",
    "run_batch",
]

LAYOUTS = ("smpl", "smplh", "smplx")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("asf", nargs="?", help="subject skeleton (.asf), or one motion .bvh or .fbx")
    parser.add_argument("amc", nargs="?", help="motion (.amc; none for a .bvh or .fbx)")
    parser.add_argument(
        "-o", "--output", required=True, help="output .npz (with --batch: output folder)"
    )
    add_model_argument(parser)
    add_capture_arguments(parser)
    parser.add_argument(
        "--batch", metavar="IN_DIR", default=None, help="convert every AMC and BVH under IN_DIR"
    )
    parser.add_argument(
        "-j", "--jobs", type=int, default=1, help="worker processes for --batch (default 1)"
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", nargs="?", const="", default=None,
        help="with --batch: convert on the Dask cluster of this scheduler (tcp://HOST:PORT; no "
        "value: DASK_SCHEDULER_ADDRESS or Dask's configuration); pip install 'smplmocap[cluster]'",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler-file", metavar="FILE", default=None,
        help="with --batch: the Dask cluster whose scheduler wrote FILE (dask scheduler --scheduler-file)",
    )  # fmt: skip
    parser.add_argument(
        "--timeout", type=number, default=None, metavar="S",
        help="with --scheduler: seconds to reach the scheduler and to wait for a worker (default 30)",
    )  # fmt: skip
    add_out_fps_argument(parser)
    parser.add_argument(
        "--up", choices=("y", "z"), default=None,
        help="up axis of the output (default: y for --layout smpl, z for the AMASS layouts)",
    )  # fmt: skip
    parser.add_argument(
        "--layout", choices=LAYOUTS, default=None,
        help="file layout: smpl = poses (F, 72); smplh = AMASS SMPL+H G; smplx = AMASS SMPL-X G "
        "(default: the model's family)",
    )  # fmt: skip
    parser.add_argument(
        "--no-fit-shape", dest="fit_shape", action="store_false", help="keep betas at zero"
    )
    parser.add_argument(
        "--despike", action="store_true",
        help="replace source frames where a bone turns faster than a body can (over 90 deg in "
        "one 120 Hz frame) by the slerp between the clean frames around them, and report them",
    )  # fmt: skip
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    parser.add_argument(
        "--no-progress", dest="progress", action="store_false", help="no progress bar"
    )


def run_batch(in_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str], options: ConvertOptions,
              *, jobs: int = 1, progress: bool = True, stream=None, client=None) -> tuple[list[TrialResult], int]:  # fmt: skip
    """Convert a tree; returns (results of the trials attempted, number skipped as existing):
    :func:`smplmocap.batch.local.run_batch` in ``jobs`` local processes, or with ``client`` (a
    ``distributed.Client``) :func:`smplmocap.batch.cluster.run_batch` on its Dask cluster.
    """
    if client is not None:
        return run_on_cluster(client, in_dir, out_dir, options, progress=progress, stream=stream)
    return run_local_batch(in_dir, out_dir, options, jobs=jobs, progress=progress, stream=stream)


def _options(args: argparse.Namespace) -> ConvertOptions:
    check_positive(args, "scale", "fps", "out_fps")
    return ConvertOptions(model=args.model, fps=args.fps, up=args.up, fit_shape=args.fit_shape,
                          scale=args.scale, overwrite=args.overwrite, joint_map=args.joint_map,
                          capture_up=args.capture_up, take=args.take, layout=args.layout,
                          out_fps=args.out_fps, hands=args.hands, despike=args.despike,
                          **feet_options(args))  # fmt: skip


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _jobs(requested: int) -> int:
    """``-j`` capped at the cores this process may use (more workers only add memory), with a
    note on stderr when capped."""
    cores = _cores()
    if requested > cores:
        print(f"smplmocap convert: note: -j {requested} capped at {cores} (the cores available)",
              file=sys.stderr)  # fmt: skip
        return cores
    return max(1, requested)


def _run_on_cluster(args: argparse.Namespace, options: ConvertOptions) -> tuple[list[TrialResult], int]:
    if args.scheduler is not None and args.scheduler_file is not None:
        raise UsageError("give either --scheduler or --scheduler-file, not both")
    if args.jobs != 1:
        raise UsageError("-j is the local pool's; on a Dask cluster the workers' threads set the pace")
    check_positive(args, "timeout")
    timeout = DEFAULT_TIMEOUT if args.timeout is None else args.timeout
    client = connect(args.scheduler, scheduler_file=args.scheduler_file, timeout=timeout)
    try:
        return run_on_cluster(client, args.batch, args.output, options,
                                 progress=args.progress, timeout=timeout)  # fmt: skip
    finally:
        close(client)


def run(args: argparse.Namespace) -> int:
    options = _options(args)
    if args.batch is None and (args.scheduler is not None or args.scheduler_file is not None):
        raise UsageError("--scheduler and --scheduler-file go with --batch IN_DIR")
    if args.batch is not None:
        if args.asf or args.amc:
            raise UsageError("give either ASF AMC or --batch IN_DIR, not both")
        note_layout(options)  # and a bad model is one error, not one per trial
        t0 = time.perf_counter()
        if args.scheduler is not None or args.scheduler_file is not None:
            results, skipped = _run_on_cluster(args, options)
        else:
            results, skipped = run_batch(
                args.batch, args.output, options, jobs=_jobs(args.jobs), progress=args.progress
            )
        dt = time.perf_counter() - t0
        ok = [r for r in results if r.ok]
        bad = [r for r in results if not r.ok]
        rate = len(results) / dt if dt > 0 else 0.0
        print(f"smplmocap convert: {len(ok)} converted, {skipped} skipped (exist), {len(bad)} failed "
              f"in {dt:.1f} s ({rate:.2f} trials/s)", file=sys.stderr)  # fmt: skip
        if options.despike:
            fixed = [r for r in ok if r.despiked]
            print(f"smplmocap convert: --despike replaced {sum(r.despiked for r in fixed)} frame(s) "
                  f"in {len(fixed)} trial(s)", file=sys.stderr)  # fmt: skip
        for r in sorted(bad, key=lambda r: r.amc):
            print(f"  FAILED {r.amc}: {r.error}", file=sys.stderr)
        return 1 if bad else 0
    single_bvh = bool(args.asf) and not args.amc and input_kind(args.asf) in ("bvh", "fbx")
    if args.asf and not args.amc and not single_bvh and input_kind(args.asf) == "npz":
        raise UsageError(f"{args.asf}: an SMPL motion .npz is converted already; convert reads "
                         "captures (ASF AMC, or one .bvh or .fbx); play or re-export it with view, render or export")  # fmt: skip
    if not args.asf or not (args.amc or single_bvh):
        raise UsageError("need SUBJECT.asf MOTION.amc, or MOTION.bvh or MOTION.fbx (or --batch IN_DIR)")
    note_layout(options)
    n, fixed = convert_repaired(args.asf, args.amc, args.output, options)
    layout, up = output_layout(options, body_model(options.model))
    note = "" if not options.despike else f", {sum(g.frames for g in fixed)} frame(s) despiked"
    print(f"smplmocap convert: wrote {args.output} ({n} frames, layout {layout}, up={up}{note})",
          file=sys.stderr)  # fmt: skip
    return 0
