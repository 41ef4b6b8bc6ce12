"""Fuzzing every reader with mutated real files (issue 15), using hypothesis.

The seeds are the bundled trial, the real files in ``../shared/data`` (when present) and the
chumpy-made model pickles in ``tests/data``. Mutations: byte flips, truncation, token swaps,
numbers replaced by NaN / inf / huge / underflowing / non-ASCII or underscored digits, line
duplication and deletion; for ``.npz`` files the members are mutated and the archive rebuilt (so
the zip's checksums do not hide the damage). The property: each reader returns a valid object
holding finite numbers, or raises a typed :class:`~smplmocap.errors.SmplmocapError`; the command
line answers with one line and no traceback.

Runs are bounded and derandomized by default (profile ``ci``: 300 examples per reader, well
under a minute in all). A long run::

    HYPOTHESIS_PROFILE=long python -m pytest tests/test_fuzz.py

(profile ``long``: 20,000 examples per reader, random seeds; ``HYPOTHESIS_SEED=N`` repeats one).
"""

from __future__ import annotations

import functools
import io
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, SHARED_DATA, require_module
from npz_support import HEADER_START, motion_arrays, npy_bytes, npz_bytes, patch_header

hypothesis = require_module("hypothesis", "pip install -e '.[test]'")
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smplmocap.asf_amc import read_amc, read_asf
from smplmocap.errors import SmplmocapError
from smplmocap.samples import sample_amc, sample_asf

