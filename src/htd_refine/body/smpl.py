"""SMPL, SMPL-H and SMPL-X bodies from user-supplied model files, with their own LBS.

The model files are licence-gated and never shipped; this module only reads them
(``.npz``, or the official Python-2 ``.pkl`` through the restricted unpickler, so that
neither chumpy nor any other code in the file is ever executed).

Linear blend skinning (written here from the SMPL paper's formulation):

* shape:   ``v_shaped = v_template + shapedirs · β``;  ``J = J_regressor · v_shaped``
  (linear in β, so ``J = J_template + J_shapedirs · β`` is precomputed);
* pose:    ``v_posed = v_shaped + posedirs · vec(R_j − I), j = 1..J−1`` (local rotations);
* skin:    ``v = Σ_j w_vj · (R_j^glob (v_posed − J_j) + x_j)`` with the forward kinematics
  of :func:`~htd_refine.body.base.forward_kinematics`, root at ``J_0 + transl``.

:meth:`SMPLBody.forward` evaluates only what the optimizer needs: the joints (from the
shaped rest joints, as real SMPL does) and the keypoints, from a sparse set of vertices
(the support of the COCO-17 regressor plus the four foot vertices) with their shape and
pose blend shapes. Since keypoints are linear in skinned vertices, the vertices are summed
per (keypoint, joint) pair at load time, so that the per-frame cost grows with the joints
each keypoint touches (tens of pairs on a real body), not with the regressor's support.
:meth:`SMPLBody.vertices` is the dense path for export and visualization.

Hand, jaw and eye joints of SMPL-H / SMPL-X are held at identity rotation. Then their
skinning transform equals their parent's exactly (``x_p + R_p (J_j − J_p) − R_p J_j =
x_p − R_p J_p``) and their pose-blend-shape features ``R − I`` are zero, so their skinning
weights are folded onto the nearest body ancestor and their posedirs dropped: forward
kinematics runs over the 22 body joints only, with no approximation.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np
from ..core import rotations as roma  # roma's two conversions without torch._dynamo
import torch

from ..conventions import SMPL_FOOT_VERTEX_IDS, SMPL_PARENTS, check_family, tree_levels
from ..core.errors import InputError
from ..core.safe_pickle import ChumpyStandIn, UnsafePickleError, safe_load
from .base import BodyModel, BodyOutput, broadcast_betas, split_pose

__all__ = [
    "SMPLBody",
    "load_model_arrays",
    "load_matrix",
    "synthetic_model_arrays",
    "SMPL_FACE_VERTEX_IDS",
    "SMPLX_FACE_VERTEX_IDS",
    "SMPLX_FOOT_VERTEX_IDS",
    "COCO17_FROM_JOINTS",
]

#: Joints in each family's model file (SMPL-H: 22 body + 2×15 hand; SMPL-X: + jaw, eyes).
FAMILY_NUM_JOINTS = {"smpl": 24, "smplh": 52, "smplx": 55}
#: Joints that :class:`SMPLBody` outputs and poses.
FAMILY_OUTPUT_JOINTS = {"smpl": 24, "smplh": 22, "smplx": 22}
NUM_VERTICES = {"smpl": 6890, "smplh": 6890, "smplx": 10475}

#: SMPL / SMPL-H vertex ids of the COCO face keypoints (nose, left eye, right eye, left
#: ear, right ear), the values that SMPL-fitting code commonly uses for OpenPose/COCO face
#: points. Left is the subject's left (+x in the rest pose); SMPL numbers its left half
#: first, consistent with the left foot vertices 3216/3387 of
#: :data:`~htd_refine.conventions.SMPL_FOOT_VERTEX_IDS`. Not verifiable here without the
#: licence-gated model: a user COCO regressor is preferred when available.
SMPL_FACE_VERTEX_IDS: tuple[int, ...] = (332, 2800, 6260, 583, 4071)
#: SMPL-X counterparts of :data:`SMPL_FACE_VERTEX_IDS` (same order), the commonly used ids.
SMPLX_FACE_VERTEX_IDS: tuple[int, ...] = (9120, 9448, 9929, 6, 616)
#: SMPL-X vertices named big toe / heel in common SMPL-X keypoint tables (left toe, left
#: heel, right toe, right heel). Used only without ``smplx2smpl``; they are the same
#: anatomical landmarks as SMPL's but not the exact surface points that GVHMR/WHAM's
#: evaluation reads after mapping SMPL-X to SMPL.
SMPLX_FOOT_VERTEX_IDS: tuple[int, ...] = (5770, 8846, 8463, 8635)
#: COCO-17 keypoints 5..16 taken from body joints when no COCO regressor is given
#: (shoulders, elbows, wrists, hips, knees, ankles), COCO index → SMPL joint index.
COCO17_FROM_JOINTS: dict[int, int] = {
    5: 16, 6: 17, 7: 18, 8: 19, 9: 20, 10: 21, 11: 1, 12: 2, 13: 4, 14: 5, 15: 7, 16: 8,
}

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
    Raises :class:`~htd_refine.io.npz.InputError` naming the file and the field.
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
                    if {"format", "shape", "data", "indices", "indptr"} <= set(keys) or {"format", "row", "col"} <= set(keys):
                        mat = _sparse_from_npz(data, where)
                    elif len(keys) == 1:
                        mat = data[keys[0]]
                    else:
                        named = [k for k in ("J_regressor", "regressor", "matrix") if k in keys]
                        if not named:
                            raise InputError(f"{path}: expected one array (or J_regressor/regressor/matrix), found {keys}")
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
            m = mat.detach().cpu().coalesce() if mat.layout == torch.sparse_coo else mat.detach().cpu().to_sparse_coo().coalesce()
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


def _validate(arrs: dict, family: str, where: str) -> dict:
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
    return dict(v_template=v, J_regressor=jreg, weights=w, shapedirs=sd[:, :, :n_shape], posedirs=pd,
                faces=f, parents=parents, num_shape=n_shape)


def _fold_weights(weights: np.ndarray, parents: Sequence[int], n_keep: int) -> np.ndarray:
    """Move the weights of joints ≥ n_keep to their nearest ancestor below n_keep (exact at identity pose)."""
    out = weights[:, :n_keep].copy()
    for j in range(n_keep, weights.shape[1]):
        a = j
        while a >= n_keep:
            a = parents[a]
        out[:, a] += weights[:, j]
    return out


def _ids_matrix(ids: Sequence[int], V: int, what: str, where: str) -> np.ndarray:
    ids = [int(i) for i in ids]
    if any(not 0 <= i < V for i in ids):
        raise InputError(f"{where}: {what} {ids} do not fit a mesh of {V} vertices; pass them explicitly")
    m = np.zeros((len(ids), V))
    m[np.arange(len(ids)), ids] = 1.0
    return m


def _fk_levels(parents: Sequence[int]) -> list[tuple[list[int], list[int]]]:
    """(joints, their parents) per depth of the tree, root level excluded."""
    return [(lvl, [parents[j] for j in lvl]) for lvl in tree_levels(parents)[1:]]


def _fk_rotmats(local: torch.Tensor, rest: torch.Tensor, levels, root_position: torch.Tensor):
    """SMPL forward kinematics from local rotation matrices (T,n,3,3).

    Same maths as :func:`~htd_refine.body.base.forward_kinematics`, which takes rotation
    vectors; SMPL needs the local matrices for its pose blend shapes as well, so they are
    converted once. Per-joint tensors are kept in lists (unbind/stack) so that autograd
    never scatters into full-size zero tensors.
    """
    T, n = local.shape[:2]
    if rest.dim() == 2:
        rest = rest.expand(T, n, 3)
    L = local.unbind(1)
    Jr = rest.unbind(1)
    rots: list = [None] * n
    pos: list = [None] * n
    rots[0], pos[0] = L[0], root_position
    for joints, pars in levels:
        R_par = torch.stack([rots[p] for p in pars], dim=1)
        x_par = torch.stack([pos[p] for p in pars], dim=1)
        loc = torch.stack([L[j] for j in joints], dim=1)
        bone = torch.stack([Jr[j] - Jr[p] for j, p in zip(joints, pars)], dim=1)
        R = R_par @ loc
        x = x_par + (R_par @ bone[..., None])[..., 0]
        for j, Rj, xj in zip(joints, R.unbind(1), x.unbind(1)):
            rots[j], pos[j] = Rj, xj
    return torch.stack(rots, dim=1), torch.stack(pos, dim=1)


# ---------------------------------------------------------------------------------------
# The body
# ---------------------------------------------------------------------------------------
class SMPLBody(BodyModel):
    """An SMPL / SMPL-H / SMPL-X body read from the user's model file.

    Args:
        model_path: ``.npz`` or ``.pkl`` model file (e.g. ``SMPL_NEUTRAL.pkl``,
            ``SMPLX_NEUTRAL.npz``, ``smplh/neutral/model.npz``).
        family: ``"smpl"`` (24 joints), ``"smplh"`` (52) or ``"smplx"`` (55); outputs have
            24 joints for SMPL and the 22 body joints for SMPL-H / SMPL-X.
        coco_regressor: COCO-17 regressor (17, V) or, for SMPL-X with ``smplx2smpl``,
            (17, 6890) on SMPL vertices: an array or a ``.npy``/``.npz``/``.pt`` file (GVHMR's
            ``smpl_coco17_J_regressor.pt``, WHAM's ``J_regressor_coco.npy``). Without it, the
            face keypoints are single vertices (:data:`SMPL_FACE_VERTEX_IDS`,
            :data:`SMPLX_FACE_VERTEX_IDS`) and the body keypoints joints
            (:data:`COCO17_FROM_JOINTS`).
        smplx2smpl: SMPL-X only: (6890, 10475) matrix mapping SMPL-X vertices to SMPL
            vertices (GVHMR's ``smplx2smpl_sparse.pt``). When given, feet and face keypoints
            are read on the mapped SMPL surface, as GVHMR's evaluation does.
        num_betas: shape coefficients used (at most the file's shape components).
        foot_vertex_ids, face_vertex_ids: override the vertex id tables (4 and 5 ids; on the
            SMPL topology when ``smplx2smpl`` is given), e.g. for non-standard meshes.
        dtype, device: of the buffers.
    """

    def __init__(
        self,
        model_path,
        family: str = "smpl",
        coco_regressor=None,
        smplx2smpl=None,
        num_betas: int = 10,
        dtype=torch.float32,
        device=None,
        foot_vertex_ids: Optional[Sequence[int]] = None,
        face_vertex_ids: Optional[Sequence[int]] = None,
    ):
        super().__init__()
        family = check_family(family)
        if family not in FAMILY_NUM_JOINTS:
            raise ValueError(f"SMPLBody family must be smpl, smplh or smplx, got {family!r}")
        self.family = family
        where = str(model_path)
        m = _validate(load_model_arrays(model_path), family, where)
        V = m["v_template"].shape[0]
        n = FAMILY_OUTPUT_JOINTS[family]
        self.num_joints = n
        self.parents = SMPL_PARENTS[:n]
        self._levels = _fk_levels(self.parents)
        self.num_vertices = V
        self.num_betas = int(min(num_betas, m["num_shape"]))
        self.model_path = where

        # -- keypoints as linear maps of vertices (17|4, V) and of output joints (17, n)
        coco_v, coco_j, feet_v = self._keypoint_maps(
            family, V, n, coco_regressor, smplx2smpl, foot_vertex_ids, face_vertex_ids, where
        )
        support = np.flatnonzero((np.abs(coco_v).sum(0) + np.abs(feet_v).sum(0)) > 0)
        self.num_sparse_vertices = len(support)

        # -- shape: joints and selected vertices are linear in beta
        S = self.num_betas
        sd = m["shapedirs"][:, :, :S]  # (V,3,S)
        jreg = m["J_regressor"][:n]  # only the posed joints are needed (see module doc)
        J_template = jreg @ m["v_template"]  # (n,3)
        J_dirs = np.einsum("jv,vcs->sjc", jreg, sd)  # (S,n,3)
        W = _fold_weights(m["weights"], m["parents"], n)  # (V,n)
        P = (n - 1) * 9
        pd = m["posedirs"][:, :P].reshape(V, 3, P)

        kw = dict(dtype=dtype, device=device)
        t = lambda a: torch.as_tensor(np.ascontiguousarray(a), **kw)  # noqa: E731
        self.register_buffer("J_template", t(J_template))
        self.register_buffer("J_shapedirs", t(J_dirs.reshape(S, n * 3)))
        self.register_buffer("sparse_ids", torch.as_tensor(support, dtype=torch.long, device=device))

        # Keypoints (COCO-17 then feet, K = 21) are linear in the skinned vertices, and a
        # skinned vertex is Σ_j w_vj (R_j p_v + t_j). Summing over the vertices first gives,
        # per (keypoint k, joint j) pair, kp_k = Σ_j R_j q_kj + m_kj t_j with
        # q_kj = Σ_v c_kv w_vj p_v (p_v: shaped and pose-blended rest vertex, linear in β and
        # in the pose features) and m_kj = Σ_v c_kv w_vj. The cost is bounded by 17+4 times
        # the joints a keypoint touches, however many vertices a COCO regressor spreads over.
        C = np.concatenate((coco_v, feet_v))[:, support]  # (K,N)
        Ws = W[support]  # (N,n)
        m_kj = C @ Ws  # (K,n)
        pk, pj = np.nonzero((np.abs(C) @ np.abs(Ws)) > 0)  # |·|: regressors may hold negative weights
        order = np.lexsort((pk, pj))  # group the pairs by joint: one small matmul per joint
        pk, pj = pk[order], pj[order]
        G = C[pk] * Ws[:, pj].T  # (pairs,N): weight of each support vertex in each pair
        self.num_keypoint_pairs = len(pk)
        q0 = G @ m["v_template"][support]  # (pairs,3)
        qs = np.einsum("iv,vcs->sic", G, sd[support])  # (S,pairs,3)
        qp = (G @ pd[support].reshape(len(support), 3 * P)).reshape(-1, 3, P)  # (pairs,3,P)
        joints_used, counts = np.unique(pj, return_counts=True)
        self._pair_groups = [(int(j), int(c)) for j, c in zip(joints_used, counts)]
        self.register_buffer("pair_sum", t(np.eye(len(C))[:, pk]))  # (K,pairs) pair → keypoint
        self.register_buffer("pair_m", t(m_kj[pk, pj]))
        self.register_buffer("pair_template", t(q0))
        self.register_buffer("pair_shapedirs", t(qs.reshape(S, -1)))
        self.register_buffer("pair_posedirs", t(qp.transpose(2, 0, 1).reshape(P, -1)))
        self.register_buffer("coco_from_joints", t(coco_j))
        self._coco_uses_joints = bool(np.any(coco_j))
        # Dense path (export / visualization only); not saved in state dicts.
        self.register_buffer("v_template", t(m["v_template"]), persistent=False)
        self.register_buffer("shapedirs", t(sd.transpose(2, 0, 1).reshape(S, -1)), persistent=False)
        self.register_buffer("posedirs", t(pd.transpose(2, 0, 1).reshape(P, -1)), persistent=False)
        self.register_buffer("lbs_weights", t(W), persistent=False)
        self.register_buffer("faces", torch.as_tensor(m["faces"], dtype=torch.long, device=device), persistent=False)

    # -- construction helpers ------------------------------------------------------------
    @staticmethod
    def _keypoint_maps(family, V, n, coco_regressor, smplx2smpl, foot_ids, face_ids, where):
        """COCO-17 and feet as (17,V), (17,n), (4,V) linear maps on this model's vertices/joints."""
        mapping = None
        target_V = V  # topology on which regressor / id tables live
        if smplx2smpl is not None:
            if family != "smplx":
                raise ValueError("smplx2smpl applies to family='smplx' only")
            mapping = load_matrix(smplx2smpl, "smplx2smpl", sparse=True)
            if mapping.shape[1] != V:
                raise InputError(f"{smplx2smpl}: smplx2smpl must be (6890,{V}), got {mapping.shape}")
            target_V = mapping.shape[0]
        smpl_topology = family in ("smpl", "smplh") or mapping is not None

        coco_j = np.zeros((17, n))
        if coco_regressor is not None:
            reg = load_matrix(coco_regressor, "COCO-17 regressor")
            if reg.shape[0] != 17:
                raise InputError(f"{coco_regressor}: COCO-17 regressor must have 17 rows, got {reg.shape}")
            if reg.shape[1] == V:
                coco_v = reg  # directly on this model's vertices
            elif mapping is not None and reg.shape[1] == target_V:
                coco_v = np.asarray((mapping.T @ reg.T).T)  # (17,6890)·(6890,V)
            else:
                need = f"{V}" + (f" or {target_V}" if mapping is not None else "")
                hint = "" if mapping is not None or family != "smplx" else " (an SMPL regressor on SMPL-X needs smplx2smpl)"
                raise InputError(f"{coco_regressor}: COCO-17 regressor must be (17,{need}), got {reg.shape}{hint}")
        else:
            if face_ids is None:
                face_ids = SMPL_FACE_VERTEX_IDS if smpl_topology else SMPLX_FACE_VERTEX_IDS
            if len(face_ids) != 5:
                raise ValueError(f"face_vertex_ids must be 5 ids (nose, eyes, ears), got {len(face_ids)}")
            face = _ids_matrix(face_ids, target_V, "face vertex ids", where)
            coco_v = np.zeros((17, V))
            coco_v[:5] = face if mapping is None else np.asarray((mapping.T @ face.T).T)
            for k, j in COCO17_FROM_JOINTS.items():
                coco_j[k, j] = 1.0
        if foot_ids is None:
            foot_ids = SMPL_FOOT_VERTEX_IDS if smpl_topology else SMPLX_FOOT_VERTEX_IDS
        if len(foot_ids) != 4:
            raise ValueError(f"foot_vertex_ids must be 4 ids (left toe, left heel, right toe, right heel), got {len(foot_ids)}")
        feet = _ids_matrix(foot_ids, target_V, "foot vertex ids", where)
        feet_v = feet if mapping is None else np.asarray((mapping.T @ feet.T).T)
        return coco_v, coco_j, feet_v

    # -- shape -----------------------------------------------------------------------------
    def _betas(self, betas, T: int) -> Optional[torch.Tensor]:
        """None, or (B, S) with B = 1 (one shape for all frames) or T."""
        if betas is None or self.num_betas == 0:
            return None
        b = torch.as_tensor(betas, dtype=self.J_template.dtype, device=self.J_template.device)
        if b.dim() == 1:
            b = b[None]
        if b.dim() != 2 or b.shape[0] not in (1, T):
            raise ValueError(f"betas must be (S,), (1,S) or ({T},S), got {tuple(b.shape)}")
        return broadcast_betas(b, b.shape[0], self.num_betas, self.J_template)

    def _rest_joints(self, b: Optional[torch.Tensor]) -> torch.Tensor:
        if b is None:
            return self.J_template
        J = self.J_template + (b @ self.J_shapedirs).view(-1, self.num_joints, 3)
        return J[0] if J.shape[0] == 1 else J

    def rest_joints(self, betas: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Rest joints (J, 3), metres, relative to the model origin, for one shape (S,) or the mean."""
        b = None if betas is None else self._betas(torch.as_tensor(betas).reshape(1, -1), 1)
        return self._rest_joints(b).reshape(self.num_joints, 3)

    # -- posing ------------------------------------------------------------------------------
    def _pose(self, global_orient, body_pose, transl, b):
        """Global rotations, joints (T,n,3), pose features (T,(n-1)·9) and skinning transforms (T,n,12)."""
        T = global_orient.shape[0]
        n = self.num_joints
        rotvecs = torch.cat((global_orient[:, None], split_pose(body_pose, n - 1)), dim=1)
        local = roma.rotvec_to_rotmat(rotvecs.reshape(-1, 3)).reshape(T, n, 3, 3)
        J_rest = self._rest_joints(b)
        rotmats, joints = _fk_rotmats(local, J_rest, self._levels, J_rest[..., 0, :] + transl)
        eye = torch.eye(3, dtype=local.dtype, device=local.device)
        pose_feature = (local[:, 1:] - eye).reshape(T, (n - 1) * 9)
        # Skinning transforms A_j = [R_j | x_j − R_j J_j], flattened to 12 numbers per joint.
        t = joints - (rotmats @ J_rest[..., None])[..., 0]
        A = torch.cat((rotmats.reshape(T, n, 9), t), dim=-1)
        return rotmats, joints, pose_feature, A

    @staticmethod
    def _skin(template, shapedirs, posedirs, weights, b, pose_feature, A):
        """LBS of the vertices whose template/dirs/weights are given → (T, N, 3)."""
        T, N = A.shape[0], template.shape[0]
        v = template if b is None else template + (b @ shapedirs).view(-1, N, 3)
        v = v + (pose_feature @ posedirs).view(T, N, 3)
        Av = torch.einsum("vj,tjk->tvk", weights, A)
        R = Av[..., :9].reshape(T, N, 3, 3)
        return (R @ v[..., None])[..., 0] + Av[..., 9:]

    def forward(self, global_orient, body_pose, transl, betas=None) -> BodyOutput:
        """Joints (T,J,3), COCO-17 (T,17,3), feet (T,4,3), rotmats (T,J,3,3), metres, in the parameters' frame."""
        T = global_orient.shape[0]
        b = self._betas(betas, T)
        rotmats, joints, pose_feature, A = self._pose(global_orient, body_pose, transl, b)
        n_pairs = self.pair_template.shape[0]
        q = self.pair_template if b is None else self.pair_template + (b @ self.pair_shapedirs).view(-1, n_pairs, 3)
        q = q + (pose_feature @ self.pair_posedirs).view(T, n_pairs, 3)
        # One (T,c,3)·(T,3,3) product per joint over its c pairs; unbind keeps autograd cheap.
        Rs, ts, qs = rotmats.unbind(1), A[..., 9:].unbind(1), q.split([c for _, c in self._pair_groups], dim=1)
        ms = self.pair_m.split([c for _, c in self._pair_groups])
        x = torch.cat([qj @ Rs[j].transpose(1, 2) + mj[:, None] * ts[j][:, None]
                       for (j, _), qj, mj in zip(self._pair_groups, qs, ms)], dim=1)
        kp = torch.einsum("ki,tic->tkc", self.pair_sum, x)
        coco, feet = kp[:, :17], kp[:, 17:]
        if self._coco_uses_joints:
            coco = coco + torch.einsum("kj,tjc->tkc", self.coco_from_joints, joints)
        return BodyOutput(joints=joints, coco17=coco, feet=feet, rotmats=rotmats)

    def vertices(self, global_orient, body_pose, transl, betas=None, chunk: int = 256) -> torch.Tensor:
        """All posed vertices (T, V, 3), metres: the dense path, for export and visualization.

        Frames are processed ``chunk`` at a time to bound memory (T·V·12 numbers per chunk).
        """
        T = global_orient.shape[0]
        b_all = self._betas(betas, T)
        out = []
        for s in range(0, T, chunk):
            e = min(T, s + chunk)
            b = b_all if b_all is None or b_all.shape[0] == 1 else b_all[s:e]
            _, _, pose_feature, A = self._pose(global_orient[s:e], body_pose[s:e], transl[s:e], b)
            out.append(self._skin(self.v_template, self.shapedirs, self.posedirs, self.lbs_weights,
                                  b, pose_feature, A))
        return torch.cat(out, dim=0)


# ---------------------------------------------------------------------------------------
# Synthetic models (tests and benchmarks; not a human body)
# ---------------------------------------------------------------------------------------
def _family_parents(family: str) -> list[int]:
    parents = list(SMPL_PARENTS[:22])
    if family == "smpl":
        return list(SMPL_PARENTS)
    if family == "smplx":
        parents += [15, 15, 15]  # jaw, left eye, right eye
    for wrist in (20, 21):  # 5 fingers × 3 joints per hand
        for _ in range(5):
            parents += [wrist, len(parents), len(parents) + 1]
    return parents


def synthetic_model_arrays(
    family: str = "smpl",
    num_vertices: int = 200,
    num_shape: int = 10,
    nnz_weights: int = 4,
    joint_support: int = 8,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """A random but well-formed SMPL-family model (the fields of a model file).

    Rows of ``J_regressor`` sum to 1 over ``joint_support`` vertices; each vertex has
    ``nnz_weights`` non-zero skinning weights summing to 1; blend shapes are small.
    SMPL-X gets 300 shape + 100 expression columns when ``num_shape > 300`` is not asked.
    """
    rng = np.random.default_rng(seed)
    parents = _family_parents(family)
    J, V = len(parents), num_vertices
    joints = np.zeros((J, 3))
    for j in range(1, J):
        joints[j] = joints[parents[j]] + rng.normal(0, 0.1, 3)
    # Vertices scattered around an owner joint; as on a real body, a vertex is skinned to
    # its owner and the owner's tree neighbours, and a joint is regressed from nearby vertices.
    owner = rng.integers(0, J, V)
    v = joints[owner] + rng.normal(0, 0.05, (V, 3))
    children = [[c for c in range(J) if parents[c] == j] for j in range(J)]
    weights = np.zeros((V, J))
    for i in range(V):
        j = owner[i]
        near = [x for x in [parents[j]] + children[j] if x >= 0]
        extra = rng.choice(near, size=min(nnz_weights - 1, len(near)), replace=False) if near else []
        js = np.array([j, *extra], dtype=np.int64)
        w = rng.random(len(js)) + 0.05
        w[0] += 1.0  # the owner dominates
        weights[i, js] = w / w.sum()
    jreg = np.zeros((J, V))
    for j in range(J):
        own = np.flatnonzero(owner == j)
        pool = own if len(own) >= min(joint_support, V) else np.arange(V)
        ids = rng.choice(pool, size=min(joint_support, len(pool)), replace=False)
        w = rng.random(len(ids)) + 0.1
        jreg[j, ids] = w / w.sum()
    S = num_shape + (100 if family == "smplx" and num_shape == 300 else 0)
    f = rng.integers(0, V, (max(1, 2 * V), 3))
    return {
        "owner": owner,  # not a model field: the joint each vertex was placed around
        "v_template": v,
        "shapedirs": rng.normal(0, 0.01, (V, 3, S)),
        "posedirs": rng.normal(0, 0.002, (V, 3, (J - 1) * 9)),
        "J_regressor": jreg,
        "weights": weights,
        "kintree_table": np.stack([np.array([2**32 - 1] + parents[1:], np.int64), np.arange(J)]).astype(np.uint32),
        "f": f.astype(np.uint32),
    }
