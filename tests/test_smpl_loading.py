"""Loading body-model files: the official Python 2 layout, npz, refusal of malicious pickles."""

from __future__ import annotations

import copyreg
import os
import pickle
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from smplmocap.errors import ModelFormatError
from smplmocap.smpl_model import SMPL_PARENTS, SMPLModel, safe_load_pickle

ROOT = Path(__file__).resolve().parents[1]


def official_dict(model: SMPLModel, *, n_shape: int | None = None) -> dict:
    """The official keys as SMPL v1.0 files hold them (float64, uint32 kintree, root 2**32-1)."""
    sd = np.asarray(model.shapedirs, np.float64)
    if n_shape is not None and n_shape > sd.shape[2]:
        extra = np.random.default_rng(5).normal(scale=1e-3, size=sd.shape[:2] + (n_shape - sd.shape[2],))
        sd = np.concatenate([sd, extra], axis=2)
    kt = np.stack([SMPL_PARENTS, np.arange(24)]).astype(np.int64)
    kt[0, 0] = 4294967295
    return {
        "v_template": np.asarray(model.v_template, np.float64),
        "shapedirs": sd,
        "posedirs": np.asarray(model.posedirs, np.float64),
        "J_regressor": sp.csc_matrix(np.asarray(model.J_regressor, np.float64)),
        "weights": np.asarray(model.weights, np.float64),
        "kintree_table": kt,
        "f": np.asarray(model.faces).astype(np.uint32),
        "J": np.asarray(model.J_regressor @ model.v_template, np.float64),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "weights_prior": np.asarray(model.weights, np.float64),
        "vert_sym_idxs": np.arange(model.num_vertices, dtype=np.int64),
    }


def write_pkl(path: Path, d: dict, *, protocol: int = 2) -> None:
    """Pickle ``d`` with the standard pickler (plain arrays, a real scipy csc matrix).

    Files written by chumpy itself are in ``tests/data/official_pickles`` (see
    ``tests/test_official_pickles.py``).
    """
    path.write_bytes(pickle.dumps(d, protocol=protocol))


def small_model(n: int = 40, seed: int = 3) -> SMPLModel:
    rng = np.random.default_rng(seed)
    w = rng.random((n, 24)) * (rng.random((n, 24)) < 0.15)
    w[:, 0] += 0.01
    w /= w.sum(1, keepdims=True)
    jr = rng.random((24, n)) * (rng.random((24, n)) < 0.3)
    jr[:, 1] += 0.01
    jr /= jr.sum(1, keepdims=True)
    return SMPLModel(
        v_template=rng.normal(size=(n, 3)), shapedirs=rng.normal(scale=0.01, size=(n, 3, 10)),
        posedirs=rng.normal(scale=0.01, size=(n, 3, 207)), J_regressor=jr, weights=w,
        parents=SMPL_PARENTS, faces=rng.integers(0, n, size=(30, 3)), dtype=np.float64,
    )  # fmt: skip


def test_official_layout_pkl_and_betas_counts(tmp_path):
    model = small_model()
    for n_shape, num_betas in ((10, 10), (300, 10), (300, 300), (16, 16), (16, 8)):
        path = tmp_path / f"m{n_shape}_{num_betas}.pkl"
        d = official_dict(model, n_shape=n_shape)
        write_pkl(path, d)
        m = SMPLModel.load(path, num_betas=num_betas, dtype=np.float64)
        assert m.num_betas == num_betas and m.shapedirs.shape == (40, 3, num_betas)
        np.testing.assert_array_equal(m.shapedirs, d["shapedirs"][:, :, :num_betas])
    with pytest.raises(ModelFormatError, match="num_betas=20.*16"):
        SMPLModel.load(tmp_path / "m16_16.pkl", num_betas=20)


def test_plain_pickle_of_arrays_and_smplx_npz(tmp_path):
    model = small_model()
    d = official_dict(model)
    d["J_regressor"] = d["J_regressor"].toarray()
    plain = tmp_path / "model.pkl"
    plain.write_bytes(pickle.dumps(d, protocol=4))
    p5 = tmp_path / "model5.pkl"
    p5.write_bytes(pickle.dumps(d, protocol=5))
    npz = tmp_path / "SMPL_NEUTRAL.npz"
    np.savez(npz, **{k: (np.array(v) if isinstance(v, str) else v) for k, v in d.items()})
    pose = np.random.default_rng(0).normal(scale=0.5, size=(3, 72))
    want = model.forward(pose).vertices
    for p in (plain, p5, npz):
        m = SMPLModel.load(p, dtype=np.float64)
        np.testing.assert_allclose(m.forward(pose).vertices, want, atol=1e-12)
    assert SMPLModel.load(npz).gender == "neutral"