_COMMON = {
    "deadline": None,
    # the CLI tests read capsys before each example; the readers are slow for hypothesis's taste
    "suppress_health_check": [
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.function_scoped_fixture,
    ],
}
settings.register_profile("ci", max_examples=300, derandomize=True, **_COMMON)
settings.register_profile("long", max_examples=20_000, **_COMMON)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def _scaled(n: int) -> settings:
    """``n`` examples in the ``ci`` profile, proportionally more in a longer one."""
    return settings(max_examples=max(1, n * settings.default.max_examples // 300))


# --------------------------------------------------------------------------------------------
# seeds
# --------------------------------------------------------------------------------------------


def _amc_head(data: bytes, frames: int) -> bytes:
    """The header and the first ``frames`` frames of an AMC (keeps each example fast)."""
    lines = data.splitlines(keepends=True)
    out, seen = [], 0
    for ln in lines:
        if ln.strip().isdigit():
            seen += 1
            if seen > frames:
                break
        out.append(ln)
    return b"".join(out)


@functools.lru_cache(maxsize=1)
def asf_seeds() -> tuple[bytes, ...]:
    paths = [sample_asf(), *sorted(SHARED_DATA.glob("cmu/*/*.asf"))]
    return tuple(p.read_bytes() for p in paths)


@functools.lru_cache(maxsize=1)
def amc_seeds() -> tuple[tuple[bytes, bytes], ...]:
    """(asf bytes, first frames of an AMC of that skeleton)."""
    pairs = [(sample_asf(), sample_amc())]
    for amc in sorted(SHARED_DATA.glob("cmu/*/*.amc")):
        asfs = sorted(amc.parent.glob("*.asf"))
        if len(asfs) == 1:
            pairs.append((asfs[0], amc))
    return tuple((a.read_bytes(), _amc_head(m.read_bytes(), 6)) for a, m in pairs)


@functools.lru_cache(maxsize=1)
def bvh_seeds() -> tuple[bytes, ...]:
    from smplmocap.body.smpl_motion import SMPLMotion
    from smplmocap.export import export_bvh

    rng = np.random.default_rng(0)
    motion = SMPLMotion(
        pose=rng.normal(size=(5, 24, 3)) * 0.2, trans=rng.normal(size=(5, 3)), betas=np.zeros(10)
    )
    own = Path(os.environ.get("PYTEST_TMPDIR", "/tmp")) / f"fuzz_seed_{os.getpid()}.bvh"
    export_bvh(motion, None, own, overwrite=True)
    seeds = [own.read_bytes()]
    own.unlink()
    for p in sorted(SHARED_DATA.glob("bvh/*.bvh")):
        text = p.read_bytes()
        head, sep, rest = text.partition(b"MOTION")
        lines = rest.splitlines(keepends=True)
        seeds.append(head + sep + b"".join(lines[:10]))  # the hierarchy and a few frames
    return tuple(seeds)


PICKLES = sorted((ROOT / "tests" / "data" / "official_pickles").glob("*.pkl"))


@functools.lru_cache(maxsize=1)
def pickle_seeds() -> tuple[bytes, ...]:
    return tuple(p.read_bytes() for p in PICKLES)


@functools.lru_cache(maxsize=1)
def model_npz_seeds() -> tuple[dict[str, np.ndarray], ...]:
    """The arrays of the official (small, chumpy-made) pickles, as a model .npz holds them."""
    from smplmocap.body.model_files import read_model_dict

    out = []
    for p in PICKLES[:3]:
        d = read_model_dict(p)
        arrays = {}
        for k, v in d.items():
            if hasattr(v, "toarray"):
                v = v.toarray()
            a = np.asarray(v)
            if a.dtype.kind in "biufSU":
                arrays[k] = a
        out.append(arrays)
    return tuple(out)


def motion_npz_seed() -> dict[str, np.ndarray]:
    return {**motion_arrays(), "source_amc": np.array("07_05.amc")}


# --------------------------------------------------------------------------------------------
# mutations
# --------------------------------------------------------------------------------------------

#: what a number is replaced by
HOSTILE_NUMBERS = [
    "nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e400", "1e-400", "1e999999",
    "99999999999999999999", "9" * 400, "-0", "1_000", "\u0661\u0662\u0663", "\u0663.\u0665", "\uff11",
    "0x10", "1e", "--1", "", "1.5.5", "\u00a01", "4294967296", "-2147483649",
]  # fmt: skip
HOSTILE_BYTES = [
    b"\x00",
    b"\xff",
    b"\xef\xbb\xbf",
    b"\r",
    b"\n",
    b"#",
    b":",
    b"{",
    b"}",
    b"-",
    b".",
    b"9",
]


def _numeric_spans(text: bytes) -> list[tuple[int, int]]:
    import re

    return [m.span() for m in re.finditer(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", text)]


@st.composite
def mutated_text(draw, seed: bytes) -> bytes:
    """``seed`` with 1-4 random mutations."""
    data = seed
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(
            st.sampled_from(
                ["flip", "truncate", "swap", "number", "dup_line", "del_line", "insert"]
            )
        )
        n = len(data)
        if n == 0:
            break
        if kind == "flip":
            i = draw(st.integers(0, n - 1))
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1 :]
        elif kind == "truncate":
            data = data[: draw(st.integers(0, n))]
        elif kind == "insert":
            i = draw(st.integers(0, n))
            data = data[:i] + draw(st.sampled_from(HOSTILE_BYTES)) + data[i:]
        elif kind == "number":
            spans = _numeric_spans(data)
            if spans:
                a, b = spans[draw(st.integers(0, len(spans) - 1))]
                data = data[:a] + draw(st.sampled_from(HOSTILE_NUMBERS)).encode("utf-8") + data[b:]
        else:
            lines = data.splitlines(keepends=True)
            i = draw(st.integers(0, len(lines) - 1))
            if kind == "dup_line":
                lines.insert(i, lines[i])
            elif kind == "del_line":
                del lines[i]
            else:  # swap two tokens of the line (or two lines when it has one token)
                toks = lines[i].split()
                if len(toks) >= 2:
                    a, b = draw(st.integers(0, len(toks) - 1)), draw(st.integers(0, len(toks) - 1))
                    toks[a], toks[b] = toks[b], toks[a]
                    lines[i] = b" ".join(toks) + b"\n"
                elif i + 1 < len(lines):
                    lines[i], lines[i + 1] = lines[i + 1], lines[i]
            data = b"".join(lines)
    return data


@st.composite
def mutated_binary(draw, seed: bytes) -> bytes:
    data = seed
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "flip", "truncate", "dup", "zero"]))
        n = len(data)
        if n == 0:
            break
        i = draw(st.integers(0, n - 1))
        if kind == "flip":
            data = data[:i] + bytes([draw(st.integers(0, 255))]) + data[i + 1 :]
        elif kind == "truncate":
            data = data[:i]
        elif kind == "dup":
            k = draw(st.integers(1, 64))
            data = data[: i + k] + data[i : i + k] + data[i + k :]
        else:
            k = draw(st.integers(1, 16))
            data = data[:i] + b"\0" * k + data[i + k :]
    return data


