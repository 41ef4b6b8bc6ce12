"""FBX read (+ convert) of the samba: smplmocap (ufbx) against a plain Blender script, same run.

Usage: PYTHONPATH=. python bench/fbx_convert.py [FILE.fbx] [--runs N]
(default ../shared/data/fbx/mixamo_samba_dancing.fbx, 5 runs)

Prints the CPU, then medians of:
- smplmocap read: ``read_fbx`` (ufbx load + every bone's world transform in every frame)
- smplmocap read + convert: ``load_trial`` (read, retarget onto the stand-in SMPL body, feet)
- Blender: what a user would otherwise script, ``blender --background --python`` importing the
  FBX and reading every bone's world matrix for every frame (tests/blender_fbx.py ``time``
  job), timed inside Blender (import + frames), and the whole subprocess (with Blender's start)
and the ratios of Blender's times to smplmocap's read.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import cpu_name, median_time

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "data" / "fbx" / "mixamo_samba_dancing.fbx"
SCRIPT = ROOT / "tests" / "blender_fbx.py"


def blender_once(path: Path) -> tuple[float, float]:
    """(seconds inside Blender for import + per-frame bone matrices, whole subprocess)."""
    from smplmocap.export.fbx import blender_env, blender_program

    cmd = [blender_program(), "-b", "--factory-startup", "--python-exit-code", "1", "--python",
           str(SCRIPT), "--", json.dumps([{"op": "time", "fbx": str(path)}])]  # fmt: skip
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=blender_env(), check=True)
    whole = time.perf_counter() - t0
    inside = next(float(ln.split()[1]) for ln in r.stdout.splitlines() if ln.startswith("BLENDER_SECONDS"))
    return inside, whole


def main(argv: list[str]) -> int:
    from smplmocap.formats.fbx import read_fbx
    from smplmocap.pipeline import load_trial

    args = [a for a in argv if not a.startswith("--")]
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 5
    args = [a for a in args if a != str(runs)]
    path = Path(args[0]) if args else DEFAULT
    fbx = read_fbx(path)
    print(f"CPU: {cpu_name()}")
    print(f"file: {path.name} ({fbx.num_frames} frames, {len(fbx.names)} bones, {path.stat().st_size} bytes)")
    read = median_time(lambda: read_fbx(path), runs)
    load_trial(path)  # warm caches (the stand-in body, numba if present)
    convert = median_time(lambda: load_trial(path), runs)
    bl = [blender_once(path) for _ in range(runs)]
    inside = statistics.median(b[0] for b in bl)
    whole = statistics.median(b[1] for b in bl)
    print(f"smplmocap read (ufbx)            {read:8.3f} s")
    print(f"smplmocap read + convert (SMPL)  {convert:8.3f} s")
    print(f"Blender import + bake, inside    {inside:8.3f} s   ({inside / read:5.1f}x smplmocap read)")
    print(f"Blender subprocess, whole        {whole:8.3f} s   ({whole / read:5.1f}x smplmocap read, "
          f"{whole / convert:4.1f}x read + convert)")
    print(f"medians of {runs} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