def test_round_trip_pkl_npz_pkl(tmp_path):
    model = small_model()
    first = tmp_path / "basicmodel_m_lbs_10_207_0_v1.0.0.pkl"
    write_pkl(first, official_dict(model))
    a = SMPLModel.load(first, dtype=np.float64)
    assert a.gender == "male"
    npz = a.save_npz(tmp_path / "m.npz")
    with pytest.raises(FileExistsError):
        a.save_npz(npz)
    b = SMPLModel.load(npz, dtype=np.float64)
    pkl2 = b.save_pkl(tmp_path / "again.pkl")
    c = SMPLModel.load(pkl2, dtype=np.float64)
    raw = pickle.loads(pkl2.read_bytes(), encoding="latin1")  # our own file: layout check
    assert sp.issparse(raw["J_regressor"]) and raw["kintree_table"][0, 0] == 4294967295
    rng = np.random.default_rng(1)
    pose, betas, trans = rng.normal(scale=0.6, size=(4, 72)), rng.normal(size=10), rng.normal(size=(4, 3))
    ra, rb, rc = (m.forward(pose, betas, trans) for m in (a, b, c))
    np.testing.assert_array_equal(ra.vertices, rb.vertices)
    np.testing.assert_array_equal(ra.vertices, rc.vertices)
    np.testing.assert_array_equal(ra.joints, rc.joints)
    assert c.gender == "male"


def test_standin_round_trip_keeps_name(tmp_path):
    m = SMPLModel.load()
    assert m.is_standin and "stand-in" in m.name and "not SMPL" in m.name
    p = m.save_npz(tmp_path / "s.npz")
    m2 = SMPLModel.load(p)
    assert m2.is_standin and m2.name == m.name
    np.testing.assert_array_equal(m2.v_template, m.v_template)


# ---- malicious pickles ------------------------------------------------------------------------


class _Evil:
    def __init__(self, func, args):
        self.func, self.args = func, args

    def __reduce__(self):
        return (self.func, self.args)


def _payloads(marker: Path):
    import builtins

    cmd = f"touch {marker}"
    code = f"open({str(marker)!r}, 'w').write('x')"
    return {
        "os.system": _Evil(os.system, (cmd,)),
        "builtins.eval": _Evil(builtins.eval, (code,)),
        "builtins.exec": _Evil(builtins.exec, (code,)),
        "subprocess.Popen": _Evil(subprocess.Popen, (["touch", str(marker)],)),
        "subprocess.check_call": _Evil(subprocess.check_call, (["touch", str(marker)],)),
        "builtins.getattr": _Evil(getattr, ("text", "upper")),
        "builtins.open": _Evil(open, (str(marker), "w")),
        "numpy.load": _Evil(np.load, (str(marker),)),
    }


_AUDIT = {"armed": False, "events": []}


def _imported_module(event, args) -> bool:
    """An 'exec' of a module file being imported (reading a protocol 0 pickle's text opcodes can
    import a codec on first use): not code from the pickle, which would come from a string."""
    code = args[0] if args else None
    filename = getattr(code, "co_filename", "<string>")
    return event == "exec" and getattr(code, "co_name", "") == "<module>" and os.path.isfile(filename)


def _audit(event, args):
    if _AUDIT["armed"] and event in ("os.system", "subprocess.Popen", "exec", "compile", "open",
                                     "os.exec", "os.posix_spawn", "os.spawn", "os.fork") \
            and not _imported_module(event, args):  # fmt: skip
        _AUDIT["events"].append(event)


sys.addaudithook(_audit)


class _ChumpyNamed:
    """Pickles as ``chumpy.ch.Ch`` (NEWOBJ + BUILD, as chumpy does) with a chosen state dict."""

    def __init__(self, state: dict):
        self.state = state

    def __reduce_ex__(self, protocol):
        if protocol < 2:  # what object.__reduce_ex__ gives for protocols 0 and 1
            return (copyreg._reconstructor, (type(self), object, None), self.state)
        return (copyreg.__newobj__, (type(self),), self.state)


