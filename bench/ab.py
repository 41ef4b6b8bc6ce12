"""A/B run of the benchmarks' work between two source trees: is the new tree slower?

    python bench/ab.py --base /work/wt/world --new /path/to/tree [--rounds 3] [--only name,...]
                       [--model SMPL_FILE] [--list] [--json OUT.json]

Every workload below is the work one of the bench/*.py scripts times (source in brackets),
written against what both trees share: the public API (``smplmocap.load``, ``retarget``,
``SMPLModel``, ``fidelity``, ``render_frames``, ``export_glb`` / ``export_bvh`` /
``export_mesh_sequence``, ``smplmocap.asf_amc.read_asf / read_amc / forward_kinematics``) and the
``smplmocap`` command line (``smplmocap.cli.main(argv)`` in process, ``python -m smplmocap.cli``
for the start-up). Nothing here imports a tree's internals or its bench/ and tests/ helpers, so
moving modules around does not change what is timed.

Each workload runs in a fresh interpreter with ``PYTHONPATH=TREE`` (the child checks that
``smplmocap`` comes from TREE), once per tree per round; the order alternates AB, BA, AB, ...
so that drift of the machine's load and cache effects of going second hit both trees alike.
Inside the child the workload's setup (reading inputs, building bodies, one untimed warm-up
call) is not timed; then the work alone runs a few times and the child reports the median. The
figure per tree is the median over rounds. A workload whose feature a tree lacks (FBX, captured
fingers, Dask) is timed in the tree that has it, once, and marked "new only".

Printed: the CPU (/proc/cpuinfo), cores, Python and NumPy, both trees' commits, the load
average, and per workload the medians, new/base and PASS (new/base <= 1.05) or SLOWER. Exit
status 1 when a workload is SLOWER, failed, or is missing from the new tree. Figures on a busy
machine are noise: for a verdict run it on a quiet one.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve()
SHARED = Path(os.environ.get("SMPLMOCAP_SHARED_DATA", HERE.parents[2] / "shared" / "data"))
CMU = {
    "02_01": ("cmu/02/walk.asf", "cmu/02/02_01.amc"),
    "07_05": ("cmu/07/07-walk.asf", "cmu/07/07_05-walk.amc"),
    "09_06": ("cmu/09/09-run.asf", "cmu/09/09_06-run.amc"),
    "131_04": ("cmu/131/131-dance.asf", "cmu/131/131_04-dance.amc"),
    "135_06": ("cmu/135/135-martialArts.asf", "cmu/135/135_06-martialArts.amc"),
}
SAMBA_BVH = "bvh/blender_mixamo_samba.bvh"
SAMBA_FBX = "fbx/mixamo_samba_dancing.fbx"
SLOWER = 1.05
MAX_RUNS = 9

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]


def _hand_chains(par: list[int]) -> list[int]:
    """Five three-joint finger chains from each wrist (20 left, 21 right), SMPL+H / SMPL-X order."""
    for wrist in (20, 21):
        for _ in range(5):
            par += [wrist, len(par), len(par) + 1]
    return par


BODY22 = SMPL_PARENTS[:22]
SMPLH_PARENTS = _hand_chains(list(BODY22))  # 52 joints
SMPLX_PARENTS = _hand_chains(list(BODY22) + [15, 15, 15])  # 55: jaw and eyes under the head


# ---- shared inputs, written once by the parent with NumPy alone --------------------------------


def _family_arrays(parents: list[int], n: int, shape_cols: int, seed: int, dense_fill: float):
    """Random arrays with a body's sizes (not a body: only sizes and sparsity matter), float32."""
    import numpy as np

    rng = np.random.default_rng(seed)
    nj = len(parents)
    v = rng.normal(scale=0.3, size=(n, 3))
    w = np.zeros((n, nj))
    for _ in range(4):  # <= 4 skinning joints per vertex, like SMPL
        w[np.arange(n), rng.integers(0, nj, n)] += rng.random(n)
    w /= w.sum(1, keepdims=True)
    jr = rng.random((nj, n)) * (rng.random((nj, n)) < dense_fill)
    jr[:, 0] += 1e-3
    jr /= jr.sum(1, keepdims=True)
    kt = np.array([parents, list(range(nj))], dtype=np.int64)
    kt[0, 0] = 4294967295
    f32 = np.float32
    return {
        "v_template": v.astype(f32),
        "shapedirs": rng.normal(scale=0.01, size=(n, 3, shape_cols)).astype(f32),
        "posedirs": rng.normal(scale=0.005, size=(n, 3, 9 * (nj - 1))).astype(f32),
        "J_regressor": jr.astype(f32),
        "weights": w.astype(f32),
        "kintree_table": kt.astype(np.uint32),
        "f": rng.integers(0, n, size=(2 * n, 3)).astype(np.uint32),
    }


