"""SMPLMotion: retargeted SMPL parameters for a whole trial, and the AMASS-style ``.npz`` layout.

(Owned by the imitator work, issue 4. Fields are the contract other modules rely on.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, repr=False)
class SMPLMotion:
    """SMPL parameters for F frames.

    pose : (F, 24, 3) float32, radians, parent-relative axis-angle in SMPL joint order
        (joint 0 is the global root orientation), continuous over frames.
    trans : (F, 3) float32, metres, added to every vertex after skinning (SMPL/smplx ``transl``).
    betas : (B,) float32 shape coefficients (B = model.num_betas).
    fps : frames per second of the capture (CMU: 120).
    gender : "neutral", "male", "female" (from the model used).
    up : "y" (SMPL/CMU convention, what the library works in) or "z" (AMASS).
    source_asf, source_amc : file names the motion came from, if any.
    model_name : what body model produced the betas (path, or "standin").
    """

    pose: NDArray[np.float32]
    trans: NDArray[np.float32]
    betas: NDArray[np.float32]
    fps: float = 120.0
    gender: str = "neutral"
    up: str = "y"
    source_asf: str | None = None
    source_amc: str | None = None
    model_name: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.pose.shape[0])

    @property
    def duration(self) -> float:
        """Seconds covered: num_frames / fps."""
        return self.num_frames / float(self.fps)

    def __repr__(self) -> str:
        src = self.source_amc or "?"
        return (
            f"SMPLMotion({self.num_frames} frames @ {self.fps:g} Hz, {self.duration:.2f} s, "
            f"betas={self.betas.shape[0]}, gender={self.gender}, up={self.up}, source={src})"
        )
