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


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file: IO[bytes], *, label: str,
                 extra: dict[tuple[str, str], Any] | None, encoding: str) -> None:
        super().__init__(file, encoding=encoding)
        self._label = label
        self._allowed = {**SAFE_GLOBALS, **(extra or {}),
                         ("builtins", "object"): object, ("__builtin__", "object"): object}
        self._extra_values = [v for v in (extra or {}).values() if isinstance(v, type)]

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
        raise UnsafePickleError(f"{self._label}: persistent ids are not allowed ({pid!r})")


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


def safe_joblib_load(path: str | os.PathLike, *,
                     extra_classes: dict[tuple[str, str], Callable] | None = None) -> Any:
    """Load a joblib dump (>= 0.10 format, optionally compressed) safely.

    joblib stores each ndarray as a ``NumpyArrayWrapper`` in the pickle
    stream with the raw array bytes following it in the same file.  We reuse
    joblib's ``NumpyUnpickler`` (which knows that layout) but restrict its
    ``find_class`` to the allow-list plus the wrapper class itself; joblib
    routes nested object-array streams through the same ``find_class``.  The
    pre-0.10 ``NDArrayWrapper`` format (companion ``.npy`` files read with
    ``allow_pickle``) is refused.
    """
    label = str(path)
    try:
        from joblib import numpy_pickle as jnp
        from joblib.numpy_pickle_utils import _validate_fileobject_and_memmap
    except ImportError as exc:
        raise ImportError(
            f"{label}: reading joblib files needs the 'joblib' package (pip install joblib)"
        ) from exc

    allowed = {**SAFE_GLOBALS, **(extra_classes or {}),
               ("joblib.numpy_pickle", "NumpyArrayWrapper"): jnp.NumpyArrayWrapper}

    class _SafeNumpyUnpickler(jnp.NumpyUnpickler):
        dispatch = jnp.NumpyUnpickler.dispatch.copy()

        def find_class(self, module: str, name: str) -> Any:
            try:
                return allowed[(module, name)]
            except KeyError:
                raise UnsafePickleError(
                    f"{label}: refusing to unpickle global '{module}.{name}' "
                    "(only numpy arrays and plain containers are allowed)"
                ) from None

        def persistent_load(self, pid: Any) -> Any:
            raise UnsafePickleError(f"{label}: persistent ids are not allowed ({pid!r})")

    with open(path, "rb") as f:
        with _validate_fileobject_and_memmap(f, label, None) as (fobj, _mmap):
            if isinstance(fobj, str):
                raise UnsafePickleError(
                    f"{label}: pre-0.10 joblib format (companion files) is not supported"
                )
            unp = _SafeNumpyUnpickler(label, fobj, ensure_native_byte_order=True)
            try:
                return unp.load()
            except UnsafePickleError:
                raise
            except (pickle.UnpicklingError, EOFError) as exc:
                raise ValueError(f"{label}: not a readable joblib file ({exc})") from exc


def load_npy_pickled(path: str | os.PathLike, *,
                     extra_classes: dict[tuple[str, str], Callable] | None = None) -> Any:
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