def write_fixtures(root: Path) -> None:
    """Model files in their publishers' layouts and a batch tree, the same bytes for both trees."""
    import numpy as np

    rng = np.random.default_rng(7)
    # SMPL-X .npz (SMPLX_NEUTRAL.npz): 10,475 vertices, 10 shape + 10 expression columns
    d = _family_arrays(SMPLX_PARENTS, 10475, 20, seed=3, dense_fill=0.02)
    d.update(
        hands_componentsl=rng.normal(size=(45, 45)), hands_componentsr=rng.normal(size=(45, 45)),
        hands_meanl=rng.normal(scale=0.2, size=45), hands_meanr=rng.normal(scale=0.2, size=45),
        lmk_faces_idx=rng.integers(0, 2 * 10475, size=51),
        lmk_bary_coords=rng.dirichlet([1, 1, 1], size=51), gender=np.array("neutral"),
    )  # fmt: skip
    np.savez(root / "SMPLX_NEUTRAL.npz", **d)
    # SMPL+H as AMASS ships it (smplh/neutral/model.npz): 6,890 vertices, 16 betas
    d = _family_arrays(SMPLH_PARENTS, 6890, 16, seed=21, dense_fill=0.02)
    d.update(
        hands_componentsl=rng.normal(size=(45, 45)), hands_componentsr=rng.normal(size=(45, 45)),
        hands_meanl=rng.normal(scale=0.2, size=45), hands_meanr=rng.normal(scale=0.2, size=45),
        gender=np.array("neutral"), bs_style=np.array("lbs"), bs_type=np.array("lrotmin"),
    )  # fmt: skip
    (root / "smplh" / "neutral").mkdir(parents=True)
    np.savez(root / "smplh" / "neutral" / "model.npz", **d)
    # the batch tree: every shared CMU trial and BVH file (bench/convert.py section 4)
    tree = root / "batch"
    for name, (asf, amc) in CMU.items():
        d_ = tree / name
        d_.mkdir(parents=True)
        for rel in (asf, amc):
            (d_ / Path(rel).name).symlink_to(SHARED / rel)
    (tree / "bvh").mkdir()
    for b in sorted((SHARED / "bvh").glob("*.bvh")):
        (tree / "bvh" / b.name).symlink_to(b)


# ---- the workloads (run in the child, against the tree on PYTHONPATH) ---------------------------


class Unavailable(Exception):
    """The tree has no such feature: the workload is not timed there."""


class Ctx:
    def __init__(self, tmp: Path, fixtures: Path, model: str | None) -> None:
        self.tmp, self.fixtures, self.model_file = tmp, fixtures, model
        self._n = itertools.count()

    def out(self, suffix: str) -> Path:
        """A fresh output path (outputs are never overwritten silently)."""
        return self.tmp / f"o{next(self._n)}{suffix}"

    def cmu(self, name: str) -> tuple[Path, Path]:
        a, b = CMU[name]
        return SHARED / a, SHARED / b


def _standin():
    import smplmocap

    return smplmocap.SMPLModel.load(None)


def _smpl_size(parents=SMPL_PARENTS, n=6890, m=13776, seed=0, extra=None):
    """A random SMPL-size body built with the public constructor (bench/smpl_forward.py)."""
    import numpy as np

    import smplmocap

    d = _family_arrays(parents, n, 10, seed, dense_fill=0.02)
    faces = np.random.default_rng(seed + 1).integers(0, n, size=(m, 3)).astype(np.int32)
    return smplmocap.SMPLModel(
        v_template=d["v_template"], shapedirs=d["shapedirs"], posedirs=d["posedirs"],
        J_regressor=d["J_regressor"], weights=d["weights"], parents=np.array(parents),
        faces=faces, gender="neutral", dtype=np.float32, **(extra or {}),
    )  # fmt: skip