def _evil_dump(obj, protocol: int) -> bytes:
    pkg, mod = types.ModuleType("chumpy"), types.ModuleType("chumpy.ch")
    pkg.ch, mod.Ch = mod, _ChumpyNamed
    names = (_ChumpyNamed.__module__, _ChumpyNamed.__qualname__)
    saved = {k: sys.modules.get(k) for k in ("chumpy", "chumpy.ch")}
    _ChumpyNamed.__module__, _ChumpyNamed.__qualname__ = "chumpy.ch", "Ch"
    sys.modules.update({"chumpy": pkg, "chumpy.ch": mod})
    try:
        return pickle.dumps(obj, protocol=protocol)
    finally:
        _ChumpyNamed.__module__, _ChumpyNamed.__qualname__ = names
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


@pytest.mark.parametrize("name", list(_payloads(Path("/x"))))
@pytest.mark.parametrize("where", ["top", "inside_model", "inside_set", "inside_chumpy_state"])
@pytest.mark.parametrize("protocol", range(6))
def test_malicious_pickles_are_refused_before_running(tmp_path, name, where, protocol):
    marker = tmp_path / "pwned"
    evil = _payloads(marker)[name]
    if where == "top":
        obj = evil
    else:
        obj = official_dict(small_model())
        obj["J_regressor"] = obj["J_regressor"].toarray()
        if where == "inside_model":
            obj["bs_style"] = evil
        elif where == "inside_set":  # sets are allowed (chumpy writes them): their items are not
            obj["pose_training_info"] = {"subjects": {1, evil}}
        else:  # chumpy's own state keys, as Ch.__getstate__ writes them
            obj["shapedirs"] = _ChumpyNamed({"x": obj["shapedirs"], "_dirty_vars": {evil},
                                             "_depends_on_deps": {"a": evil}})  # fmt: skip
    path = tmp_path / "evil.pkl"
    path.write_bytes(_evil_dump(obj, protocol))
    _AUDIT["events"].clear()
    _AUDIT["armed"] = True
    try:
        with pytest.raises(ModelFormatError) as info:
            SMPLModel.load(path)
    finally:
        _AUDIT["armed"] = False
    msg = str(info.value)
    assert str(path) in msg and "refused" in msg and "\n" not in msg
    assert name.split(".")[-1] in msg, msg  # names the refused callable
    assert not marker.exists()
    # nothing ran: no process, no code compiled or executed (opening the model file is fine)
    assert set(_AUDIT["events"]) <= {"open"}, _AUDIT["events"]


def test_malicious_pickle_via_chumpy_state_and_reconstructor(tmp_path):
    marker = tmp_path / "pwned"
    # a REDUCE through the allowed copy_reg._reconstructor with a disallowed base class
    data = (b"\x80\x02ccopy_reg\n_reconstructor\nq\x00cchumpy.ch\nCh\ncposix\nsystem\n"
            b"U\x05touchq\x01\x87R.")  # fmt: skip
    with pytest.raises(ModelFormatError, match="posix.system"):
        safe_load_pickle(data, source="x.pkl")
    # _codecs.encode with a non-text codec is refused
    data = b"\x80\x02c_codecs\nencode\nX\x01\x00\x00\x00xX\x04\x00\x00\x00zlib\x86R."
    with pytest.raises(ModelFormatError, match="x.pkl"):
        safe_load_pickle(data, source="x.pkl")
    assert not marker.exists()


# ---- bad files --------------------------------------------------------------------------------


def test_missing_file_says_where_it_looked(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope.pkl")):
        SMPLModel.load(tmp_path / "nope.pkl")
    with pytest.raises(ModelFormatError, match="folder"):
        SMPLModel.load(tmp_path)


def _good_npz_dict():
    d = official_dict(small_model())
    d["J_regressor"] = d["J_regressor"].toarray()
    return {k: (np.array(v) if isinstance(v, str) else v) for k, v in d.items()}


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.pop("posedirs"), "missing key 'posedirs'"),
        (lambda d: d.pop("f"), "missing key 'f'"),
        (lambda d: d.update(weights=d["weights"][:, :23]), "'weights' has shape"),
        (lambda d: d.update(posedirs=d["posedirs"][:, :, :200]), "'posedirs' has shape"),
        (lambda d: d.update(J_regressor=d["J_regressor"][:, :-1]), "'J_regressor' has shape"),
        (lambda d: d.update(v_template=d["v_template"][:, :2]), "'v_template' has shape"),
        (lambda d: d.update(f=d["f"] + 1000), "'f' refers to vertex"),
        (lambda d: d.update(kintree_table=d["kintree_table"][:, ::-1].copy()), "kintree_table"),
        (lambda d: d.update(v_template=np.full_like(d["v_template"], np.nan)), "NaN"),
        (lambda d: d.update(shapedirs=np.array(["a"] * 10)), "shapedirs"),
    ],
)
def test_bad_model_contents_raise_model_format_error(tmp_path, mutate, match):
    d = _good_npz_dict()
    mutate(d)
    p = tmp_path / "bad.npz"
    np.savez(p, **d)
    with pytest.raises(ModelFormatError, match=match) as info:
        SMPLModel.load(p)
    assert str(p) in str(info.value)


