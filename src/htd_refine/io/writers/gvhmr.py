"""Write refined motion back in the formats of GVHMR and WHAM, so it drops into their tooling.

GVHMR: ``hmr4d_results.pt`` (``torch.save`` of a dict of tensors). ``smpl_params_global``
gets the refined world parameters with the original's keys, shapes and dtypes
(``body_pose (T,63)``, ``betas (T,10)``, ``global_orient (T,3)``, ``transl (T,3)``, float32).
``smpl_params_incam`` is recomputed from the refined world motion and the sequence's
camera (``update_incam=True``), so that GVHMR's in-camera overlay shows the refined motion;
for an unrefined sequence this gives back the original in-camera parameters exactly.
Every other key of ``template`` (``K_fullimg``, ``net_outputs``, ...) is copied unchanged.

WHAM: a ``wham_output.pkl``-like dict ``{track: {pose, trans, pose_world, trans_world,
betas, frame_ids, ...}}``, written with plain ``pickle`` of NumPy arrays (``joblib.load``
reads it). ``pose_world``/``trans_world`` are the refined world parameters, ``pose``/``trans``
the refined motion in the camera; other per-frame fields of the template that no longer
match the frames (``verts``) are dropped.

Both are written to a temporary file beside the target and renamed over it.
"""
from __future__ import annotations

import copy
import pickle
from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...core.errors import InputError
from ...core.geometry import world_to_incam
from ..atomic import atomic_path

GVHMR_KEYS = ("body_pose", "betas", "global_orient", "transl")


def model_betas(seq) -> np.ndarray:
    """The SMPL-family shape coefficients to write: the input's own (``meta['source_betas']``) when htd-refine
    estimated the open body's shape in their place, else the sequence's, else zeros(10)."""
    b = seq.meta.get("source_betas") if seq.meta.get("source_betas") is not None else seq.betas
    return np.zeros(10, np.float32) if b is None else np.asarray(b, np.float32).reshape(-1)


def _incam(seq, body):
    J0 = rest_pelvis(default_body(seq.family, body), seq.betas)
    return world_to_incam(seq.global_orient, seq.transl, seq.R_w2c, seq.t_w2c, J0)


def gvhmr_dict(seq, template=None, *, body=None, update_incam: bool = True) -> dict:
    """The dict that :func:`write_gvhmr` saves (tensors)."""
    import torch

    from ..probe import load_torch

    if seq.family != "smplx" or seq.body_pose.shape[1] != 63:
        raise InputError(f"{seq.meta.get('source', 'input')}: field 'family' is {seq.family} (body_pose "
                         f"{seq.body_pose.shape[1]} values/frame); GVHMR files hold SMPL-X parameters (63)")
    T = seq.num_frames
    out = {}
    if template is not None:
        out = load_torch(template, "GVHMR template")
        if not isinstance(out, dict):
            raise InputError(f"{template}: not a GVHMR result dict")
        out = copy.copy(out)  # shallow: untouched entries are shared, replaced ones are new
        tg = out.get("smpl_params_global")
        if not isinstance(tg, dict) or "transl" not in tg or not hasattr(tg["transl"], "shape"):
            raise InputError(f"{template}: missing field 'smpl_params_global.transl' (not a GVHMR result file)")
        if tg["transl"].shape[0] != T:
            raise InputError(f"{template}: field 'smpl_params_global.transl' has {int(tg['transl'].shape[0])} frames, "
                             f"the sequence {T} (a segment was taken); write without a template")
    betas = model_betas(seq)

    def params(go, tr, key):
        ref = out.get(key) if isinstance(out.get(key), dict) else {}
        vals = {"body_pose": seq.body_pose, "betas": np.broadcast_to(betas, (T, betas.size)),
                "global_orient": go, "transl": tr}
        d = dict(ref)
        for k in GVHMR_KEYS:
            like = ref.get(k)
            # the template's float precision is kept; an integer or bool field would zero or binarize the values
            dtype = like.dtype if isinstance(like, torch.Tensor) and like.is_floating_point() else torch.float32
            v = torch.as_tensor(np.ascontiguousarray(vals[k], dtype=np.float64)).to(dtype)
            if isinstance(like, torch.Tensor) and k == "betas" and like.shape[-1] != v.shape[-1]:
                v = like.clone()  # keep the original shape space if ours differs
            d[k] = v
        return d

    out["smpl_params_global"] = params(seq.global_orient, seq.transl, "smpl_params_global")
    if update_incam or "smpl_params_incam" not in out:
        go_c, tr_c = _incam(seq, body)
        out["smpl_params_incam"] = params(go_c, tr_c, "smpl_params_incam")
    if "K_fullimg" not in out:
        out["K_fullimg"] = torch.as_tensor(np.asarray(seq.K, np.float32))
    return out


def write_gvhmr(path, seq, template=None, *, body=None, update_incam: bool = True) -> Path:
    """Write ``seq`` as a GVHMR ``hmr4d_results.pt`` that replaces the original (``template``) in GVHMR tooling."""
    import torch

    data = gvhmr_dict(seq, template, body=body, update_incam=update_incam)
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(data, tmp)
    return Path(path)


def wham_dict(seq, template=None, *, track=None, body=None) -> dict:
    """The dict that :func:`write_wham` saves."""
    from ..readers.wham import load_wham_pickle

    if seq.body_pose.shape[1] != 69:
        raise InputError(
            f"{seq.meta.get('source', 'input')}: field 'body_pose' has {seq.body_pose.shape[1]} values/frame "
            f"(family {seq.family}); WHAM files hold SMPL parameters (69)"
        )
    out = {} if template is None else dict(load_wham_pickle(template))
    if track is None:
        track = seq.meta.get("track", 0) if seq.meta.get("format") == "wham" else 0
    key = next((k for k in out if str(k) == str(track)), track)
    if key in out and not isinstance(out[key], dict):
        raise InputError(
            f"{template}: track {key!r} is a {type(out[key]).__name__}, expected a dict of arrays (not a WHAM output)"
        )
    T = seq.num_frames
    frames = np.asarray(seq.meta.get("frames", np.arange(T))).reshape(-1)
    if frames.size != T:
        frames = np.arange(T)
    go_c, tr_c = _incam(seq, body)
    d = dict(out.get(key, {}))
    old_n = len(np.asarray(d.get("frame_ids", []))) if d else T
    same = old_n == T and np.array_equal(np.asarray(d.get("frame_ids", frames)).reshape(-1), frames)
    if not same:  # per-frame fields we do not recompute would no longer line up
        d = {k: v for k, v in d.items() if not (isinstance(v, np.ndarray) and v.ndim and v.shape[0] == old_n)}
    f32 = lambda a: np.ascontiguousarray(np.asarray(a, np.float32))  # noqa: E731
    betas = model_betas(seq)
    d.update(
        pose=f32(np.concatenate([go_c, seq.body_pose], 1)),
        trans=f32(tr_c),
        pose_world=f32(np.concatenate([seq.global_orient, seq.body_pose], 1)),
        trans_world=f32(seq.transl),
        betas=f32(np.broadcast_to(betas, (T, betas.size))),
        frame_ids=frames.astype(np.int64),
    )
    out[key] = d
    return out


def write_wham(path, seq, template=None, *, track=None, body=None) -> Path:
    """Write ``seq`` as a ``wham_output.pkl``-like file (plain pickle of NumPy arrays)."""
    data = wham_dict(seq, template, track=track, body=body)
    with atomic_path(path, suffix=".pkl") as tmp:
        with open(tmp, "wb") as fh:
            pickle.dump(data, fh, protocol=4)
    return Path(path)