def _pose(frames: int, joints: int, seed: int):
    import numpy as np

    rng = np.random.default_rng(seed)
    return (rng.normal(scale=0.4, size=(frames, 3 * joints)).astype(np.float32),
            rng.normal(size=10).astype(np.float32),
            rng.normal(size=(frames, 3)).astype(np.float32))  # fmt: skip


def _cli(argv: list[str]) -> None:
    from smplmocap.cli import main

    rc = main([str(a) for a in argv])
    if rc != 0:
        raise RuntimeError(f"smplmocap {' '.join(map(str, argv))} exited {rc}")


def _needs(module: str, what: str) -> None:
    """New features are found by their module: the baseline has no such module at all."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # its package is missing too (a module of a newer layout)
        found = False
    if not found:
        raise Unavailable(f"no {what} ({module})")


def w_parse_amc(c: Ctx):
    from smplmocap.asf_amc import read_amc, read_asf

    asf, amc = c.cmu("135_06")
    skel = read_asf(asf)
    return lambda: read_amc(amc, skel)


def w_fk_amc(c: Ctx):
    from smplmocap.asf_amc import forward_kinematics, read_amc, read_asf

    asf, amc = c.cmu("135_06")
    skel = read_asf(asf)
    motion = read_amc(amc, skel)
    return lambda: forward_kinematics(skel, motion)


def _bvh_files() -> list[Path]:
    return sorted((SHARED / "bvh").glob("*.bvh"))


def w_bvh_load(c: Ctx):
    import smplmocap

    files = _bvh_files()
    return lambda: [smplmocap.load(f) for f in files]


def w_bvh_fk(c: Ctx):
    import smplmocap
    from smplmocap.asf_amc import forward_kinematics

    caps = [smplmocap.load(f) for f in _bvh_files()]
    return lambda: [forward_kinematics(m.skeleton, m) for m in caps]


def w_forward_b1(c: Ctx):
    model = _smpl_size()
    pose, betas, trans = _pose(50, 24, 1)

    def run():
        for i in range(50):
            model.pose_frame(pose[i], betas, trans[i])

    return run


def _forward(model, frames: int, joints: int, expression: bool = False):
    import numpy as np

    pose, betas, trans = _pose(frames, joints, 1000 + frames)
    kw = {"expression": np.zeros((frames, 10), np.float32)} if expression else {}
    return lambda: model.forward(pose, betas, trans, **kw)


def w_forward_b64(c: Ctx):
    return _forward(_smpl_size(), 64, 24)


def w_forward_b1024(c: Ctx):
    return _forward(_smpl_size(), 1024, 24)


def w_forward_smplx_b64(c: Ctx):
    import smplmocap

    model = smplmocap.SMPLModel.load(c.fixtures / "SMPLX_NEUTRAL.npz")
    return _forward(model, 64, 55, expression=True)


def w_forward_model_b64(c: Ctx):
    import smplmocap

    if not c.model_file:
        raise Unavailable("no --model FILE given (the shared data holds no official model)")
    model = smplmocap.SMPLModel.load(c.model_file)
    return _forward(model, 64, model.num_joints)


def w_load_smplx_model(c: Ctx):
    import smplmocap

    path = c.fixtures / "SMPLX_NEUTRAL.npz"
    return lambda: smplmocap.SMPLModel.load(path)


def w_convert_135_06(c: Ctx):
    asf, amc = c.cmu("135_06")
    return lambda: _cli(["convert", asf, amc, "-o", c.out(".npz")])


def w_convert_bvh(c: Ctx):
    bvh = SHARED / SAMBA_BVH
    return lambda: _cli(["convert", bvh, "-o", c.out(".npz")])


def w_convert_smplx(c: Ctx):
    asf, amc = c.cmu("135_06")
    m = c.fixtures / "SMPLX_NEUTRAL.npz"
    return lambda: _cli(["convert", asf, amc, "-m", m, "-o", c.out(".npz")])


def w_batch_j2(c: Ctx):
    tree = c.fixtures / "batch"
    return lambda: _cli(["convert", "--batch", tree, "-o", c.out(""), "-j", "2", "--no-progress"])


def _retargeted(name: str = "135_06"):
    import smplmocap

    model = _standin()
    asf, amc = (SHARED / p for p in CMU[name])
    motion = smplmocap.load(asf, amc)
    return motion, smplmocap.retarget(motion, model), model


def w_export_glb(c: Ctx):
    import smplmocap

    _, smpl, model = _retargeted()
    export_glb = smplmocap.export_glb
    return lambda: export_glb(smpl, model, c.out(".glb"))


def w_export_bvh(c: Ctx):
    import smplmocap

    _, smpl, model = _retargeted()
    return lambda: smplmocap.export_bvh(smpl, model, c.out(".bvh"))


def w_export_mesh(c: Ctx):
    import smplmocap

    _, smpl, model = _retargeted()
    return lambda: smplmocap.export_mesh_sequence(
        smpl, model, c.out(""), format="obj", frames="0:60"
    )


def w_fidelity(c: Ctx):
    import smplmocap

    motion, smpl, model = _retargeted("131_04")
    return lambda: smplmocap.fidelity(motion.skeleton, motion, smpl, model)


def w_fix_feet(c: Ctx):
    import smplmocap

    model = _standin()
    motions = [smplmocap.load(*c.cmu(n)) for n in ("02_01", "07_05", "09_06")]
    return lambda: [smplmocap.retarget(m, model, fix_feet=True) for m in motions]


def w_render(c: Ctx):
    import smplmocap

    _, smpl, model = _retargeted("07_05")

    def run():
        return smplmocap.render_frames(smpl, model, size=(320, 240), fps=30, frames="0:40")

    try:  # the EGL context is made here
        smplmocap.render_frames(smpl, model, size=(320, 240), fps=30, frames="0:4")
    except Exception as exc:  # no EGL: not timed, the reason printed
        raise Unavailable(f"render_frames failed ({type(exc).__name__}: {exc})") from exc
    return run


def _startup(flag: str):
    def run():
        subprocess.run([sys.executable, "-m", "smplmocap.cli", flag], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip

    return run


def w_cli_version(c: Ctx):
    return _startup("--version")


def w_cli_help(c: Ctx):
    return _startup("--help")


def w_fingers(c: Ctx):
    import smplmocap

    _needs("smplmocap.retargeting.fingers", "captured fingers")
    model = smplmocap.SMPLModel.load(c.fixtures / "smplh" / "neutral" / "model.npz")
    motion = smplmocap.load(SHARED / SAMBA_BVH)
    return lambda: smplmocap.retarget(motion, model, hands="auto")


def w_fbx_convert(c: Ctx):
    import smplmocap

    _needs("smplmocap.formats.fbx", "FBX reader")
    model = _standin()
    path = SHARED / SAMBA_FBX
    return lambda: smplmocap.retarget(smplmocap.load(path), model)


def w_dask_batch(c: Ctx):
    _needs("smplmocap.batch.cluster", "Dask cluster batch")
    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")  # fmt: skip
    c.keep = cluster  # alive until the child exits
    tree = c.fixtures / "batch"
    addr = cluster.scheduler_address
    return lambda: _cli(
        ["convert", "--batch", tree, "-o", c.out(""), "--scheduler", addr, "--no-progress"]
    )


#: name -> (function, timed runs in the child, what it times [bench script])
WORKLOADS = {
    "parse_amc": (w_parse_amc, 5, "read_amc of CMU 135_06, 3261 frames [parse_fk]"),
    "fk_amc": (w_fk_amc, 5, "forward_kinematics of 135_06 [parse_fk]"),
    "bvh_load": (w_bvh_load, 3, "smplmocap.load of the 6 shared BVH files [bvh_parse_fk]"),
    "bvh_fk": (w_bvh_fk, 5, "forward_kinematics of the 6 BVH captures [bvh_parse_fk]"),
    "forward_b1": (w_forward_b1, 5, "50 x pose_frame, SMPL-size body (the viewer's per-frame path) [smpl_forward, viewer_frame]"),
    "forward_b64": (w_forward_b64, 5, "forward, 64 frames, SMPL-size [smpl_forward]"),
    "forward_b1024": (w_forward_b1024, 3, "forward, 1024 frames, SMPL-size [smpl_forward]"),
    "forward_smplx_b64": (w_forward_smplx_b64, 5, "forward, 64 frames, SMPL-X-size .npz, expression [smpl_forward]"),
    "forward_model_b64": (w_forward_model_b64, 5, "forward, 64 frames, --model FILE [smpl_forward]"),
    "load_smplx_model": (w_load_smplx_model, 3, "SMPLModel.load of the SMPL-X-size .npz [convert_families]"),
    "convert_135_06": (w_convert_135_06, 3, "smplmocap convert 135_06 in process, body loaded once [convert]"),
    "convert_bvh": (w_convert_bvh, 3, "smplmocap convert of the samba BVH (595 frames, 65 bones) [convert]"),
    "convert_smplx": (w_convert_smplx, 3, "smplmocap convert 135_06 -m SMPL-X .npz, model loaded once [convert_families]"),
    "batch_j2": (w_batch_j2, 1, "convert --batch -j 2 over the 11 shared CMU and BVH trials [convert, cluster_batch]"),
    "export_glb": (w_export_glb, 3, "export_glb of 135_06 [export]"),
    "export_bvh": (w_export_bvh, 3, "export_bvh of 135_06 [export]"),
    "export_mesh": (w_export_mesh, 3, "export_mesh_sequence .obj, 60 frames of 135_06 [export]"),
    "fidelity": (w_fidelity, 3, "fidelity report of 131_04, 1086 frames [convert]"),
    "fix_feet": (w_fix_feet, 2, "retarget fix_feet=True of 02_01, 07_05, 09_06 [feet]"),
    "render": (w_render, 3, "render_frames, 10 frames 320x240, headless EGL [viewer_frame]"),
    "cli_version": (w_cli_version, 3, "python -m smplmocap.cli --version, fresh interpreter [cli_startup]"),
    "cli_help": (w_cli_help, 3, "python -m smplmocap.cli --help, fresh interpreter [cli_startup]"),
    "fingers": (w_fingers, 3, "retarget samba BVH onto SMPL+H, hands=auto [fingers]"),
    "fbx_convert": (w_fbx_convert, 2, "load + retarget of the samba FBX [fbx_convert]"),
    "dask_batch": (w_dask_batch, 2, "convert --batch on a 2-worker Dask LocalCluster [cluster_batch]"),
}  # fmt: skip


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its finished subprocesses (user + system)."""
    import resource

    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def child(name: str, runs: int, fixtures: Path, model: str | None) -> int:
    """Run one workload against the tree on PYTHONPATH; print one JSON line."""
    import numpy as np

    import smplmocap

    tree = os.environ.get("AB_TREE", "")
    where = str(Path(smplmocap.__file__).resolve())
    if tree and not where.startswith(str(Path(tree).resolve()) + os.sep):
        print("AB-RESULT " + json.dumps({"error": f"smplmocap imported from {where}, not {tree}"}))
        return 0
    with tempfile.TemporaryDirectory(prefix="smplmocap-ab-") as tmp:
        ctx = Ctx(Path(tmp), fixtures, model)
        fn = WORKLOADS[name][0]
        try:
            work = fn(ctx)
        except Unavailable as exc:
            print("AB-RESULT " + json.dumps({"unavailable": str(exc)}))
            return 0
        work()  # warm-up: imports, caches, Numba, the page cache
        times, cpus = [], []
        # at least ``runs``; a cheap workload runs on, up to MAX_RUNS or a second of work
        while len(times) < runs or (len(times) < MAX_RUNS and sum(times) < 1.0):
            c0, t0 = _cpu_seconds(), time.perf_counter()
            work()
            times.append(time.perf_counter() - t0)
            cpus.append(_cpu_seconds() - c0)
        print("AB-RESULT " + json.dumps({"median": statistics.median(times), "times": times,
                                          "cpu": statistics.median(cpus), "numpy": np.__version__}))  # fmt: skip
    return 0


