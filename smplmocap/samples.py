"""Files bundled with the package, so that everything runs with no download.

- ``07.asf`` / ``07_05.amc``: CMU subject 07, trial 05 (walk), 517 frames at 120 Hz, from the
  CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), created with funding from
  NSF EIA-0196217. Free for research and products; the data itself may not be resold.
- ``standin_body.npz``: smplmocap's own stand-in humanoid body in the SMPL layout (not SMPL).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

CMU_CREDIT = (
    "Motion data: CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), "
    "created with funding from NSF EIA-0196217."
)


def data_dir() -> Path:
    """The package's data folder."""
    return Path(str(resources.files("smplmocap") / "data"))


def sample_asf() -> Path:
    """Bundled CMU subject 07 skeleton."""
    return data_dir() / "07.asf"


def sample_amc() -> Path:
    """Bundled CMU trial 07_05 (walk, 517 frames at 120 Hz)."""
    return data_dir() / "07_05.amc"


def standin_body_path() -> Path:
    """The bundled stand-in body model (SMPL layout, not SMPL)."""
    return data_dir() / "standin_body.npz"
