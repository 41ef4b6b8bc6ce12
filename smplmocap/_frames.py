"""Frame selections, ``"START:STOP[:STEP]"``: what ``--frames`` means for every exporter, the
renderer and the player. NumPy only, so that the drawing modules can parse a selection without
importing the exporters."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import ExportError

__all__ = ["frame_indices", "parse_frames"]


def parse_frames(spec: str | slice | None, *, name: str = "frames") -> slice:
    """``"START:STOP[:STEP]"`` (Python slice syntax, parts may be empty) -> ``slice``.

    ``None`` or ``""`` means every frame. A single integer ``"K"`` means frame K only.
    ``name`` starts the error messages (the CLI option, e.g. ``"--frames"``).
    """
    if spec is None or isinstance(spec, slice):
        return spec if isinstance(spec, slice) else slice(None)
    text = str(spec).strip()
    if not text:
        return slice(None)
    parts = text.split(":")
    if len(parts) > 3:
        raise ExportError(f"{name} {spec!r}: expected START:STOP[:STEP]")
    try:
        nums = [int(p) if p.strip() else None for p in parts]
    except ValueError:
        raise ExportError(f"{name} {spec!r}: expected integers in START:STOP[:STEP]") from None
    if len(nums) == 1:
        k = nums[0]
        assert k is not None
        return slice(k, k + 1 if k != -1 else None)
    if len(nums) == 3 and nums[2] is not None and nums[2] <= 0:
        raise ExportError(f"{name} {spec!r}: STEP must be positive")
    return slice(*nums)



def frame_indices(spec: str | slice | None, num_frames: int) -> NDArray[np.int64]:
    """Indices (K,) selected by ``spec`` out of ``num_frames``; raises if the selection is empty."""
    sl = parse_frames(spec)
    idx = np.arange(num_frames, dtype=np.int64)[sl]
    if idx.size == 0:
        raise ExportError(f"frames {spec!r} select no frame of the {num_frames} in the motion")
    return idx
