"""Resource limits on what the readers accept and the commands produce.

Each limit is far above any real capture and far below what would exhaust a machine, so that a
small hostile or broken file fails with a one-line error instead of taking all the memory or
time. The README's "Resource limits" section lists these with the readers' own limits
(:data:`smplmocap.asf_amc.MAX_FILE_BYTES`, :data:`smplmocap.asf_amc.MAX_ABS_VALUE`,
:data:`smplmocap.body.model_files.MAX_VERTICES`, :data:`smplmocap.body.model_files.MAX_MODEL_FILE_BYTES`).
"""

from __future__ import annotations

__all__ = [
    "CMU_FPS",
    "MAX_BONES",
    "MAX_FBX_FILE_BYTES",
    "MAX_FBX_SAMPLES",
    "MAX_FPS",
    "MAX_FRAMES",
    "MAX_MOTION_FILE_BYTES",
    "SCALE_RANGE",
    "WARN_OUTPUT_BYTES",
    "check_scale",
]

#: CMU's capture rate, frames per second. An AMC file stores no rate, so a motion read from one
#: has this rate unless the caller gives another. Here, in a module of constants, so that the
#: command line's option definitions can name it without importing the reader (NumPy, SciPy);
#: :mod:`smplmocap.asf_amc` re-exports it.
CMU_FPS = 120.0

#: the most frames a motion may have, read or produced by resampling: 2.3 hours at 120 Hz
#: (the longest CMU trial has about 20,000 frames). Per frame the pipeline keeps every bone's
#: rotation matrix and position, so this bounds memory at a few GB for a CMU skeleton.
MAX_FRAMES = 1_000_000

#: the highest frame rate (capture or output) accepted, frames per second: above any motion
#: capture system; a higher output rate only multiplies frames.
MAX_FPS = 10_000.0

#: the largest motion ``.npz`` whose arrays are read (uncompressed; a MAX_FRAMES SMPL-X motion
#: holds about 700 MB)
MAX_MOTION_FILE_BYTES = 1 << 30

#: the largest FBX file read (ufbx holds it in memory and builds its scene from it; real
#: captures with a skinned mesh are tens of MB)
MAX_FBX_FILE_BYTES = 512 << 20

#: the most bones a capture's skeleton may have (a full-body rig with fingers and face has a
#: few hundred)
MAX_BONES = 2000

#: the most bone transforms (frames x bones with their ancestors) evaluated from one FBX take:
#: 20 minutes at 120 Hz of a 65-bone Mixamo rig. Bounds the reading time (ufbx evaluates each)
#: and the memory (about 200 bytes each), whatever time span a small file claims.
MAX_FBX_SAMPLES = 10_000_000

#: exports expected to be larger than this get a warning before they are written
WARN_OUTPUT_BYTES = 256 << 20

#: metres per ASF length unit accepted (``--scale``, or CMU's 0.0254 / ``units length``): from
#: micrometres to kilometres. Outside it a body is either a point or so large that the
#: kinematics overflow.
SCALE_RANGE = (1e-6, 1e3)


def check_scale(scale: float) -> float:
    """``scale`` if it lies in :data:`SCALE_RANGE`, else ValueError saying so."""
    lo, hi = SCALE_RANGE
    if not lo <= scale <= hi:
        raise ValueError(
            f"{scale:g} metres per length unit is outside the {lo:g} to {hi:g} accepted"
        )
    return scale
