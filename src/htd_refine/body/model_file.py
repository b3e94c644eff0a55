"""SMPL-family model files: reading (``.npz``, ``.pkl``, ``.pt`` matrices) and validation of their arrays.

The model files are licence-gated and never shipped; this module only reads them
(``.npz``, or the official Python-2 ``.pkl`` through the restricted unpickler, so that
neither chumpy nor any other code in the file is ever executed). Every refusal is an
:class:`~htd_refine.core.errors.InputError` naming the file and the field.
:func:`check_model_arrays` checks one family's arrays and brings them to one layout for
:class:`~htd_refine.body.smpl.SMPLBody`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence, Union

import numpy as np
import torch

from ..conventions import SMPL_PARENTS
from ..core.errors import InputError
from ..core.safe_pickle import ChumpyStandIn, UnsafePickleError, safe_load

__all__ = ["FAMILY_NUM_JOINTS", "FAMILY_OUTPUT_JOINTS", "NUM_VERTICES", "check_model_arrays", "fold_weights",
           "ids_matrix", "load_matrix", "load_model_arrays"]

#: Joints in each family's model file (SMPL-H: 22 body + 2×15 hand; SMPL-X: + jaw, eyes).
FAMILY_NUM_JOINTS = {"smpl": 24, "smplh": 52, "smplx": 55}
#: Joints that :class:`SMPLBody` outputs and poses.
FAMILY_OUTPUT_JOINTS = {"smpl": 24, "smplh": 22, "smplx": 22}
NUM_VERTICES = {"smpl": 6890, "smplh": 6890, "smplx": 10475}

_REQUIRED = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f")
_OPTIONAL = ("exprdirs",)



# ---------------------------------------------------------------------------------------
# Reading model files
# ---------------------------------------------------------------------------------------
class _SparseStandIn:
    """A pickled ``scipy.sparse`` CSC/CSR matrix, rebuilt from its state dict as a dense array.

    Only the state (``data``, ``indices``, ``indptr``, ``_shape``) is read; no scipy code
    runs during unpickling.
    """

    _column_major = True  # CSC: indptr runs over columns

    def __setstate__(self, state):
        if isinstance(state, tuple) and len(state) == 2:
            state = {**(state[0] or {}), **(state[1] or {})}
        if not isinstance(state, dict):
            raise ValueError("sparse matrix state is not a dict")
        self.__dict__["_state"] = dict(state)

    def toarray(self) -> np.ndarray:
        st = self.__dict__.get("_state", {})
        try:
            data = np.asarray(st["data"], dtype=np.float64)
            indices = np.asarray(st["indices"], dtype=np.int64)
            indptr = np.asarray(st["indptr"], dtype=np.int64)
            shape = tuple(int(s) for s in st.get("_shape", st.get("shape")))
        except (KeyError, TypeError) as e:
            raise ValueError(f"sparse matrix state lacks {e}") from None
        outer, inner = (shape[1], shape[0]) if self._column_major else shape
        if len(indptr) != outer + 1 or len(indices) != len(data) or indptr[-1] != len(data):
            raise ValueError("inconsistent sparse matrix arrays")
        if len(indices) and (indices.min() < 0 or indices.max() >= inner):
            raise ValueError("sparse matrix index out of range")
        dense = np.zeros(shape, dtype=np.float64)
        major = np.repeat(np.arange(outer), np.diff(indptr))
        if self._column_major:
            np.add.at(dense, (indices, major), data)
        else:
            np.add.at(dense, (major, indices), data)
        return dense

    def __array__(self, dtype=None, copy=None):
        arr = self.toarray()
        return arr.astype(dtype) if dtype is not None else arr


class _CSRStandIn(_SparseStandIn):
    _column_major = False


def _pickle_classes() -> dict:
    classes: dict = {}
    # Ch holds the array under 'x'. Derived chumpy nodes are mapped too so that a file
    # whose unused fields hold them still loads; reading such a field fails clearly.
    for mod, names in (
        ("chumpy.ch", ("Ch", "Select")),
        ("chumpy.reordering", ("Select", "transpose", "Reorder", "Concatenate", "reshape", "Permute", "Ravel")),
        ("chumpy.ch_ops", ("add", "subtract", "multiply", "divide", "dot", "sum", "negative")),
    ):
        for name in names:
            classes[(mod, name)] = ChumpyStandIn
    for mod in ("scipy.sparse.csc", "scipy.sparse._csc"):
        classes[(mod, "csc_matrix")] = _SparseStandIn
        classes[(mod, "csc_array")] = _SparseStandIn
    for mod in ("scipy.sparse.csr", "scipy.sparse._csr"):
        classes[(mod, "csr_matrix")] = _CSRStandIn
        classes[(mod, "csr_array")] = _CSRStandIn
    return classes


_PKL_CLASSES = _pickle_classes()


def load_model_arrays(path: Union[str, Path]) -> dict[str, np.ndarray]:
    """Read the LBS fields of an SMPL-family model file (``.npz`` or ``.pkl``) as float/int arrays.

    Chumpy arrays and scipy sparse matrices in ``.pkl`` files become dense numpy arrays.
    Other fields (``lmk_*``, hand PCA, priors) are left unread.
    Raises :class:`~htd_refine.core.errors.InputError` naming the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such SMPL model file")
    suffix = path.suffix.lower()
    out: dict[str, np.ndarray] = {}
    if suffix == ".npz":
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as e:
            raise InputError(f"{path}: not a readable npz file ({e.__class__.__name__}: {e})") from None
        with data:
            for key in _REQUIRED + _OPTIONAL:
                if key in data.files:
                    try:
                        out[key] = np.asarray(data[key])
                    except ValueError as e:  # object arrays need pickle: refused
                        raise InputError(f"{path}: field {key!r} is not a plain numeric array ({e})") from None
    elif suffix == ".pkl":
        try:
            obj = safe_load(path, extra_classes=_PKL_CLASSES)
        except UnsafePickleError as e:
            raise InputError(
                f"{e}. An SMPL model pickle should hold only arrays, chumpy arrays and a scipy "
                "sparse J_regressor; this file was refused so that it cannot run code"
            ) from None
        except (ValueError, OSError, AttributeError, TypeError) as e:
            raise InputError(f"{path}: not a readable SMPL model pickle ({e.__class__.__name__}: {e})") from None
        if not isinstance(obj, dict):
            raise InputError(f"{path}: an SMPL model pickle must hold a dict, got {type(obj).__name__}")
        for key in _REQUIRED + _OPTIONAL:
            if key in obj:
                try:
                    out[key] = np.asarray(obj[key])
                except (ValueError, TypeError) as e:
                    raise InputError(f"{path}: field {key!r} could not be read as an array ({e})") from None
    else:
        raise InputError(f"{path}: SMPL model files must be .npz or .pkl, got {suffix or 'no suffix'!r}")
    for key in _REQUIRED:
        if key not in out:
            raise InputError(f"{path}: SMPL model file lacks field {key!r}")
        if out[key].dtype.kind not in "fiub":
            raise InputError(f"{path}: field {key!r} is not numeric (dtype {out[key].dtype})")
        if out[key].dtype.kind == "f" and not np.isfinite(out[key]).all():
            raise InputError(f"{path}: field {key!r} has NaN/Inf")
    return out


