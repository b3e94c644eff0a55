"""Tests for the restricted unpickler (htd_refine.io.safe_pickle)."""

import collections
import os
import pickle

import numpy as np
import pytest

from htd_refine.io.safe_pickle import (
    ChumpyStandIn,
    UnsafePickleError,
    load_npy_pickled,
    safe_joblib_load,
    safe_load,
)


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned",))


def test_refuses_os_system(tmp_path):
    path = tmp_path / "evil.pkl"
    path.write_bytes(pickle.dumps({"a": _Evil()}))
    with pytest.raises(UnsafePickleError) as info:
        safe_load(path)
    msg = str(info.value)
    assert str(path) in msg
    assert "posix.system" in msg or "os.system" in msg or "nt.system" in msg
    assert isinstance(info.value, ValueError)


def test_refuses_builtins_eval(tmp_path):
    class Evil2:
        def __reduce__(self):
            return (eval, ("1+1",))

    path = tmp_path / "evil2.pkl"
    path.write_bytes(pickle.dumps(Evil2()))
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        safe_load(path)


@pytest.mark.parametrize("protocol", [0, 2, pickle.HIGHEST_PROTOCOL])
def test_dict_of_arrays_round_trips(tmp_path, protocol):
    data = collections.OrderedDict(
        a=np.arange(12, dtype=np.float32).reshape(3, 4),
        b=np.array([1, 2, 3], dtype=np.int64),
        c=[1.5, None, True, "s", b"raw", (1, 2), {3, 4}, 2 + 1j],
        d=np.float64(3.25),
    )
    path = tmp_path / "ok.pkl"
    with open(path, "wb") as fh:
        pickle.dump(data, fh, protocol=protocol)
    out = safe_load(path)
    assert list(out) == ["a", "b", "c", "d"]
    np.testing.assert_array_equal(out["a"], data["a"])
    assert out["a"].dtype == np.float32
    np.testing.assert_array_equal(out["b"], data["b"])
    assert out["c"] == data["c"]
    assert out["d"] == 3.25
    # file objects work too
    with open(path, "rb") as fh:
        assert safe_load(fh)["b"].tolist() == [1, 2, 3]


def test_joblib_dict_of_arrays(tmp_path):
    joblib = pytest.importorskip("joblib")
    data = {"x": np.random.default_rng(0).normal(size=(5, 3)), "n": np.arange(4), "s": "hi"}
    for compress in (0, 3):
        path = tmp_path / f"d{compress}.joblib"
        joblib.dump(data, path, compress=compress)
        out = safe_joblib_load(path)
        np.testing.assert_array_equal(out["x"], data["x"])
        np.testing.assert_array_equal(out["n"], data["n"])
        assert out["s"] == "hi"


def test_joblib_refuses_evil(tmp_path):
    joblib = pytest.importorskip("joblib")
    path = tmp_path / "evil.joblib"
    joblib.dump({"e": _Evil(), "a": np.zeros(3)}, path)
    with pytest.raises(UnsafePickleError, match="system"):
        safe_joblib_load(path)


def _make_fake_chumpy_class():
    class Ch:
        def __init__(self, x):
            self.x = x
            self.label = "betas"

    Ch.__module__ = "chumpy.ch"
    Ch.__qualname__ = "Ch"
    Ch.__name__ = "Ch"
    return Ch


@pytest.mark.parametrize("protocol", [0, 2])
def test_chumpy_like_via_extra_classes(tmp_path, monkeypatch, protocol):
    import sys
    import types

    Ch = _make_fake_chumpy_class()
    # pickle checks the class is importable under its module name when dumping
    mod_ch = types.ModuleType("chumpy.ch")
    mod_ch.Ch = Ch
    monkeypatch.setitem(sys.modules, "chumpy", types.ModuleType("chumpy"))
    monkeypatch.setitem(sys.modules, "chumpy.ch", mod_ch)
    arr = np.linspace(0, 1, 6).reshape(2, 3)
    path = tmp_path / "model.pkl"
    with open(path, "wb") as fh:
        pickle.dump({"shapedirs": Ch(arr), "f": np.arange(3)}, fh, protocol=protocol)
    monkeypatch.delitem(sys.modules, "chumpy.ch")  # loading must not need it

    with pytest.raises(UnsafePickleError, match="chumpy.ch.Ch"):
        safe_load(path)
    out = safe_load(path, extra_classes={("chumpy.ch", "Ch"): ChumpyStandIn})
    assert isinstance(out["shapedirs"], ChumpyStandIn)
    np.testing.assert_array_equal(np.asarray(out["shapedirs"]), arr)
    np.testing.assert_array_equal(out["shapedirs"].r, arr)


def test_python2_style_latin1_bytes(tmp_path):
    # A protocol-2 pickle of an array carries raw bytes; latin1 must keep them.
    arr = np.array([255, 128, 7], dtype=np.uint8)
    path = tmp_path / "p2.pkl"
    path.write_bytes(pickle.dumps(arr, protocol=2))
    np.testing.assert_array_equal(safe_load(path), arr)


def test_object_npy_payload(tmp_path):
    path = tmp_path / "obj.npy"
    np.save(path, np.array({"rot": np.eye(3), "fps": 30}, dtype=object), allow_pickle=True)
    out = load_npy_pickled(path)
    assert out["fps"] == 30
    np.testing.assert_array_equal(out["rot"], np.eye(3))


def test_garbage_is_value_error(tmp_path):
    path = tmp_path / "junk.pkl"
    path.write_bytes(b"\x80\x04not a pickle")
    with pytest.raises(ValueError, match="junk.pkl"):
        safe_load(path)
