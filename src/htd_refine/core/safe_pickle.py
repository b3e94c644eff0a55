"""Restricted unpickling for untrusted data files.

Plain ``pickle.load`` executes whatever callables a file names, so a
downloaded ``.pkl``/``.npy``/joblib file can run arbitrary code.  The loaders
here admit only what numeric data files need:

* numpy array reconstruction (``ndarray``, ``dtype``, ``_reconstruct``,
  ``scalar``), under both the numpy 1.x (``numpy.core``) and 2.x
  (``numpy._core``) module paths;
* plain containers and literals (dict, list, tuple, set, frozenset,
  OrderedDict, str, bytes, bytearray, int, float, complex, bool, None);
  ``_codecs.encode`` is admitted because protocol-2 pickles written by
  Python 3 encode ``bytes`` through it (it only converts str -> bytes).

Everything else raises :class:`UnsafePickleError` naming the file and the
offending ``module.name``.  Callers may map extra ``(module, name)`` pairs to
stand-ins (``extra_classes``), e.g. ``('chumpy.ch', 'Ch')`` ->
:class:`ChumpyStandIn` so SMPL model files load without chumpy.

Python 2 pickles (SMPL ``.pkl``) need ``encoding='latin1'`` so that py2
``str`` holding raw array bytes decodes losslessly; that is the default.
"""

from __future__ import annotations

import collections
import io
import os
import pickle
import zlib
from typing import IO, Any, Callable

import numpy as np

__all__ = [
    "UnsafePickleError",
    "ChumpyStandIn",
    "SAFE_GLOBALS",
    "safe_load",
    "safe_loads",
    "safe_joblib_load",
]


class UnsafePickleError(ValueError):
    """A pickle referenced a global outside the allow-list."""


def _numpy_globals() -> dict[tuple[str, str], Any]:
    out: dict[tuple[str, str], Any] = {
        ("numpy", "ndarray"): np.ndarray,
        ("numpy", "dtype"): np.dtype,
    }
    # _reconstruct / scalar live in numpy.core.multiarray (1.x) or
    # numpy._core.multiarray (2.x); files written by either may be read here.
    try:
        from numpy._core import multiarray as ma  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core import multiarray as ma  # type: ignore
    for mod in ("numpy.core.multiarray", "numpy._core.multiarray"):
        out[(mod, "_reconstruct")] = ma._reconstruct
        out[(mod, "scalar")] = ma.scalar
    # protocol 5 pickles arrays via numeric._frombuffer(buffer, dtype, shape, order)
    try:
        from numpy._core import numeric as nm
    except ImportError:  # pragma: no cover
        from numpy.core import numeric as nm  # type: ignore
    for mod in ("numpy.core.numeric", "numpy._core.numeric"):
        out[(mod, "_frombuffer")] = nm._frombuffer
    # numpy >= 1.25 may pickle dtypes via their DType classes.
    dtypes_mod = getattr(np, "dtypes", None)
    if dtypes_mod is not None:
        for name in dir(dtypes_mod):
            obj = getattr(dtypes_mod, name)
            if name.endswith("DType") and isinstance(obj, type) and name != "StringDType":
                out[("numpy.dtypes", name)] = obj
    return out


def _builtin_globals() -> dict[tuple[str, str], Any]:
    import _codecs

    out: dict[tuple[str, str], Any] = {}
    for mod in ("builtins", "__builtin__"):  # __builtin__: Python 2 pickles
        for name, obj in (
            ("dict", dict), ("list", list), ("tuple", tuple), ("set", set),
            ("frozenset", frozenset), ("str", str), ("bytes", bytes),
            ("bytearray", bytearray), ("int", int), ("float", float),
            ("complex", complex), ("bool", bool), ("unicode", str),
            ("long", int),
        ):
            out[(mod, name)] = obj
    out[("collections", "OrderedDict")] = collections.OrderedDict
    out[("_codecs", "encode")] = _codecs.encode
    return out


SAFE_GLOBALS: dict[tuple[str, str], Any] = {**_builtin_globals(), **_numpy_globals()}