def _sparse_from_npz(data, where: str):
    import scipy.sparse as sp

    fmt = np.asarray(data["format"]).item()
    fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
    shape = tuple(int(s) for s in np.asarray(data["shape"]))
    if fmt in ("csr", "csc"):
        cls = sp.csr_matrix if fmt == "csr" else sp.csc_matrix
        return cls((data["data"], data["indices"], data["indptr"]), shape=shape).tocsr()
    if fmt == "coo":
        return sp.coo_matrix((data["data"], (data["row"], data["col"])), shape=shape).tocsr()
    raise InputError(f"{where}: unsupported sparse format {fmt!r}")


def load_matrix(src, what: str = "matrix", sparse: bool = False):
    """A 2-D matrix from an array/tensor or a file (``.npy``, ``.npz``, ``.pt``/``.pth``).

    ``.npz`` may hold one array, a scipy ``save_npz`` sparse matrix, or a named field
    (``J_regressor``, ``regressor``, ``matrix``); ``.pt`` a tensor (dense or sparse) or a
    dict with one tensor, loaded with ``weights_only=True``. Returns a float64 numpy array,
    or a ``scipy.sparse.csr_matrix`` when ``sparse`` (large mapping matrices stay sparse).
    """
    import scipy.sparse as sp

    where = f"{src}" if isinstance(src, (str, Path)) else f"<{what}>"
    mat = None
    if isinstance(src, (str, Path)):
        path = Path(src)
        if not path.is_file():
            raise InputError(f"{path}: no such {what} file")
        suffix = path.suffix.lower()
        try:
            if suffix == ".npy":
                mat = np.load(path, allow_pickle=False)
            elif suffix == ".npz":
                with np.load(path, allow_pickle=False) as data:
                    keys = list(data.files)
                    sparse_keys = {"format", "shape", "data", "indices", "indptr"} <= set(keys)
                    if sparse_keys or {"format", "row", "col"} <= set(keys):
                        mat = _sparse_from_npz(data, where)
                    elif len(keys) == 1:
                        mat = data[keys[0]]
                    else:
                        named = [k for k in ("J_regressor", "regressor", "matrix") if k in keys]
                        if not named:
                            raise InputError(
                                f"{path}: expected one array (or J_regressor/regressor/matrix), found {keys}"
                            )
                        mat = data[named[0]]
            elif suffix in (".pt", ".pth"):
                obj = torch.load(path, map_location="cpu", weights_only=True)
                if isinstance(obj, dict):
                    tensors = {k: v for k, v in obj.items() if isinstance(v, torch.Tensor)}
                    named = [k for k in ("J_regressor", "regressor", "matrix") if k in tensors]
                    if len(tensors) == 1:
                        obj = next(iter(tensors.values()))
                    elif named:
                        obj = tensors[named[0]]
                    else:
                        raise InputError(f"{path}: expected one tensor, found keys {list(obj)}")
                mat = obj
            else:
                raise InputError(f"{path}: {what} files must be .npy, .npz or .pt, got {suffix!r}")
        except InputError:
            raise
        except Exception as e:
            raise InputError(f"{path}: could not read {what} ({e.__class__.__name__}: {e})") from None
    else:
        mat = src
    if isinstance(mat, torch.Tensor):
        if mat.layout != torch.strided:
            m = (
                mat.detach().cpu().coalesce()
                if mat.layout == torch.sparse_coo
                else mat.detach().cpu().to_sparse_coo().coalesce()
            )
            idx, val = m.indices().numpy(), m.values().double().numpy()
            if m.dim() != 2:
                raise InputError(f"{where}: {what} must be 2-D, got shape {tuple(m.shape)}")
            mat = sp.csr_matrix((val, (idx[0], idx[1])), shape=tuple(m.shape))
        else:
            mat = mat.detach().cpu().double().numpy()
    if sp.issparse(mat):
        mat = sp.csr_matrix(mat, dtype=np.float64)
        if not np.isfinite(mat.data).all():
            raise InputError(f"{where}: {what} has NaN/Inf")
        return mat if sparse else mat.toarray()
    mat = np.asarray(mat, dtype=np.float64)
    if mat.ndim != 2:
        raise InputError(f"{where}: {what} must be 2-D, got shape {mat.shape}")
    if not np.isfinite(mat).all():
        raise InputError(f"{where}: {what} has NaN/Inf")
    return sp.csr_matrix(mat) if sparse else mat