# ---- the parent ---------------------------------------------------------------------------------


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def commit(tree: Path) -> str:
    def git(*a):
        return subprocess.run(
            ["git", "-C", str(tree), *a], check=False, capture_output=True, text=True
        ).stdout.strip()

    head = git("log", "-1", "--format=%h %s") or "(not a git tree)"
    head = head if len(head) <= 70 else head[:67] + "..."
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "smplmocap")
    return head + (" [uncommitted changes in smplmocap/]" if dirty else "")


def run_child(
    tree: Path, name: str, runs: int, fixtures: Path, model, cache: Path, cwd: Path
) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), AB_TREE=str(tree),
               PYTHONPYCACHEPREFIX=str(cache / "pyc"), NUMBA_CACHE_DIR=str(cache / "numba"))  # fmt: skip
    cmd = [
        sys.executable,
        str(HERE),
        "--child",
        name,
        "--runs",
        str(runs),
        "--fixtures",
        str(fixtures),
    ]
    if model:
        cmd += ["--model", model]
    r = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, check=False)
    for line in reversed(r.stdout.splitlines()):
        if line.startswith("AB-RESULT "):
            return json.loads(line[len("AB-RESULT ") :])
    tail = (r.stderr.strip().splitlines() or ["(no output)"])[-1]
    return {"error": f"exit {r.returncode}: {tail[:200]}"}