class ChumpyStandIn:
    """Stand-in for ``chumpy.ch.Ch`` (and subclasses) in SMPL pickles.

    chumpy objects pickle as ``copyreg``-style ``__reduce_ex__``: the class is
    created with ``cls.__new__(cls)`` and its state dict is applied with
    ``__setstate__``; the numeric value sits under key ``'x'``.  ``np.asarray``
    on an instance returns that value.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.__dict__["_state"] = {}
        if args:
            self.__dict__["_state"]["x"] = args[0]

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2:  # (dict, slotstate)
            state = {**(state[0] or {}), **(state[1] or {})}
        if not isinstance(state, dict):
            state = {"x": state}
        self.__dict__["_state"] = dict(state)

    @property
    def x(self) -> np.ndarray:
        """The wrapped numeric value as an array."""
        st = self.__dict__.get("_state", {})
        if "x" not in st:
            raise ValueError("chumpy stand-in has no 'x' in its state")
        return np.asarray(st["x"])

    @property
    def r(self) -> np.ndarray:  # chumpy's name for the evaluated value
        return self.x

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        arr = self.x
        return arr.astype(dtype) if dtype is not None else arr

    def __repr__(self) -> str:
        st = self.__dict__.get("_state", {})
        shape = np.shape(st.get("x")) if "x" in st else None
        return f"ChumpyStandIn(shape={shape})"


def _describe(src: Any) -> str:
    if isinstance(src, (str, os.PathLike)):
        return str(src)
    return str(getattr(src, "name", "<stream>"))


class _AllowList:
    """The allow-list both unpicklers share: globals from :data:`SAFE_GLOBALS` (+ the caller's
    ``extra``), ``copyreg._reconstructor`` only for mapped classes, no persistent ids."""

    def _init_allow_list(self, label: str, extra: dict | None, more: dict | None = None,
                         more_classes: tuple = ()) -> None:
        self._label = label
        self._allowed = {**SAFE_GLOBALS, **(extra or {}), ("builtins", "object"): object,
                         ("__builtin__", "object"): object, **(more or {})}
        self._extra_values = [v for v in (extra or {}).values() if isinstance(v, type)] + list(more_classes)

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _RECONSTRUCTOR_NAMES:
            return _guarded_reconstructor(self._label, self._extra_values)
        try:
            return self._allowed[(module, name)]
        except KeyError:
            raise UnsafePickleError(
                f"{self._label}: refusing to unpickle global '{module}.{name}' "
                "(only numpy arrays and plain containers are allowed)"
            ) from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError(f"{self._label}: persistent ids are not allowed")


class _RestrictedUnpickler(_AllowList, pickle.Unpickler):
    def __init__(self, file: IO[bytes], *, label: str,
                 extra: dict[tuple[str, str], Any] | None, encoding: str) -> None:
        super().__init__(file, encoding=encoding)
        self._init_allow_list(label, extra)


# Protocol 0/1 pickles build plain-class instances via copyreg._reconstructor
# (cls, object, None).  We admit it only for classes the caller mapped in via
# extra_classes, so it cannot be used to call arbitrary constructors.
_RECONSTRUCTOR_NAMES = {("copyreg", "_reconstructor"), ("copy_reg", "_reconstructor")}


def _guarded_reconstructor(label: str, allowed_classes: list) -> Callable:
    def _reconstructor(cls: Any, base: Any, state: Any) -> Any:
        if not any(cls is c for c in allowed_classes) or base is not object or state is not None:
            raise UnsafePickleError(
                f"{label}: copyreg._reconstructor on {cls!r} is not allowed "
                "(only for classes given in extra_classes)"
            )
        return cls.__new__(cls)
    return _reconstructor


def safe_load(path_or_file: str | os.PathLike | IO[bytes], *,
              extra_classes: dict[tuple[str, str], Callable] | None = None,
              encoding: str = "latin1") -> Any:
    """Unpickle ``path_or_file`` admitting only numpy arrays and containers.

    ``extra_classes`` maps ``(module, qualname)`` to a replacement callable,
    e.g. ``{('chumpy.ch', 'Ch'): ChumpyStandIn}``.  ``encoding='latin1'``
    reads Python 2 pickles (SMPL) losslessly; Python 3 pickles ignore it.
    Raises :class:`UnsafePickleError` for any other global.
    """
    label = _describe(path_or_file)
    if isinstance(path_or_file, (str, os.PathLike)):
        with open(path_or_file, "rb") as fh:
            return _load_stream(fh, label, extra_classes, encoding)
    return _load_stream(path_or_file, label, extra_classes, encoding)


def safe_loads(data: bytes, *, label: str = "<bytes>",
               extra_classes: dict[tuple[str, str], Callable] | None = None,
               encoding: str = "latin1") -> Any:
    """:func:`safe_load` for an in-memory byte string."""
    return _load_stream(io.BytesIO(data), label, extra_classes, encoding)


def _load_stream(fh: IO[bytes], label: str, extra: Any, encoding: str) -> Any:
    try:
        return _RestrictedUnpickler(fh, label=label, extra=extra, encoding=encoding).load()
    except UnsafePickleError:
        raise
    except (pickle.UnpicklingError, EOFError) as exc:
        raise ValueError(f"{label}: not a readable pickle ({exc})") from exc


# ---------------------------------------------------------------------------------------
# joblib containers, parsed here without joblib
# ---------------------------------------------------------------------------------------
#: Refuse to decompress or read more than this many bytes from one joblib file (a
#: decompression bomb or a forged array length stops here instead of exhausting memory).
MAX_JOBLIB_BYTES = 4 * 1024 ** 3

_JOBLIB_PREFIXES = (  # joblib.compressor: the first bytes of each compressed stream
    (b"ZF", "pre-0.10"), (b"\x78", "zlib"), (b"\x1f\x8b", "gzip"), (b"BZ", "bz2"),
    (b"\xfd\x37\x7a\x58\x5a", "xz"), (b"\x5d\x00", "lzma"), (b"\x04\x22\x4d\x18", "lz4"),
)
_OLD_JOBLIB = {("joblib.numpy_pickle_compat", "NDArrayWrapper"), ("joblib.numpy_pickle_compat", "ZNDArrayWrapper"),
               ("joblib.numpy_pickle", "NDArrayWrapper"), ("joblib.numpy_pickle", "ZNDArrayWrapper")}


class _ArrayRecord:
    """Stand-in for ``joblib.numpy_pickle.NumpyArrayWrapper``: what the array bytes after it hold.

    joblib pickles each array as this record (``subclass``, ``shape``, ``order``, ``dtype``,
    ``allow_mmap``, ``numpy_array_alignment_bytes``) and writes the raw bytes right after its
    BUILD opcode: an optional padding (one length byte, then that many bytes), then
    ``prod(shape) * itemsize`` bytes in ``order``. Object arrays are a nested pickle instead;
    they are refused.
    """

    def __setstate__(self, state: Any) -> None:
        if not isinstance(state, dict):
            raise UnsafePickleError("joblib array record without a state dict")
        self.__dict__["_state"] = state


class _ZlibReader(io.RawIOBase):
    """A zlib stream (joblib's ``compress=`` default, ``.z``) as a readable file."""

    def __init__(self, fh: IO[bytes]) -> None:
        self._fh, self._d, self._eof = fh, zlib.decompressobj(zlib.MAX_WBITS), False

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        if len(b) == 0:
            return 0
        while not self._eof:
            data = self._d.decompress(self._d.unconsumed_tail or self._fh.read(65536) or b"", len(b))
            if data:
                b[:len(data)] = data
                return len(data)
            if self._d.eof or not self._d.unconsumed_tail and not self._fh.peek(1):
                self._eof = True
        return 0


class _LimitedReader:
    """read/readline over a stream that stop with an error past ``limit`` bytes."""

    def __init__(self, fh: Any, limit: int, label: str) -> None:
        self._fh, self._left, self._label = fh, limit, label

    def _take(self, data: bytes) -> bytes:
        self._left -= len(data)
        if self._left < 0:
            raise UnsafePickleError(f"{self._label}: more than {MAX_JOBLIB_BYTES} bytes of data; refusing to read on")
        return data

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0 or n > self._left + 1:
            n = self._left + 1
        return self._take(self._fh.read(n))

    def readline(self, n: int = -1) -> bytes:
        return self._take(self._fh.readline(self._left + 1 if n is None or n < 0 else min(n, self._left + 1)))


def _open_joblib_stream(fh: IO[bytes], label: str) -> tuple[Any, str]:
    head = fh.peek(8)[:8] if hasattr(fh, "peek") else b""
    kind = next((k for p, k in _JOBLIB_PREFIXES if head.startswith(p)), "raw")
    if kind == "raw":
        return fh, kind
    if kind == "pre-0.10":
        raise UnsafePickleError(f"{label}: pre-0.10 joblib format (arrays in companion files) is not supported")
    if kind == "zlib":
        return io.BufferedReader(_ZlibReader(fh)), kind
    if kind == "gzip":
        import gzip

        return gzip.GzipFile(fileobj=fh, mode="rb"), kind
    if kind == "bz2":
        import bz2

        return bz2.BZ2File(fh, mode="rb"), kind
    if kind in ("xz", "lzma"):
        import lzma

        return lzma.LZMAFile(fh, mode="rb"), kind
    try:
        import lz4.frame  # type: ignore
    except ImportError:
        raise ValueError(f"{label}: lz4-compressed joblib file; reading it needs the 'lz4' package") from None
    return lz4.frame.LZ4FrameFile(fh, mode="rb"), kind


def _read_record(rec: _ArrayRecord, read: Callable[[int], bytes], label: str) -> np.ndarray:
    st = rec.__dict__.get("_state", {})
    dtype, shape, order = st.get("dtype"), st.get("shape"), st.get("order", "C")
    sub = st.get("subclass", np.ndarray)
    if not isinstance(dtype, np.dtype):
        raise UnsafePickleError(f"{label}: joblib array record without a NumPy dtype")
    if dtype.hasobject:
        raise UnsafePickleError(f"{label}: refusing a joblib object array (its elements are a nested pickle "
                                "that could run code; only numeric arrays are allowed)")
    if not (isinstance(shape, tuple) and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape)):
        raise UnsafePickleError(f"{label}: joblib array record with an invalid shape")
    if order not in ("C", "F") or not (isinstance(sub, type) and issubclass(sub, np.ndarray)):
        raise UnsafePickleError(f"{label}: joblib array record with an invalid order or array class")
    count = 1
    for n in shape:
        count *= n
    nbytes = count * dtype.itemsize
    if nbytes > MAX_JOBLIB_BYTES:
        raise UnsafePickleError(f"{label}: joblib array of {nbytes} bytes exceeds the {MAX_JOBLIB_BYTES}-byte limit")
    if st.get("numpy_array_alignment_bytes") is not None:
        pad = read(1)
        if len(pad) != 1:
            raise ValueError(f"{label}: truncated joblib file (array padding)")
        if pad[0] and len(read(pad[0])) != pad[0]:
            raise ValueError(f"{label}: truncated joblib file (array padding)")
    buf = bytearray()
    while len(buf) < nbytes:
        chunk = read(min(1 << 24, nbytes - len(buf)))
        if not chunk:
            raise ValueError(f"{label}: truncated joblib file (array data: {len(buf)} of {nbytes} bytes)")
        buf += chunk
    if dtype.itemsize == 0:
        arr = np.zeros(count, dtype)
    else:
        arr = np.frombuffer(buf, dtype=dtype, count=count)
    arr = arr.reshape(shape[::-1]).T if order == "F" else arr.reshape(shape)
    if arr.dtype.byteorder not in ("=", "|"):  # joblib's ensure_native_byte_order
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return np.ascontiguousarray(arr) if order == "C" else arr


