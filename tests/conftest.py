"""Shared test fixtures: where the real capture files live.

The real CMU files are in ``../shared/data`` relative to the project root (override with
``SMPLMOCAP_SHARED_DATA``). Tests that need them skip only when that folder is missing.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SMPLMOCAP_SHARED_DATA", ROOT.parent / "shared" / "data"))

#: (asf, amc, expected frame count) for every real trial in shared/data
TRIALS = {
    "02_01": ("cmu/02/walk.asf", "cmu/02/02_01.amc", 343),
    "07_05": ("cmu/07/07-walk.asf", "cmu/07/07_05-walk.amc", 517),
    "09_06": ("cmu/09/09-run.asf", "cmu/09/09_06-run.amc", 141),
    "131_04": ("cmu/131/131-dance.asf", "cmu/131/131_04-dance.amc", 1086),
    "135_06": ("cmu/135/135-martialArts.asf", "cmu/135/135_06-martialArts.amc", 3261),
}


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared capture data not found at {SHARED_DATA}")
    return SHARED_DATA


def trial_paths(name: str) -> tuple[Path, Path, int]:
    """(asf path, amc path, frames) of a shared trial; skips the test if the data is missing."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared capture data not found at {SHARED_DATA}")
    asf, amc, n = TRIALS[name]
    return SHARED_DATA / asf, SHARED_DATA / amc, n
