"""Random damage to real files: the reader either succeeds or raises AcclaimParseError with a
line number inside the file, never another exception (and the fast path never disagrees with
the line-by-line reader)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import trial_paths

from smplmocap import asf_amc
from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.errors import AcclaimParseError

DAMAGE = [
    "delete",
    "duplicate",
    "swap",
    "truncate",
    "garble",
    "insert_junk",
    "drop_token",
    "add_token",
]


def _damage(lines: list[str], rng: np.random.Generator) -> list[str]:
    lines = list(lines)
    kind = DAMAGE[rng.integers(len(DAMAGE))]
    i = int(rng.integers(len(lines)))
    if kind == "delete":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "swap" and i + 1 < len(lines):
        lines[i], lines[i + 1] = lines[i + 1], lines[i]
    elif kind == "truncate":
        lines = lines[:i] + [lines[i][: int(rng.integers(len(lines[i]) + 1))]]
    elif kind == "garble" and lines[i]:
        j = int(rng.integers(len(lines[i])))
        junk = "x.-e#:( \t9\xe9"
        ch = junk[int(rng.integers(len(junk)))]
        lines[i] = lines[i][:j] + ch + lines[i][j + 1 :]
    elif kind == "insert_junk":
        lines.insert(
            i, ["junk", "12abc", ":", "", "  ", "begin", "end", "nan nan"][int(rng.integers(8))]
        )
    elif kind == "drop_token":
        toks = lines[i].split()
        if toks:
            del toks[int(rng.integers(len(toks)))]
            lines[i] = " ".join(toks)
    elif kind == "add_token":
        lines[i] += " 1.5"
    return lines


def _check(fn, text: str, n_lines: int):
    try:
        return fn(text)
    except AcclaimParseError as err:
        assert err.line is not None and 1 <= err.line <= n_lines + 1, (err.line, n_lines)
        return None


@pytest.mark.parametrize("seed", range(4))
def test_damaged_amc(seed):
    asf, amc, _ = trial_paths("07_05")
    skel = read_asf(asf)
    lines = amc.read_text().splitlines()
    rng = np.random.default_rng(seed)
    for _ in range(40):
        bad = _damage(lines, rng)
        text = "\n".join(bad) + "\n"
        motion = _check(lambda t: read_amc(t, skel), text, len(bad))
        if motion is not None:  # accepted: the line-by-line reader must agree exactly
            f, c = asf_amc._amc_slow(text, skel, None, allow_truncated=False)
            np.testing.assert_array_equal(f, motion.frame_numbers)
            np.testing.assert_array_equal(c, motion.channels)


@pytest.mark.parametrize("seed", range(4))
def test_damaged_asf(seed):
    asf, _, _ = trial_paths("07_05")
    lines = asf.read_text().splitlines()
    rng = np.random.default_rng(100 + seed)
    for _ in range(40):
        bad = _damage(lines, rng)
        skel = _check(read_asf, "\n".join(bad) + "\n", len(bad))
        if skel is not None:
            assert skel.bones[0].name == "root"
            assert all(skel.parents[i] < i for i in range(1, len(skel.bones)))