class _JoblibUnpickler(_AllowList, pickle._Unpickler):  # type: ignore[name-defined]
    """The pure-Python unpickler (its opcode table can be extended) with the same allow-list
    as :class:`_RestrictedUnpickler`, plus joblib's array records read from the stream."""

    dispatch = pickle._Unpickler.dispatch.copy()  # type: ignore[attr-defined]

    def __init__(self, file: Any, *, label: str, extra: dict | None) -> None:
        super().__init__(file, encoding="latin1")
        self._init_allow_list(label, extra, more={
            ("joblib.numpy_pickle", "NumpyArrayWrapper"): _ArrayRecord,
            ("numpy", "matrix"): np.matrix, ("numpy.matrixlib.defmatrix", "matrix"): np.matrix,
            ("numpy", "memmap"): np.memmap, ("numpy.memmap", "memmap"): np.memmap}, more_classes=(_ArrayRecord,))

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _OLD_JOBLIB:
            raise UnsafePickleError(
                f"{self._label}: pre-0.10 joblib format (arrays in companion files) is not supported")
        return super().find_class(module, name)

    def load_build(self) -> None:
        pickle._Unpickler.load_build(self)  # type: ignore[attr-defined]
        if isinstance(self.stack[-1], _ArrayRecord):
            self.stack[-1] = _read_record(self.stack[-1], self.read, self._label)

    dispatch[pickle.BUILD[0]] = load_build


