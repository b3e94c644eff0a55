"""Tests for the restricted unpickler (htd_refine.core.safe_pickle)."""

import collections
import os
import pickle

import numpy as np
import pytest

from htd_refine.core.safe_pickle import (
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


# ---------------------------------------------------------------------------------------
# joblib's container, parsed without joblib
# ---------------------------------------------------------------------------------------
class _Marker:
    """Unpickling this creates a file: the test fails if that file ever appears."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def _mini_joblib_dump(path, obj, *, protocol=4, align=16, wrap_objects=True, forge_shape=None):
    """A joblib-format file written without joblib (the layout of joblib.numpy_pickle.NumpyPickler).

    Every ndarray becomes a ``joblib.numpy_pickle.NumpyArrayWrapper`` record followed by its
    bytes; object arrays (``wrap_objects``) follow as a nested pickle, as joblib writes them.
    """
    import copyreg
    import sys
    import types

    mod = types.ModuleType("joblib.numpy_pickle")

    class NumpyArrayWrapper:
        pass

    NumpyArrayWrapper.__module__ = "joblib.numpy_pickle"
    NumpyArrayWrapper.__qualname__ = "NumpyArrayWrapper"
    mod.NumpyArrayWrapper = NumpyArrayWrapper
    saved = {k: sys.modules.get(k) for k in ("joblib", "joblib.numpy_pickle")}
    sys.modules.setdefault("joblib", types.ModuleType("joblib"))
    sys.modules["joblib.numpy_pickle"] = mod

    class P(pickle._Pickler):
        def save(self, o, save_persistent_id=True):
            if isinstance(o, np.ndarray) and (wrap_objects or not o.dtype.hasobject):
                w = NumpyArrayWrapper()
                w.__dict__.update(
                    subclass=np.ndarray,
                    shape=forge_shape or o.shape,
                    order="C",
                    dtype=o.dtype,
                    allow_mmap=True,
                    numpy_array_alignment_bytes=align,
                )
                super().save(w)
                if self.proto >= 4:
                    self.framer.commit_frame(force=True)
                fh = self._file_write.__self__
                if o.dtype.hasobject:
                    pickle.dump(o, fh, protocol=2)
                    return
                if align is not None:
                    pad = align - (fh.tell() + 1) % align
                    fh.write(bytes([pad]) + b"\xff" * pad)
                fh.write(np.ascontiguousarray(o).tobytes())
                return
            super().save(o, save_persistent_id)

    try:
        with open(path, "wb") as fh:
            P(fh, protocol=protocol).dump(obj)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v
    del copyreg


@pytest.mark.parametrize("protocol", [2, 4, 5])
def test_mini_joblib_container_reads_without_joblib(tmp_path, protocol):
    data = {0: {"pose": np.arange(24, dtype=np.float32).reshape(2, 12), "frame_ids": np.arange(2), "s": "x"}}
    path = tmp_path / "w.pkl"
    _mini_joblib_dump(path, data, protocol=protocol)
    out = safe_joblib_load(path)
    np.testing.assert_array_equal(out[0]["pose"], data[0]["pose"])
    assert out[0]["s"] == "x"


def test_object_array_record_refused_marker_never_created(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    _mini_joblib_dump(path, {0: {"pose": np.zeros((4, 72)), "x": np.array([_Marker(marker)], dtype=object)}})
    with pytest.raises(UnsafePickleError, match="object array"):
        safe_joblib_load(path)
    assert not marker.exists()


@pytest.mark.parametrize("compress", [0, 3, ("zlib", 1), ("gzip", 3), ("bz2", 3), ("xz", 3), ("lzma", 3)])
def test_real_joblib_dump_every_compressor(tmp_path, compress):
    joblib = pytest.importorskip("joblib")
    rng = np.random.default_rng(1)
    data = {0: {"pose": rng.normal(size=(40, 72)).astype(np.float32), "trans": rng.normal(size=(40, 3)),
                "fortran": np.asfortranarray(rng.normal(size=(3, 4))), "big_endian": np.arange(5, dtype=">i4"),
                "empty": np.zeros((0, 3)), "scalar": np.float64(2.5), "name": "x"}}
    path = tmp_path / "wham_output.pkl"
    joblib.dump(data, path, compress=compress)
    out = safe_joblib_load(path)[0]
    for k, v in data[0].items():
        if isinstance(v, np.ndarray):
            assert out[k].shape == v.shape
            np.testing.assert_array_equal(out[k], v)
        else:
            assert out[k] == v


@pytest.mark.parametrize("compress", [0, 3])
def test_real_joblib_object_array_refused(tmp_path, compress):
    joblib = pytest.importorskip("joblib")
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pkl"
    joblib.dump({0: {"verts": np.array([_Marker(marker), 1], dtype=object)}}, path, compress=compress)
    with pytest.raises(UnsafePickleError, match="object array"):
        safe_joblib_load(path)
    assert not marker.exists()


@pytest.mark.parametrize("payload", [
    b"", b"\x00" * 7, b"\x80\x04", b"\x78\x9c garbage", b"\x1f\x8b\x08\x00bad", b"BZh9bad", b"ZF0000",
    b"random bytes " * 40,
])
def test_joblib_garbage_is_value_error(tmp_path, payload):
    path = tmp_path / "junk.pkl"
    path.write_bytes(payload)
    with pytest.raises(ValueError, match="junk.pkl"):
        safe_joblib_load(path)


def test_joblib_truncated_file(tmp_path):
    path = tmp_path / "t.pkl"
    _mini_joblib_dump(path, {"a": np.arange(1000.0)})
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(ValueError, match="truncated"):
        safe_joblib_load(path)


def test_joblib_forged_huge_array_refused(tmp_path):
    path = tmp_path / "huge.pkl"
    # the record claims 2**40 float64 values: refused before any allocation
    _mini_joblib_dump(path, {"a": np.zeros(3)}, forge_shape=(2 ** 40,))
    with pytest.raises(UnsafePickleError, match="limit"):
        safe_joblib_load(path)
    _mini_joblib_dump(path, {"a": np.zeros(3)}, forge_shape=(-1,))
    with pytest.raises(UnsafePickleError, match="shape"):
        safe_joblib_load(path)
    _mini_joblib_dump(path, {"a": np.zeros(3)}, forge_shape=(1000,))
    with pytest.raises(ValueError, match="truncated"):
        safe_joblib_load(path)


def test_joblib_pre_010_format_refused(tmp_path):
    import sys
    import types

    mod = types.ModuleType("joblib.numpy_pickle_compat")

    class NDArrayWrapper:
        def __init__(self):
            self.filename = "../../etc/passwd"

    NDArrayWrapper.__module__ = "joblib.numpy_pickle_compat"
    NDArrayWrapper.__qualname__ = "NDArrayWrapper"
    mod.NDArrayWrapper = NDArrayWrapper
    sys.modules["joblib.numpy_pickle_compat"] = mod
    try:
        data = pickle.dumps({"a": NDArrayWrapper()}, protocol=2)
    finally:
        del sys.modules["joblib.numpy_pickle_compat"]
    path = tmp_path / "old.pkl"
    path.write_bytes(data)
    with pytest.raises(UnsafePickleError, match="pre-0.10"):
        safe_joblib_load(path)


def test_joblib_loader_never_imports_joblib(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "w.pkl"
    _mini_joblib_dump(path, {0: {"a": np.arange(6.0)}})
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'joblib' or name.startswith('joblib.'):\n"
        "            raise ImportError('joblib is hidden in this test')\n"
        "sys.meta_path.insert(0, Block())\n"
        "from htd_refine.core.safe_pickle import safe_joblib_load\n"
        f"print(safe_joblib_load({str(path)!r})[0]['a'].sum())\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "15.0"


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


def test_layering_core_body_io_import_nothing_higher():
    """core < body < io: the lowest layers never import a higher one (checked in a fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "def mods(): return {m.split('.')[1] for m in sys.modules if m.startswith('htd_refine.')}\n"
        "import htd_refine.core.errors, htd_refine.core.safe_pickle, htd_refine.core.geometry\n"
        "a = mods()\n"
        "import htd_refine.body, htd_refine.body.smpl\n"
        "b = mods()\n"
        "import htd_refine.io.readers.gvhmr, htd_refine.io.readers.wham, htd_refine.io.readers.tram\n"
        "import htd_refine.io.readers.human3r, htd_refine.io.writers\n"
        "c = mods()\n"
        "print(sorted(a)); print(sorted(b)); print(sorted(c))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    a, b, c = (eval(line) for line in r.stdout.strip().splitlines())
    assert set(a) <= {"core"}
    assert set(b) <= {"core", "conventions", "body"}
    assert not set(c) & {"optim", "cues", "bench", "metrics", "viz", "commands", "batch", "detect"}, c