# ---------------------------------------------------------------------------------------
# Validation and preparation of the model arrays
# ---------------------------------------------------------------------------------------
def _parents_from_kintree(kt: np.ndarray, J: int, where: str) -> list[int]:
    kt = np.asarray(kt).astype(np.int64)
    if kt.shape != (2, J):
        raise InputError(f"{where}: field 'kintree_table' must be (2,{J}), got {kt.shape}")
    parents = [-2] * J
    for p, c in zip(kt[0], kt[1]):
        if not 0 <= c < J:
            raise InputError(f"{where}: field 'kintree_table' names joint {c} of {J}")
        parents[c] = -1 if (p < 0 or p >= J) else int(p)  # root: -1 or uint32 max
    if parents[0] != -1 or any(p == -2 for p in parents):
        raise InputError(f"{where}: field 'kintree_table' is not a tree rooted at joint 0")
    if any(p >= j for j, p in enumerate(parents) if j):
        raise InputError(f"{where}: field 'kintree_table' has a parent after its child")
    return parents


def _shape_components(family: str, total: int, has_exprdirs: bool) -> int:
    """How many of ``shapedirs``' columns are identity shape (the rest is SMPL-X expression)."""
    if family != "smplx" or has_exprdirs:
        return total
    if total > 300:  # SMPL-X v1.1 / 2020: 300 shape + 100 expression
        return 300
    if total == 20:  # SMPL-X v1.0: 10 shape + 10 expression
        return 10
    return total