HOSTILE_VALUES = [np.nan, np.inf, -np.inf, 1e308, -1e38, 3.5e38, 0.0, -1.0, 1e-45]


@st.composite
def mutated_arrays(draw, seed: dict[str, np.ndarray]) -> bytes:
    """An .npz of ``seed``'s arrays, some mutated (values, shapes, dtypes, missing or forged
    headers), written with valid zip checksums."""
    arrays = dict(seed)
    members: dict[str, bytes] = {}
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.sampled_from(sorted(arrays)))
        a = arrays[key]
        kind = draw(st.sampled_from(["value", "shape", "dtype", "drop", "text", "empty", "header"]))
        if kind == "value" and a.size and a.dtype.kind in "fiub":
            a = a.astype(np.float64).copy()
            a.reshape(-1)[draw(st.integers(0, a.size - 1))] = draw(st.sampled_from(HOSTILE_VALUES))
        elif kind == "shape":
            a = a.reshape(-1)[: draw(st.integers(0, a.size))] if a.size else np.zeros((2, 3, 4))
        elif kind == "dtype" and a.dtype.kind in "biuf":
            to = draw(st.sampled_from([np.int8, np.float16, np.complex64, np.bool_, "U3", "S2"]))
            with np.errstate(all="ignore"):
                a = a.astype(to)
        elif kind == "drop":
            arrays.pop(key)
            continue
        elif kind == "text":
            a = np.array(draw(st.sampled_from(["fast", "", "nan", "120", "\u0661"])))
        elif kind == "empty":
            a = np.zeros((0,) + a.shape[1:], a.dtype)
        arrays[key] = a
        if kind == "header":
            raw = npy_bytes(a)
            spans = _numeric_spans(raw[HEADER_START:128])
            if spans:
                s0, s1 = spans[draw(st.integers(0, len(spans) - 1))]
                big = draw(st.sampled_from([b"99999999999", b"0", b"100000000000000000000"]))
                raw = patch_header(raw, s0, s1, big)
            members[key] = raw
    return npz_bytes({k + ".npy": members[k] if k in members else npy_bytes(v)
                      for k, v in arrays.items()})  # fmt: skip


# --------------------------------------------------------------------------------------------
# properties
# --------------------------------------------------------------------------------------------


def _finite(*arrays) -> bool:
    return all(np.isfinite(np.asarray(a, dtype=np.float64)).all() for a in arrays)


def check_skeleton(skel) -> None:
    B = len(skel.bones)
    assert skel.parents.shape == (B,) and skel.parents[0] == -1
    assert (skel.parents[1:] >= 0).all() and (skel.parents[1:] < np.arange(1, B)).all()
    assert math_finite(skel.scale) and skel.scale > 0
    assert _finite(skel.root_position, skel.root_orientation)
    for b in skel.bones:
        assert _finite(b.direction, b.axis, [b.length]) and b.length >= 0
        assert not any(np.isnan(lo) or np.isnan(hi) for lo, hi in b.limits)
    assert _finite(skel.to_rig().offsets)


def math_finite(x: float) -> bool:
    return bool(np.isfinite(x))


def check_motion(motion) -> None:
    assert motion.channels.shape == (motion.num_frames, motion.skeleton.num_channels)
    assert motion.num_frames >= 1 and _finite(motion.channels)
    assert (np.diff(motion.frame_numbers) > 0).all()


