"""The batch conversion of captures to SMPL ``.npz`` files, one trial or a whole tree, in local
processes: what ``smplmocap convert`` runs (:mod:`smplmocap.commands.convert` parses its
arguments and prints its summary) and what every Dask worker of :mod:`smplmocap.batch.cluster` runs
for one trial (:func:`run_one`).

Every output is written atomically (hidden temporary file, renamed when complete). A batch
skips outputs that exist, carries on past bad trials and returns one :class:`TrialResult` per
trial attempted; an interrupted batch leaves no partial output and a rerun finishes the rest.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import functools
import logging
import multiprocessing as mp
import os
import re
import signal
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

from .._io import check_can_write, is_stale_temp
from .._optional import optional
from ..body.resample import resample_motion
from ..capture.glitches import despike, glitch_table
from ..errors import RetargetError, UsageError
from ..limits import CMU_FPS
from ..pipeline import read_motion, resolve_model, retarget_motion

__all__ = [
    "ConvertOptions",
    "Trial",
    "TrialResult",
    "body_model",
    "clean_stale_temps",
    "convert_repaired",
    "convert_trial",
    "discover",
    "file_size",
    "find_asf",
    "note_layout",
    "output_layout",
    "plan_batch",
    "progress_bar",
    "run_batch",
    "run_one",
    "tick",
]

log = logging.getLogger(__name__)

_TMP_PATTERN = re.compile(r"^\..+\.part\.npz$")


@dataclass(frozen=True)
class ConvertOptions:
    model: str | None = None
    fps: float | None = CMU_FPS  # None: the file's own rate (BVH), CMU's for AMC
    up: str | None = None  # None: the layout's own (y for smpl, z for AMASS's smplh / smplx)
    layout: str | None = None  # None: the model's family
    out_fps: float | None = None  # None: the capture rate
    fit_shape: bool = True
    scale: float | None = None
    overwrite: bool = False
    joint_map: str | None = None
    capture_up: str | None = None
    take: str | None = None  # an FBX input's animation stack (None: its only animated one)
    hands: str = "auto"
    ground: bool = True
    fix_feet: bool = False
    despike: bool = False
    face: str | None = None  # None: the capture's own heading (see pipeline.face_trial)


@dataclass(frozen=True)
class Trial:
    """One batch job: ``asf`` may be None when no skeleton was found for the AMC; a BVH job has
    ``amc`` = ``asf`` = the .bvh file."""

    amc: Path
    asf: Path | None
    out: Path


@dataclass(frozen=True)
class TrialResult:
    amc: str
    ok: bool
    frames: int = 0
    seconds: float = 0.0
    error: str = ""
    despiked: int = 0  # source frames replaced by --despike


# --------------------------------------------------------------------------------------------
# One trial
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def body_model(path: str | None):
    """The body model, read once per process (a batch worker converts many trials with it)."""
    return resolve_model(path)


def convert_trial(asf: str | os.PathLike[str], amc: str | os.PathLike[str] | None, out: str | os.PathLike[str],
                  options: ConvertOptions = ConvertOptions()) -> int:  # fmt: skip
    """Convert one trial (ASF + AMC, or a BVH with ``amc`` None) to ``out`` (atomic); returns the
    number of frames. Raises on bad input."""
    return convert_repaired(asf, amc, out, options)[0]


def convert_repaired(asf, amc, out, options: ConvertOptions) -> tuple[int, tuple]:
    """:func:`convert_trial`, also returning the glitches ``--despike`` repaired."""
    out_p = Path(out)
    if out_p.suffix != ".npz":
        raise UsageError(f"{out_p}: the output must be a .npz file")
    check_can_write(out_p, overwrite=options.overwrite)  # before the slow work
    model = body_model(options.model)
    motion = read_motion(asf, amc, scale=options.scale, fps=options.fps,
                         capture_up=options.capture_up, take=options.take)  # fmt: skip
    repaired: tuple = ()
    if options.despike:
        motion, repaired = despike(motion)
        if repaired:
            print(f"smplmocap convert: {amc or asf}: --despike replaced "
                  f"{sum(g.frames for g in repaired)} frame(s) in {len(repaired)} glitch(es): "
                  + "; ".join(glitch_table(repaired, motion.frame_numbers)), file=sys.stderr)  # fmt: skip
    smpl = retarget_motion(motion, model, scale=options.scale, fit_shape=options.fit_shape,
                           joint_map_overrides=options.joint_map, hands=options.hands,
                           ground=options.ground, fix_feet=options.fix_feet,
                           face=options.face)  # fmt: skip
    if options.out_fps is not None:
        smpl = resample_motion(smpl, options.out_fps)
    layout, up = output_layout(options, model)
    smpl.save(out_p, up=up, layout=layout, overwrite=options.overwrite)
    return smpl.num_frames, repaired


def output_layout(options: ConvertOptions, model) -> tuple[str, str]:
    """(layout, up axis) written: ``--layout`` or the model's family; ``--up`` or the layout's
    convention (AMASS files are Z-up, smplmocap's SMPL files Y-up like SMPL itself)."""
    layout = options.layout or model.family
    return layout, options.up or ("y" if layout == "smpl" else "z")


def note_layout(options: ConvertOptions) -> None:
    """Warn once when the layout is not the model's family: the betas belong to the model's
    shape space, and joints the model lacks are written in the flat pose."""
    model = body_model(options.model)
    layout, _ = output_layout(options, model)
    if layout != model.family:
        log.warning("writing the motion of a %s body as --layout %s: joints only one of them has "
                    "are dropped or written flat (zero), and the betas are the %s body's (pose "
                    "the file with that model, or convert with -m a %s model)", model.family,
                    layout, model.family, layout)  # fmt: skip


def run_one(trial: Trial, options: ConvertOptions) -> TrialResult:
    """Batch worker body: never raises for a bad trial (except on interrupt)."""
    t0 = time.perf_counter()
    try:
        if trial.asf is None:
            raise RetargetError(
                f"{trial.amc}: no ASF skeleton found beside it (expected {_subject(trial.amc)}.asf or a single .asf in that folder)"
            )
        one_file = trial.amc.suffix.lower() in (".bvh", ".fbx")
        n, fixed = convert_repaired(trial.asf, None if one_file else trial.amc, trial.out, options)
        dt = time.perf_counter() - t0
        return TrialResult(str(trial.amc), True, n, dt, despiked=sum(g.frames for g in fixed))
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001 - carry on past anything a bad trial does
        return TrialResult(
            str(trial.amc), False, 0, time.perf_counter() - t0, f"{type(exc).__name__}: {exc}"
        )


# --------------------------------------------------------------------------------------------
# Batch
# --------------------------------------------------------------------------------------------


def _subject(amc: Path) -> str:
    """CMU subject of an AMC name: ``07_05-walk`` -> ``07``; no underscore: the whole stem."""
    return re.split(r"[_\-. ]", amc.stem, maxsplit=1)[0]


def _folder_asfs(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix.lower() == ".asf" and p.is_file())


def find_asf(amc: Path, *, asfs: list[Path] | None = None) -> Path | None:
    """The skeleton for ``amc``: ``SS.asf`` for ``SS_TT.amc``, else an ASF whose name starts with
    the subject (``07-walk.asf``), else the only ASF in the folder; None when ambiguous/missing.

    asfs : the ASF files of ``amc``'s folder, when the caller has listed them already."""
    asfs = _folder_asfs(amc.parent) if asfs is None else asfs
    if not asfs:
        return None
    subj = _subject(amc)
    exact = [p for p in asfs if p.stem == subj]
    if exact:
        return exact[0]
    prefixed = [p for p in asfs if re.match(re.escape(subj) + r"([_\-. ]|$)", p.stem)]
    if len(prefixed) == 1:
        return prefixed[0]
    if len(asfs) == 1:
        return asfs[0]
    return None


def discover(in_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> list[Trial]:
    """Every ``.amc`` (with its ASF), ``.bvh`` and ``.fbx`` under ``in_dir`` (sorted), with its output path
    under ``out_dir`` (same relative folder, ``.npz`` suffix)."""
    root = Path(in_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: batch input folder not found")
    out_root = Path(out_dir)
    trials = []
    kinds = (".amc", ".bvh", ".fbx")
    folders: dict[Path, list[Path]] = {}  # each folder's ASFs, listed once (not once per AMC)
    for amc in sorted(p for p in root.rglob("*") if p.suffix.lower() in kinds and p.is_file()):
        rel = amc.relative_to(root).with_suffix(".npz")
        if amc.suffix.lower() in (".bvh", ".fbx"):
            asf: Path | None = amc
        else:
            if amc.parent not in folders:
                folders[amc.parent] = _folder_asfs(amc.parent)
            asf = find_asf(amc, asfs=folders[amc.parent])
        trials.append(Trial(amc=amc, asf=asf, out=out_root / rel))
    return trials


def clean_stale_temps(out_dir: Path) -> int:
    """Remove hidden temporary files left by killed runs (their writer's pid is dead); those of
    a run still writing into the same folder stay. Returns how many were removed."""
    n = 0
    if out_dir.is_dir():
        for p in out_dir.rglob(".*.part.npz"):
            if _TMP_PATTERN.match(p.name) and is_stale_temp(p):
                try:
                    p.unlink()
                    n += 1
                except OSError:  # pragma: no cover
                    pass
    return n


def _die_with_parent(parent: int) -> None:  # pragma: no cover - runs in the workers
    """Have the kernel send this worker SIGTERM when the batch parent dies (Linux), so that a
    ``kill -9`` of the parent leaves no orphans; exit at once if the parent is already gone."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pool's own shutdown is all there is
        log.debug("prctl(PR_SET_PDEATHSIG) not available")
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _worker_init(model: str | None, parent: int | None = None) -> None:  # pragma: no cover
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and cancels
    # SIGTERM (from the parent, or the kernel when the parent dies) ends a worker at once; the
    # temporary file it leaves is removed by the parent or the next batch (its pid is dead)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if parent is not None:
        _die_with_parent(parent)
    try:
        body_model(model)
    except Exception as exc:  # noqa: BLE001 - reported per trial instead
        log.debug("worker could not preload the model: %s", exc)


def plan_batch(in_dir: str | os.PathLike[str], out_root: Path, options: ConvertOptions) -> tuple[list[Trial], int]:
    """(the trials of ``in_dir`` to convert, how many are skipped because their output exists),
    after clearing dead writers' temporaries under ``out_root``: what every batch engine runs."""
    trials = discover(in_dir, out_root)
    stale = clean_stale_temps(out_root)
    if stale:
        log.info("removed %d stale temporary file(s) under %s", stale, out_root)
    todo = [t for t in trials if options.overwrite or not t.out.exists()]
    return todo, len(trials) - len(todo)


def run_batch(in_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str], options: ConvertOptions,
              *, jobs: int = 1, progress: bool = True, stream=None) -> tuple[list[TrialResult], int]:  # fmt: skip
    """Convert a tree in ``jobs`` local processes; returns (results of the trials attempted,
    number skipped as existing). :func:`smplmocap.batch.cluster.run_batch` is the same on a Dask
    cluster."""
    out_root = Path(out_dir)
    todo, skipped = plan_batch(in_dir, out_root, options)
    results: list[TrialResult] = []
    bar = progress_bar(len(todo), progress, stream)
    try:
        if jobs <= 1 or len(todo) <= 1:
            for t in todo:
                results.append(run_one(t, options))
                tick(bar, results[-1])
        else:
            _run_pool(todo, options, jobs, results, bar, out_root)
    finally:
        if bar is not None:
            bar.close()
        clean_stale_temps(out_root)  # every worker has stopped by now
    return results, skipped


def _run_pool(
    todo: list[Trial],
    options: ConvertOptions,
    jobs: int,
    results: list[TrialResult],
    bar,
    out_root: Path,
) -> None:
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    attempts = {t.amc: 0 for t in todo}
    # longest first (AMC size ~ frames), so that no long trial is left running alone at the end
    pending = sorted(todo, key=lambda t: -file_size(t.amc))
    while pending:
        pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_worker_init,
                                      initargs=(options.model, os.getpid()))  # fmt: skip
        queue, pending = list(reversed(pending)), []
        running: dict[cf.Future, Trial] = {}
        broken = False
        try:
            # at most `jobs` trials in flight, so that Ctrl-C stops after the running ones
            while queue or running:
                while queue and len(running) < jobs and not broken:
                    t = queue.pop()
                    attempts[t.amc] += 1
                    try:
                        running[pool.submit(run_one, t, options)] = t
                    except BrokenProcessPool:
                        attempts[t.amc] -= 1
                        queue.append(t)
                        broken = True
                if broken and not running:
                    pending.extend(reversed(queue))
                    break
                done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    t = running.pop(fut)
                    try:
                        res = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        if attempts[t.amc] < 2:
                            pending.append(t)  # retry once in a fresh pool
                            continue
                        res = TrialResult(
                            str(t.amc),
                            False,
                            0,
                            0.0,
                            "worker process died (killed or out of memory)",
                        )
                    results.append(res)
                    tick(bar, res)
        except KeyboardInterrupt:
            for fut in running:
                fut.cancel()
            raise
        except BaseException:  # SIGTERM (_io.Terminated, a SystemExit) or a bug: stop the workers now
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()  # their temporaries go in run_batch once they are dead
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        if pending:
            # the broken pool has stopped all its workers: temporaries left by the dead one go
            clean_stale_temps(out_root)
            log.warning("a worker process died; retrying %d trial(s) in a new pool", len(pending))


def file_size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def progress_bar(total: int, enabled: bool, stream):
    tqdm_module = optional("tqdm") if enabled and total else None  # progress is a nicety
    if tqdm_module is None:
        return None
    tqdm = tqdm_module.tqdm
    tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked while it runs
    return tqdm(total=total, unit="trial", file=stream or sys.stderr, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}, {rate_fmt}{postfix}]")  # fmt: skip


def tick(bar, res: TrialResult) -> None:
    if bar is not None:
        bar.update(1)
        bar.set_postfix_str(
            Path(res.amc).name if res.ok else f"FAILED {Path(res.amc).name}", refresh=False
        )