def check_model_arrays(arrs: dict, family: str, where: str) -> dict:
    """The arrays of a ``family`` model file checked (shapes, joint count, tree) and in one layout; ``where``
    names the file in errors."""
    v = np.asarray(arrs["v_template"], np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise InputError(f"{where}: field 'v_template' must be (V,3), got {v.shape}")
    V = v.shape[0]
    J_file = FAMILY_NUM_JOINTS[family]
    jreg = np.asarray(arrs["J_regressor"], np.float64)
    if jreg.ndim != 2 or jreg.shape[1] != V:
        raise InputError(f"{where}: field 'J_regressor' must be (J,{V}), got {jreg.shape}")
    J = jreg.shape[0]
    if J != J_file:
        guess = {n: f for f, n in FAMILY_NUM_JOINTS.items()}.get(J)
        hint = f"; it looks like family={guess!r}" if guess else ""
        raise InputError(f"{where}: field 'J_regressor' has {J} joints but family {family!r} has {J_file}{hint}")
    w = np.asarray(arrs["weights"], np.float64)
    if w.shape != (V, J):
        raise InputError(f"{where}: field 'weights' must be ({V},{J}), got {w.shape}")
    sd = np.asarray(arrs["shapedirs"], np.float64)
    if sd.ndim == 2 and sd.shape[0] == 3 * V:
        sd = sd.reshape(V, 3, -1)
    if sd.ndim != 3 or sd.shape[:2] != (V, 3):
        raise InputError(f"{where}: field 'shapedirs' must be ({V},3,S), got {sd.shape}")
    P = (J - 1) * 9
    pd = np.asarray(arrs["posedirs"], np.float64)
    if pd.ndim == 3 and pd.shape == (V, 3, P):
        pd = pd.reshape(V * 3, P)
    elif pd.ndim == 2 and pd.shape == (P, V * 3):  # already transposed by some exporters
        pd = pd.T
    elif not (pd.ndim == 2 and pd.shape == (V * 3, P)):
        raise InputError(f"{where}: field 'posedirs' must be ({V},3,{P}) or ({V * 3},{P}), got {pd.shape}")
    f = np.asarray(arrs["f"]).astype(np.int64)
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= V)):
        raise InputError(f"{where}: field 'f' must be (F,3) vertex ids below {V}, got shape {f.shape}")
    parents = _parents_from_kintree(arrs["kintree_table"], J, where)
    n_out = FAMILY_OUTPUT_JOINTS[family]
    if tuple(parents[:n_out]) != SMPL_PARENTS[:n_out]:
        raise InputError(f"{where}: field 'kintree_table' does not start with SMPL's {n_out}-joint body tree")
    n_shape = _shape_components(family, sd.shape[2], "exprdirs" in arrs)
    return dict(
        v_template=v,
        J_regressor=jreg,
        weights=w,
        shapedirs=sd[:, :, :n_shape],
        posedirs=pd,
        faces=f,
        parents=parents,
        num_shape=n_shape,
    )


def fold_weights(weights: np.ndarray, parents: Sequence[int], n_keep: int) -> np.ndarray:
    """Move the weights of joints ≥ n_keep to their nearest ancestor below n_keep (exact at identity pose)."""
    out = weights[:, :n_keep].copy()
    for j in range(n_keep, weights.shape[1]):
        a = j
        while a >= n_keep:
            a = parents[a]
        out[:, a] += weights[:, j]
    return out


def ids_matrix(ids: Sequence[int], V: int, what: str, where: str) -> np.ndarray:
    ids = [int(i) for i in ids]
    if any(not 0 <= i < V for i in ids):
        raise InputError(f"{where}: {what} {ids} do not fit a mesh of {V} vertices; pass them explicitly")
    m = np.zeros((len(ids), V))
    m[np.arange(len(ids)), ids] = 1.0
    return m