def expect_typed(fn, *args, **kwargs):
    """``fn(*args)``, or None when it raised a SmplmocapError (anything else fails the test)."""
    try:
        return fn(*args, **kwargs)
    except SmplmocapError as exc:
        assert str(exc) and "\n" not in str(exc).strip(), repr(exc)
        return None


# --------------------------------------------------------------------------------------------
# the readers
# --------------------------------------------------------------------------------------------


@settings(parent=settings.default)
@given(data=st.data())
def test_fuzz_asf(data):
    seed = data.draw(st.sampled_from(asf_seeds()))
    text = data.draw(mutated_text(seed))
    skel = expect_typed(read_asf, text)
    if skel is not None:
        check_skeleton(skel)


@functools.lru_cache(maxsize=8)
def _skeleton(asf: bytes):
    return read_asf(asf)


@settings(parent=settings.default)
@given(data=st.data())
def test_fuzz_amc(data):
    asf, amc = data.draw(st.sampled_from(amc_seeds()))
    text = data.draw(mutated_text(amc))
    motion = expect_typed(read_amc, text, _skeleton(asf))
    if motion is not None:
        check_motion(motion)


def _bvh_readers():
    from smplmocap.export import read_bvh

    readers = [read_bvh]
    try:  # the BVH input reader, where it exists
        from smplmocap.formats import bvh as bvh_module

        readers += [bvh_module.read_bvh] if hasattr(bvh_module, "read_bvh") else []
    except ImportError:
        pass
    return readers


@settings(parent=settings.default)
@given(data=st.data())
def test_fuzz_bvh(data):
    seed = data.draw(st.sampled_from(bvh_seeds()))
    raw = data.draw(mutated_text(seed))
    text = raw.decode("utf-8", "replace")
    for reader in _bvh_readers():
        if not text.lstrip().upper().startswith("HIERARCHY"):
            continue  # this reader takes such text for a path
        bvh = expect_typed(reader, text)
        if bvh is not None:
            assert _finite(bvh.offsets, bvh.values), reader
            assert bvh.values.shape[1] == sum(len(c) for c in bvh.channels)
            assert np.isfinite(bvh.frame_time) and bvh.frame_time > 0


def _check_model(model) -> None:
    assert model.num_vertices >= 1
    assert _finite(model.v_template, model.weights, model.shapedirs)
    assert len(model.parents) == model.weights.shape[1]


@pytest.mark.parametrize("suffix", [".pkl", ".npz"])
@settings(parent=settings.default)
@given(data=st.data())
def test_fuzz_model(data, tmp_path_factory, suffix):
    from smplmocap.smpl_model import SMPLModel

    if suffix == ".pkl":
        raw = data.draw(mutated_binary(data.draw(st.sampled_from(pickle_seeds()))))
    else:
        raw = data.draw(mutated_arrays(data.draw(st.sampled_from(model_npz_seeds()))))
    p = tmp_path_factory.mktemp("model") / f"model{suffix}"
    p.write_bytes(raw)
    model = expect_typed(SMPLModel.load, p)
    if model is not None:
        _check_model(model)


@settings(parent=settings.default)
@given(data=st.data())
def test_fuzz_motion_npz(data, tmp_path_factory):
    from smplmocap.body.smpl_motion import load_npz

    kind = data.draw(st.sampled_from(["arrays", "bytes", "compressed"]))
    if kind == "arrays":
        raw = data.draw(mutated_arrays(motion_npz_seed()))
    else:  # AMASS ships its files compressed: damage reaches the header through zlib
        buf = io.BytesIO()
        (np.savez if kind == "bytes" else np.savez_compressed)(buf, **motion_npz_seed())
        raw = data.draw(mutated_binary(buf.getvalue()))
    p = tmp_path_factory.mktemp("motion") / "motion.npz"
    p.write_bytes(raw)
    motion = expect_typed(load_npz, p)
    if motion is not None:
        assert motion.num_frames >= 1
        assert _finite(motion.pose, motion.trans, motion.betas, [motion.fps]) and motion.fps > 0
        assert motion.rest_pelvis is None or _finite(motion.rest_pelvis)