def fmt_s(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x * 1e3:.2f} ms" if x < 1 else f"{x:.3f} s"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, help="the baseline tree (required)")
    ap.add_argument(
        "--new", type=Path, default=HERE.parents[1], help="tree under test (default: this one)"
    )
    ap.add_argument(
        "--rounds", type=int, default=3, help="A/B rounds per workload (median over rounds)"
    )
    ap.add_argument("--only", default="", help="comma-separated workload names (see --list)")
    ap.add_argument("--model", help="an official SMPL/SMPL+H/SMPL-X file: also forward_model_b64")
    ap.add_argument("--json", type=Path, help="also write every figure to this file")
    ap.add_argument("--list", action="store_true", help="list the workloads and exit")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--runs", type=int, default=3, help=argparse.SUPPRESS)
    ap.add_argument("--fixtures", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        # the bench/ folder (sys.path[0]) holds modules named convert, export, feet ...
        sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE.parent]
        return child(args.child, args.runs, args.fixtures, args.model)
    if args.list:
        for name, (_, runs, what) in WORKLOADS.items():
            print(f"{name:<19} {what} (median of >= {runs} runs in each child)")
        return 0
    if args.base is None:
        ap.error("--base TREE is required")
    names = [n for n in args.only.split(",") if n] or [
        n for n in WORKLOADS if n != "forward_model_b64" or args.model
    ]
    unknown = [n for n in names if n not in WORKLOADS]
    if unknown:
        ap.error(f"unknown workload(s) {', '.join(unknown)}; --list shows them")
    trees = {"base": args.base.resolve(), "new": args.new.resolve()}
    for label, t in trees.items():
        if not (t / "smplmocap" / "__init__.py").is_file():
            ap.error(f"--{label} {t}: no smplmocap package there")
    if not (SHARED / CMU["135_06"][1]).is_file():
        ap.error(f"shared data not found at {SHARED} (set SMPLMOCAP_SHARED_DATA)")

    import numpy as np

    t_start = time.perf_counter()
    load0 = os.getloadavg()
    cache = Path(tempfile.gettempdir()) / f"smplmocap-ab-cache-{os.getuid()}"
    results: dict[str, dict[str, list]] = {n: {"base": [], "new": []} for n in names}
    cpu: dict[str, dict[str, list]] = {n: {"base": [], "new": []} for n in names}
    wall: dict[str, float] = dict.fromkeys(names, 0.0)  # the children's own wall time, for tuning
    notes: dict[str, dict[str, str]] = {n: {} for n in names}
    with tempfile.TemporaryDirectory(prefix="smplmocap-ab-") as tmp:
        fixtures = Path(tmp) / "fixtures"
        fixtures.mkdir()
        write_fixtures(fixtures)
        cwd = Path(tmp) / "cwd"  # outside both trees: `python -m` puts the cwd first on sys.path
        cwd.mkdir()
        for r in range(args.rounds):
            order = ("base", "new") if r % 2 == 0 else ("new", "base")
            for name in names:
                for label in order:
                    if label in notes[name]:  # unavailable or failed: not run again
                        continue
                    if r > 0 and any(k in notes[name] for k in ("base", "new")):
                        continue  # one-sided workloads are timed once
                    t0 = time.perf_counter()
                    res = run_child(
                        trees[label], name, WORKLOADS[name][1], fixtures, args.model, cache, cwd
                    )
                    wall[name] += time.perf_counter() - t0
                    if "median" in res:
                        results[name][label].append(res["median"])
                        cpu[name][label].append(res["cpu"])
                    else:
                        notes[name][label] = res.get("unavailable") or "ERROR " + res["error"]
            print(
                f"round {r + 1}/{args.rounds} done ({time.perf_counter() - t_start:.0f} s)",
                file=sys.stderr,
            )

    print(f"CPU: {cpu_name()}; {os.cpu_count()} cores; Python {platform.python_version()}; "
          f"NumPy {np.__version__}")  # fmt: skip
    print(f"base: {trees['base']} @ {commit(trees['base'])}")
    print(f"new:  {trees['new']} @ {commit(trees['new'])}")
    print(f"{args.rounds} rounds, AB/BA alternating, a fresh interpreter per tree per round; "
          f"load average {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after; "
          f"{time.perf_counter() - t_start:.0f} s in all")  # fmt: skip
    print()
    print(
        f"| {'workload':<18} | {'base':>11} | {'new':>11} | {'new/base':>8} | verdict | CPU new/base | what |"
    )
    print("|---|---:|---:|---:|---|---:|---|")
    bad = 0
    table = {}
    for name in names:
        b, n = results[name]["base"], results[name]["new"]
        mb = statistics.median(b) if b else None
        mn = statistics.median(n) if n else None
        nb, nn = notes[name].get("base", ""), notes[name].get("new", "")
        what = WORKLOADS[name][2]
        cb, cn = cpu[name]["base"], cpu[name]["new"]
        crs = (
            f"{statistics.median(cn) / statistics.median(cb):.3f}"
            if cb and cn and min(cb) > 0
            else "-"
        )
        if mb is not None and mn is not None:
            ratio = mn / mb
            verdict = "PASS" if ratio <= SLOWER else "SLOWER"
            bad += verdict != "PASS"
            rs = f"{ratio:.3f}"
        else:
            ratio, rs = None, "-"
            if mn is not None and nb.startswith("no "):
                verdict, what = "new only", f"{what}; base: {nb}"
            elif nn.startswith("ERROR") or nb.startswith("ERROR"):
                verdict, what = "ERROR", f"{what}; {nn or nb}"
                bad += 1
            elif mb is not None:
                verdict, what = "MISSING in new", f"{what}; new: {nn}"
                bad += 1
            else:
                verdict, what = "skipped", f"{what}; {nn or nb}"
        table[name] = {"base": b, "new": n, "base_median": mb, "new_median": mn, "ratio": ratio,
                       "verdict": verdict, "notes": notes[name], "cpu_base": cb, "cpu_new": cn,
                       "children_wall_s": wall[name]}  # fmt: skip
        print(
            f"| {name:<18} | {fmt_s(mb):>11} | {fmt_s(mn):>11} | {rs:>8} | {verdict} | {crs:>8} | {what} |"
        )
    if args.json:
        args.json.write_text(json.dumps({"cpu": cpu_name(), "cores": os.cpu_count(),
                                         "python": platform.python_version(), "numpy": np.__version__,
                                         "base": str(trees["base"]), "new": str(trees["new"]),
                                         "base_commit": commit(trees["base"]), "new_commit": commit(trees["new"]),
                                         "rounds": args.rounds, "workloads": table}, indent=1))  # fmt: skip
    print()
    print(
        "base, new: medians over rounds of each child's median wall time (the work alone); PASS: "
        f"new/base <= {SLOWER}; CPU new/base: the same for CPU seconds (the child and its finished "
        "subprocesses), steadier than wall time on a busy machine, though thread pools count too"
    )
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