def test_truncated_and_non_model_files(tmp_path):
    good = tmp_path / "good.pkl"
    write_pkl(good, official_dict(small_model()))
    data = good.read_bytes()
    for cut in (10, len(data) // 2, len(data) - 3):
        p = tmp_path / f"cut{cut}.pkl"
        p.write_bytes(data[:cut])
        with pytest.raises(ModelFormatError, match=str(p)):
            SMPLModel.load(p)
    npz = tmp_path / "good.npz"
    np.savez(npz, **_good_npz_dict())
    p = tmp_path / "cut.npz"
    p.write_bytes(npz.read_bytes()[:2000])
    with pytest.raises(ModelFormatError, match=str(p)):
        SMPLModel.load(p)
    txt = tmp_path / "notes.txt"
    txt.write_text("hello, I am not a model\n")
    with pytest.raises(ModelFormatError, match="not a body-model file"):
        SMPLModel.load(txt)
    lst = tmp_path / "list.pkl"
    lst.write_bytes(pickle.dumps([1, 2, 3], protocol=2))
    with pytest.raises(ModelFormatError, match="dict"):
        SMPLModel.load(lst)
    obj = tmp_path / "objects.npz"
    # SMPL-X files hold pickled dicts in keys the body does not need: those are never read
    np.savez(obj, **_good_npz_dict(), joint2num=np.array([{"a": 1}], dtype=object))
    assert SMPLModel.load(obj).num_vertices == 40
    bad = dict(_good_npz_dict(), f=np.array([{"a": 1}], dtype=object))
    np.savez(obj, **bad)
    with pytest.raises(ModelFormatError, match="'f': holds pickled Python objects"):
        SMPLModel.load(obj)
    empty = tmp_path / "empty.pkl"
    empty.write_bytes(b"")
    with pytest.raises(ModelFormatError, match=str(empty)):
        SMPLModel.load(empty)


def _with_joints(nj: int, nv: int = 40, npose: int | None = None) -> dict:
    rng = np.random.default_rng(0)
    parents = np.concatenate([SMPL_PARENTS[:22], np.full(nj - 22, 20)])
    kt = np.stack([parents, np.arange(nj)]).astype(np.int64)
    kt[0, 0] = 4294967295
    return {
        "v_template": rng.normal(size=(nv, 3)), "shapedirs": rng.normal(size=(nv, 3, 16)),
        "posedirs": rng.normal(size=(nv, 3, npose or 9 * (nj - 1))),
        "J_regressor": sp.csc_matrix(rng.random((nj, nv))), "weights": rng.random((nv, nj)),
        "kintree_table": kt, "f": rng.integers(0, nv, (20, 3)),
    }  # fmt: skip


@pytest.mark.parametrize("nj, nv, what", [(52, 40, "SMPL-H"), (55, 10475, "SMPL-X"), (30, 40, "30 joints")])
def test_models_with_more_joints_are_refused_by_name(tmp_path, nj, nv, what):
    """A caller that drives SMPL only (families=("smpl",)) hears which body the file holds."""
    p = tmp_path / "SMPLH_male.pkl"
    d = _with_joints(nj, nv)
    write_pkl(p, d)
    with pytest.raises(ModelFormatError, match=f"{what}.*drives SMPL bodies") as info:
        SMPLModel.load(p, families=("smpl",))
    assert str(p) in str(info.value)
    if nj == 30:  # not a member of the family at all
        with pytest.raises(ModelFormatError, match="30 joints"):
            SMPLModel.load(p)


def test_float64_option(tmp_path):
    m32 = SMPLModel.load()
    m64 = SMPLModel.load(dtype=np.float64)
    for name in ("v_template", "shapedirs", "posedirs", "J_regressor", "weights"):
        assert getattr(m32, name).dtype == np.float32
        assert getattr(m64, name).dtype == np.float64
    assert m64.forward(np.zeros(72)).vertices.dtype == np.float64
    assert m32.forward(np.zeros(72)).vertices.dtype == np.float32
    assert m64.faces.dtype == np.int32 and m64.parents[0] == -1