# --------------------------------------------------------------------------------------------
# the command line
# --------------------------------------------------------------------------------------------


def _cli(argv: list[str], capsys) -> None:
    from smplmocap.cli import main

    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert rc in (0, 1), err
    if rc == 1:
        lines = [ln for ln in err.splitlines() if ln.strip() and "WARNING" not in ln]
        assert len(lines) == 1 and lines[0].startswith(f"smplmocap {argv[0]}: error: "), err


@_scaled(40)
@given(data=st.data())
def test_fuzz_cli_info(data, tmp_path_factory, capsys):
    asf, amc = data.draw(st.sampled_from(amc_seeds()))
    which = data.draw(st.sampled_from(["asf", "amc"]))
    d = tmp_path_factory.mktemp("cli")
    (d / "s.asf").write_bytes(data.draw(mutated_text(asf)) if which == "asf" else asf)
    (d / "m.amc").write_bytes(data.draw(mutated_text(amc)) if which == "amc" else amc)
    _cli(["info", str(d / "s.asf"), str(d / "m.amc"), "--json"], capsys)


@_scaled(20)
@given(data=st.data())
def test_fuzz_cli_export_motion_npz(data, tmp_path_factory, capsys):
    d = tmp_path_factory.mktemp("cli")
    (d / "m.npz").write_bytes(data.draw(mutated_arrays(motion_npz_seed())))
    _cli(["export", str(d / "m.npz"), "-o", str(d / "o.bvh")], capsys)
    assert not [p for p in d.iterdir() if ".part" in p.name]


@_scaled(20)
@given(data=st.data())
def test_fuzz_cli_convert(data, tmp_path_factory, capsys):
    asf, amc = data.draw(st.sampled_from(amc_seeds()[:1]))
    d = tmp_path_factory.mktemp("cli")
    (d / "s.asf").write_bytes(asf)
    (d / "m.amc").write_bytes(data.draw(mutated_text(amc)))
    _cli(["convert", str(d / "s.asf"), str(d / "m.amc"), "-o", str(d / "o.npz")], capsys)


def test_mutations_change_the_seed():
    """The harness can fail: its mutations do produce input the readers refuse."""
    from hypothesis import find

    bad = find(mutated_text(asf_seeds()[0]), lambda t: expect_typed(read_asf, t) is None)
    assert bad != asf_seeds()[0]


REGRESSIONS = ROOT / "tests" / "data" / "fuzz_regressions"


@pytest.mark.parametrize("path", sorted(REGRESSIONS.iterdir()), ids=lambda p: p.name)
def test_inputs_the_long_fuzz_run_found(path, tmp_path, capsys):
    """Inputs a fuzz run found (kept as files): each now gives a typed error or a valid object.

    Model files are read as body models; ``motion_*.npz`` as motions, and through ``info`` and
    ``export`` on the command line.

    ``dtype_setstate_systemerror.pkl``: a flipped byte in a NumPy dtype's pickled state made
    ``dtype.__setstate__`` raise SystemError, which escaped the model reader.
    ``motion_header_tokenize_error.npz``: ``np.savez`` output with one byte flipped, the poses
    header reading ``'fortran_order'# False``: NumPy's header parser (its Python 2 clean-up
    through tokenize) raised tokenize.TokenError, which escaped the motion reader.
    """
    from smplmocap.body.smpl_motion import load_npz
    from smplmocap.smpl_model import SMPLModel

    if path.name.startswith("motion_"):
        motion = expect_typed(load_npz, path)
        if motion is not None:
            assert motion.num_frames >= 1 and _finite(motion.pose, motion.trans, [motion.fps])
        for argv in (["info", str(path)], ["export", str(path), "-o", str(tmp_path / "o.bvh")]):
            _cli(argv, capsys)
    elif path.suffix in (".pkl", ".npz"):
        model = expect_typed(SMPLModel.load, path)
        if model is not None:
            _check_model(model)