def _no_records(obj: Any, label: str, depth: int = 0) -> Any:
    """Refuse array records that were never followed by their data (a forged stream)."""
    if depth > 100:
        return obj
    if isinstance(obj, _ArrayRecord):
        raise UnsafePickleError(f"{label}: malformed joblib file (an array record without its data)")
    if isinstance(obj, dict):
        for v in obj.values():
            _no_records(v, label, depth + 1)
    elif isinstance(obj, (list, tuple, set, frozenset)):
        for v in obj:
            _no_records(v, label, depth + 1)
    return obj


def safe_joblib_load(path: str | os.PathLike, *, extra_classes: dict[tuple[str, str], Callable] | None = None) -> Any:
    """Load a ``joblib.dump`` file (or a plain pickle) without joblib and without running code.

    joblib's container (format >= 0.10, the only one joblib has written since 2016) is a
    pickle stream in which every ndarray is a ``NumpyArrayWrapper`` record whose raw bytes
    follow its BUILD opcode in the same file (after an alignment padding in uncompressed
    files); the whole stream may be zlib (``compress=True``/``3``, ``.z``), gzip, bz2, xz or
    lzma compressed (lz4 needs the ``lz4`` package). It is parsed here with the same
    allow-list as :func:`safe_load`, so the installed joblib (any version, or none) is never
    used. Object arrays (a nested pickle) and the pre-0.10 format (companion ``.npy`` files)
    are refused with :class:`UnsafePickleError`; a truncated or garbled file is a
    :class:`ValueError` naming the file.
    """
    label = str(path)
    if os.path.getsize(path) == 0:
        raise ValueError(f"{label}: empty file (0 bytes)")
    with open(path, "rb") as raw:
        try:
            stream, _kind = _open_joblib_stream(raw, label)
            unp = _JoblibUnpickler(_LimitedReader(stream, MAX_JOBLIB_BYTES, label), label=label, extra=extra_classes)
            obj = unp.load()
        except UnsafePickleError:
            raise
        except RecursionError:
            raise ValueError(f"{label}: not a readable joblib file (nesting too deep)") from None
        except MemoryError:
            raise ValueError(f"{label}: not a readable joblib file (it asks for more memory than there is)") from None
        except Exception as exc:  # truncated, garbled, wrong opcodes, bad compressed data
            msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
            if msg.startswith(label):
                raise ValueError(msg) from None
            raise ValueError(f"{label}: not a readable joblib file ({exc.__class__.__name__}: {msg[:200]})") from None
    return _no_records(obj, label)


def load_npy_pickled(path: str | os.PathLike, *, extra_classes: dict[tuple[str, str], Callable] | None = None) -> Any:
    """Read an object ``.npy`` (pickled payload after the npy header) safely.

    ``np.save`` of an object array writes the header then ``pickle.dump`` of
    the array.  We parse the header ourselves and unpickle the payload with
    :func:`safe_load`.  0-d object arrays are unwrapped (``.item()``).
    """
    label = str(path)
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        except ValueError as exc:
            raise ValueError(f"{label}: not an .npy file ({exc})") from exc
        if not dtype.hasobject:
            fh.seek(0)
            return np.load(fh, allow_pickle=False)
        obj = _load_stream(fh, label, extra_classes, "latin1")
    if isinstance(obj, np.ndarray) and obj.dtype.hasobject and obj.shape == ():
        return obj.item()
    return obj


__all__.append("load_npy_pickled")
