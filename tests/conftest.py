"""Shared test fixtures: where the real capture files live.

The real CMU files are in ``../shared/data`` relative to the project root (override with
``SMPLMOCAP_SHARED_DATA``). Tests that need them skip only when that folder is missing: that data adds breadth, and core
behaviour is tested on the trial bundled with the package.

A test that needs an optional tool (a library such as torch, or a program such as Xvfb or
Blender) asks for it through :func:`require_module` / :func:`require_program` /
:func:`missing_tool`. Locally a missing tool skips the test; under ``CI=true`` it fails, because
``.ci/run`` installs every tool the suite needs and a skip there would hide a regression.
"""

from __future__ import annotations

import importlib
import os
import shutil
import subprocess
from pathlib import Path
from types import ModuleType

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


#: the shared trial the package bundles byte for byte (smplmocap/data/07.asf, 07_05.amc)
BUNDLED_TRIAL = "07_05"


def trial_paths(name: str) -> tuple[Path, Path, int]:
    """(asf path, amc path, frames) of a shared trial; skips the test if the data is missing.

    The bundled trial never skips: without the shared data it comes from the package.
    """
    if name == BUNDLED_TRIAL and not SHARED_DATA.is_dir():
        from smplmocap.samples import sample_amc, sample_asf

        return sample_asf(), sample_amc(), TRIALS[name][2]
    if not SHARED_DATA.is_dir():
        pytest.skip(f"shared capture data not found at {SHARED_DATA}")
    asf, amc, n = TRIALS[name]
    return SHARED_DATA / asf, SHARED_DATA / amc, n


IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


def missing_tool(why: str) -> None:
    """Skip (locally) or fail (under ``CI=true``) a test whose tool is not here."""
    if IN_CI:
        pytest.fail(f"CI=true and a tool the test needs is missing: {why}", pytrace=False)
    pytest.skip(why, allow_module_level=True)


def require_module(name: str, hint: str = "") -> ModuleType:
    """``pytest.importorskip`` that fails under ``CI=true``."""
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        missing_tool(f"python module {name!r} not importable ({exc}){'; ' + hint if hint else ''}")
        raise  # unreachable: missing_tool raises


def require_program(name: str, hint: str = "") -> str:
    """Path of a program on PATH; skips (locally) or fails (CI) when it is not there."""
    path = shutil.which(name)
    if path is None:
        missing_tool(f"program {name!r} not on PATH{'; ' + hint if hint else ''}")
    return str(path)


@pytest.fixture(scope="module")
def xvfb():
    """A virtual X display for this module's tests (DISPLAY and SDL_VIDEODRIVER set meanwhile)."""
    exe = require_program("Xvfb", "apt install xvfb; the window tests need it")
    # -displayfd: the server picks a free display number itself and writes it to the pipe, so
    # that test runs started at the same time never share (and then lose) one server
    read_fd, write_fd = os.pipe()
    # -noreset: by default the server resets when its last client disconnects, and a window
    # opened during that reset fails with "x11 not available" (each test opens its own window)
    proc = subprocess.Popen([exe, "-displayfd", str(write_fd), "-screen", "0", "1280x1024x24",
                             "-nolisten", "tcp", "-noreset"], pass_fds=(write_fd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write_fd)
    with os.fdopen(read_fd) as f:
        number = f.readline().strip()  # empty when the server exits without starting
    if not number.isdigit():
        proc.kill()
        pytest.fail("Xvfb did not start")
    n = int(number)
    old = {k: os.environ.get(k) for k in ("DISPLAY", "SDL_VIDEODRIVER")}
    os.environ["DISPLAY"] = f":{n}"
    os.environ["SDL_VIDEODRIVER"] = "x11"
    yield f":{n}"
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    proc.terminate()
    proc.wait(timeout=10)
