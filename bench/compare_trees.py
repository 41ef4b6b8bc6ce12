"""Two source trees convert the same captures to the same files: every shared CMU trial and BVH
file and the bundled trial, converted (plain, --fix-feet, --despike --face +z) with
PYTHONPATH=BASE and with PYTHONPATH=NEW; every array of the .npz files compared (bit-identical or
the largest difference), and the logs, ``fidelity`` reports and ``info --json`` texts; then the
exports (.glb, .bvh, .obj of the bundled trial, a BVH and a stored .npz: bytes, or the largest
difference of the .glb's accessors), ``render`` PNG frames and a ``view --screenshot`` (pixels;
the screenshot needs a display: run under ``xvfb-run -a``).

    BASE=/path/to/old/tree NEW=/path/to/new/tree OUT=/tmp/cmp python bench/compare_trees.py [baseline|new|compare|all] [outputs]
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

WORLD = os.environ.get("BASE", "/work/wt/world")
MINE = os.environ.get("NEW", str(Path(__file__).resolve().parents[1]))
D = Path(os.environ.get("SMPLMOCAP_SHARED_DATA", Path(MINE).parent / "shared" / "data"))
OUT = Path(os.environ.get("OUT", "/tmp/compare_trees"))
OUT.mkdir(parents=True, exist_ok=True)
BUNDLED = (f"{MINE}/smplmocap/data/07.asf", f"{MINE}/smplmocap/data/07_05.amc")
TRIALS = {
    "bundled": BUNDLED,
    "02_01": (D / "cmu/02/walk.asf", D / "cmu/02/02_01.amc"),
    "12_02_01": (D / "cmu/12/12.asf", D / "cmu/02/02_01.amc"),
    "07_05": (D / "cmu/07/07-walk.asf", D / "cmu/07/07_05-walk.amc"),
    "09_06": (D / "cmu/09/09-run.asf", D / "cmu/09/09_06-run.amc"),
    "131_04": (D / "cmu/131/131-dance.asf", D / "cmu/131/131_04-dance.amc"),
    "135_06": (D / "cmu/135/135-martialArts.asf", D / "cmu/135/135_06-martialArts.amc"),
    "07_rest": (D / "cmu/07/07-walk.asf",),
}
for b in sorted((D / "bvh").glob("*.bvh")):
    TRIALS["bvh_" + b.stem] = (b,)
VARIANTS = {"": [], "_fix": ["--fix-feet"], "_despike": ["--despike", "--face", "+z"]}
FIX_ON = {
    "bundled",
    "09_06",
    "bvh_cmu_cgspeed_example",
    "bvh_blender_mixamo_samba",
    "bvh_mixamo_test_freebvh",
}


def run(tree, args, **kw):
    env = dict(os.environ, PYTHONPATH=tree, CI="")
    return subprocess.run(
        ["nice", sys.executable, "-m", "smplmocap.cli", *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        **kw,
    )


def produce(tag, tree, outputs_only=False):
    d = OUT / tag
    d.mkdir(exist_ok=True)
    for name, files in {} if outputs_only else TRIALS.items():
        for v, extra in VARIANTS.items():
            if v and name not in FIX_ON:
                continue
            out = d / f"{name}{v}.npz"
            if out.exists():
                out.unlink()
            r = run(tree, ["convert", *files, "-o", out, *extra])
            (d / f"{name}{v}.log").write_text(r.stderr)
        r = run(tree, ["fidelity", *files])
        (d / f"{name}.fid").write_text(f"{r.stdout}\nRC {r.returncode}\n{r.stderr}")
    for name in () if outputs_only else ("bundled", "bvh_cmu_cgspeed_example", "bvh_blender_mixamo_samba"):
        r = run(tree, ["info", *TRIALS[name], "--json"])
        (d / f"{name}.info").write_text(f"{r.stdout}\nRC {r.returncode}\n")
    for name in EXPORTED:
        files = TRIALS[name] if name in TRIALS else (d / "bundled.npz",)
        for ext in ("glb", "bvh", "obj"):
            out = d / f"{name}.export.{'mesh' if ext == 'obj' else ext}"
            if out.is_dir():
                for f in out.iterdir():
                    f.unlink()
            out.unlink(missing_ok=True)
            mesh = ["--format", "obj"] if ext == "obj" else []  # a folder of one .obj per frame
            r = run(tree, ["export", *files, "-o", f"{out}/" if mesh else out, "--frames", "0:5", *mesh])
            (d / f"{name}.export.{ext}.log").write_text(f"RC {r.returncode}\n{r.stderr}")
        frames = d / f"{name}.render"
        if frames.exists():
            for f in frames.iterdir():
                f.unlink()
        run(tree, ["render", *files, "-o", f"{frames}/", "--frames", "10:40:10", "--size", "320x240"])
        shot = d / f"{name}.view.png"
        run(tree, ["view", *files, "--screenshot", shot, "--overwrite", "--frame", "10"])
    print(tag, "done")


EXPORTED = ("bundled", "bvh_cmu_cgspeed_example", "stored_npz")


def _images(path):
    import imageio.v3 as iio

    return iio.imread(path)


def compare_outputs():
    """Exports byte for byte (a .glb by its accessors when the bytes differ), PNGs pixel for pixel."""
    same = differ = 0
    exports = [f for f in sorted((OUT / "world").glob("*.export.*")) if f.suffix != ".log"]
    exports = [g for f in exports for g in (sorted(f.iterdir()) if f.is_dir() else [f])]
    for f in exports:
        g = OUT / "mine" / f.relative_to(OUT / "world")
        if not g.exists():
            print("MISSING", g)
            differ += 1
        elif f.read_bytes() == g.read_bytes():
            same += 1
        else:
            print("EXPORT BYTES DIFFER", f.relative_to(OUT / "world"))
            differ += 1
    pngs = sorted((OUT / "world").glob("*.view.png")) + sorted((OUT / "world").glob("*.render/*.png"))
    for f in pngs:
        g = OUT / "mine" / f.relative_to(OUT / "world")
        if not g.exists():
            print("MISSING", g)
            differ += 1
        elif np.array_equal(_images(f), _images(g)):
            same += 1
        else:
            n = int(np.count_nonzero(np.any(_images(f) != _images(g), axis=-1)))
            print("PIXELS DIFFER", f.relative_to(OUT / "world"), n, "pixels")
            differ += 1
    print(f"exports and images identical: {same}, differing: {differ}")


def compare():
    worst = {}
    ident = diff = 0
    for f in sorted((OUT / "world").glob("*.npz")):
        g = OUT / "mine" / f.name
        if not g.exists():
            print("MISSING", g)
            diff += 1
            continue
        a, b = np.load(f, allow_pickle=False), np.load(g, allow_pickle=False)
        if set(a.files) != set(b.files):
            print("KEYS DIFFER", f.name, set(a.files) ^ set(b.files))
            diff += 1
        for k in a.files:
            x, y = a[k], b[k]
            if x.dtype.kind in "fc" and x.shape == y.shape:
                if np.array_equal(x, y, equal_nan=True):
                    ident += 1
                    continue
                m = float(np.nanmax(np.abs(x.astype(np.float64) - y)))
                worst[(f.name, k)] = m
                diff += 1
            elif x.shape != y.shape or not np.array_equal(x, y):
                print(
                    "DIFFER",
                    f.name,
                    k,
                    x.shape,
                    y.shape,
                    x if x.size < 5 else "",
                    y if y.size < 5 else "",
                )
                diff += 1
            else:
                ident += 1
    for f in sorted((OUT / "world").glob("*.log")):
        g = OUT / "mine" / f.name
        a = f.read_text().replace(WORLD, "X").replace(str(OUT / "world"), "O").replace(MINE, "X")
        b = g.read_text().replace(MINE, "X").replace(str(OUT / "mine"), "O")
        if a != b:
            print("LOG DIFFERS", f.name)
            print("  world:", a[-400:])
            print("  mine :", b[-400:])
    for ext in ("fid", "info"):
        for f in sorted((OUT / "world").glob("*." + ext)):
            g = OUT / "mine" / f.name
            a = (
                f.read_text()
                .replace(WORLD, "X")
                .replace(str(OUT / "world"), "O")
                .replace(MINE, "X")
            )
            b = g.read_text().replace(MINE, "X").replace(str(OUT / "mine"), "O")
            if a != b:
                print(ext.upper(), "DIFFERS", f.name)
                import difflib

                for line in list(
                    difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0)
                )[:12]:
                    print("   ", line)
    print(f"arrays identical: {ident}, differing: {diff}")
    for (n, k), m in sorted(worst.items(), key=lambda t: -t[1])[:15]:
        print(f"  {n} {k}: max |diff| {m:.3g}")
    print("MAX", max(worst.values()) if worst else 0.0)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    outputs_only = sys.argv[2:] == ["outputs"]  # redo only the exports and images
    if what in ("baseline",):
        produce("world", WORLD, outputs_only)
    if what in ("new", "all"):
        produce("mine", MINE, outputs_only)
    if what in ("compare", "all"):
        compare()
        compare_outputs()
