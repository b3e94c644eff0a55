"""Run PVA-Net (keypoint encoder) over a whole sequence: 2D detections -> :class:`Cues`.

Inputs are the sequence's COCO-17 detections ``kp2d (T,17,2)`` px with ``kp2d_conf (T,17)``
and intrinsics ``K (T,3,3)``. The bounding box is ``seq.meta['bbx_xys']`` (GVHMR's
(cx, cy, size) px) when present, else built from the keypoints exactly as in training
(:func:`htd_refine.cues.pva_data.bbox_from_keypoints`).

The network was trained on windows of ``extra['window']`` frames. RoPE extrapolates, but the
model is run on windows of that length, overlapping by half, and the overlaps are blended
with triangular weights (a window's edge frames see only one side of their context, so they
count least). Sequences shorter than one window run as one piece.

Output :class:`Cues`:

* ``kp2d (T,17,2)``: refined keypoints, full-image px — or the input detections unchanged
  when the model says ``extra['use_kp_head'] = False`` (set when its keypoint head did not
  beat its input on validation; ``meta['kp2d_from']`` tells which).
* ``kp2d_conf (T,17)``: the input confidence where the detection was used; joints the
  network filled in (input confidence below the model's masking threshold, i.e. treated as
  occluded) get :data:`FILLED_CONF` = 0.5: the network's guess is better than the detection,
  but still a guess, so the optimizer should trust it less than a good detection.
* ``vel (T,17,3)`` m/s and ``acc (T,17,3)`` m/s², each frame's own camera frame (OpenCV),
  frame 0 (vel) and frames 0, T-1 (acc) zeroed (undefined).
* ``meta``: model path, config, window/stride, PCE reference ranges, bbox source.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ..io.npz import InputError
from .cues import Cues
from .pva import keypoints_to_pixels, load_model, make_keypoint_features
from .pva_data import bbox_from_keypoints

SHIPPED_MODEL = "pva_keypoint.pt"
#: Confidence given to keypoints the network filled in (see module docstring).
FILLED_CONF = 0.5


def shipped_model_path() -> Path:
    """Path of the model shipped in ``htd_refine/cues/weights/`` (may not exist)."""
    return Path(str(resources.files("htd_refine.cues").joinpath("weights", SHIPPED_MODEL)))


def resolve_model_path(model_path=None) -> Path:
    p = Path(model_path) if model_path is not None else shipped_model_path()
    if not p.exists():
        if model_path is None:
            raise FileNotFoundError(f"no PVA-Net weights are shipped yet ({p} is missing); train one with "
                                    "`htd-refine train-pva --mocap DIR --out MODEL.pt` and pass --pva-model MODEL.pt")
        raise FileNotFoundError(f"{p}: PVA-Net model file not found")
    return p


_CACHE: dict = {}


def _load(path: Path, device: str):
    key = (str(path.resolve()), path.stat().st_mtime_ns, str(device))
    if key not in _CACHE:
        model, extra = load_model(path, map_location=device)
        if model.is_image_model:
            raise ValueError(f"{path}: an image (ViTPose) PVA-Net; predict_cues runs keypoint models only")
        _CACHE.clear()
        _CACHE[key] = (model, extra)
    return _CACHE[key]


def window_starts(T: int, window: int, stride: int) -> list[int]:
    """Start frames of overlapping windows covering 0..T-1 (the last one ends at T)."""
    if T <= window:
        return [0]
    starts = list(range(0, T - window + 1, stride))
    if starts[-1] != T - window:
        starts.append(T - window)
    return starts


def _blend_weights(n: int) -> np.ndarray:
    return np.minimum(np.arange(1, n + 1), np.arange(n, 0, -1)).astype(np.float64)


@torch.no_grad()
def run_model(model, kp_feat: np.ndarray, kp_conf: np.ndarray, window: int, stride: Optional[int] = None,
              device: str = "cpu") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sliding-window inference. kp_feat (T,17,F), kp_conf (T,17) -> kp2d_norm (T,17,2), vel, acc (T,17,3) physical."""
    T = kp_feat.shape[0]
    stride = stride or max(1, window // 2)
    acc_kp = np.zeros((T, 17, 2))
    acc_v = np.zeros((T, 17, 3))
    acc_a = np.zeros((T, 17, 3))
    wsum = np.zeros((3, T))  # blend weights of kp / vel / acc
    model.eval()
    for s in window_starts(T, window, stride):
        e = min(T, s + window)
        b = {"kp_feat": torch.from_numpy(kp_feat[None, s:e]).float().to(device),
             "kp_conf": torch.from_numpy(kp_conf[None, s:e]).float().to(device)}
        out = model.denormalize(model(b))
        w = _blend_weights(e - s)
        # A window's first frame has no velocity, its first/last no acceleration: let a
        # neighbouring window that covers those frames decide them.
        wv, wa = w.copy(), w.copy()
        if s > 0:
            wv[0] = wa[0] = 1e-6
        if e < T:
            wa[-1] = 1e-6
        acc_kp[s:e] += out.kp2d[0].double().cpu().numpy() * w[:, None, None]
        acc_v[s:e] += out.vel[0].double().cpu().numpy() * wv[:, None, None]
        acc_a[s:e] += out.acc[0].double().cpu().numpy() * wa[:, None, None]
        wsum[:, s:e] += np.stack((w, wv, wa))
    return ((acc_kp / wsum[0, :, None, None]).astype(np.float32), (acc_v / wsum[1, :, None, None]).astype(np.float32),
            (acc_a / wsum[2, :, None, None]).astype(np.float32))


def predict_from_keypoints(kp2d, kp2d_conf, K, fps: float, model_path=None, device: str = "cpu", bbx_xys=None,
                           source: str = "keypoints", use_kp_head: Optional[bool] = None) -> Cues:
    """PVA-Net cues from detections kp2d (T,17,2) px, conf (T,17), K (3,3)|(T,3,3) px; see the module doc.

    ``use_kp_head``: output the network's refined keypoints (True) or pass the detections
    through (False); None = the model's ``extra['use_kp_head']`` (default True).
    """
    path = resolve_model_path(model_path)
    model, extra = _load(path, device)
    kp = np.asarray(kp2d, np.float32)
    T = kp.shape[0]
    if kp.shape != (T, 17, 2):
        raise InputError(f"{source}: field 'kp2d' has shape {kp.shape}, expected (T,17,2)")
    if T < 3:
        raise InputError(f"{source}: PVA-Net needs at least 3 frames, got {T}")
    conf = np.ones((T, 17), np.float32) if kp2d_conf is None else np.asarray(kp2d_conf, np.float32).copy()
    missing = ~np.isfinite(kp).all(-1)
    conf[missing] = 0.0
    kp = np.where(missing[..., None], 0.0, kp).astype(np.float32)
    K = np.asarray(K, np.float32)
    K = np.broadcast_to(K, (T, 3, 3)).copy() if K.shape == (3, 3) else K
    if K.shape != (T, 3, 3):
        raise InputError(f"{source}: field 'K' has shape {K.shape}, expected (3,3) or ({T},3,3)")
    if bbx_xys is not None:
        b = np.asarray(bbx_xys, np.float32)
        if b.shape != (T, 3):
            raise InputError(f"{source}: 'bbx_xys' has shape {b.shape}, expected ({T},3) (cx, cy, size px)")
        center, side, bsrc = b[:, :2], b[:, 2], "bbx_xys"
    else:
        try:
            center, side = bbox_from_keypoints(np.where(missing[..., None], np.nan, kp), conf)
        except ValueError as e:
            raise InputError(f"{source}: field 'kp2d': {e}") from None
        bsrc = "keypoints"
    feat = make_keypoint_features(torch.from_numpy(kp)[None], torch.from_numpy(center)[None],
                                  torch.from_numpy(side)[None], torch.from_numpy(K)[None])[0].numpy()
    window = int(extra.get("window", 120))
    kp_n, vel, acc = run_model(model, feat, conf, window, device=device)
    use_head = bool(extra.get("use_kp_head", True)) if use_kp_head is None else bool(use_kp_head)
    if use_head:
        kp_px = keypoints_to_pixels(torch.from_numpy(kp_n), torch.from_numpy(center), torch.from_numpy(side)).numpy()
        filled = conf < model.config.kp_conf_threshold
        conf_out = np.where(filled, FILLED_CONF, conf).astype(np.float32)
    else:  # the model's keypoint head did not beat its input on validation: pass detections through
        kp_px, conf_out = kp, conf.astype(np.float32)
    vel[0] = 0.0
    acc[0] = acc[-1] = 0.0
    meta = {
        "source": f"PVA-Net on {source}", "kind": "pva", "model": str(path), "model_config": model.config.to_dict(),
        "window": window, "stride": max(1, window // 2), "bbox": bsrc, "filled_conf": FILLED_CONF,
        "kp2d_from": "pva-net" if use_head else "input detections",
        "vel_range": extra.get("vel_range"), "acc_range": extra.get("acc_range"),
        "frame": "camera (OpenCV), per frame", "units": {"kp2d": "px", "vel": "m/s", "acc": "m/s^2"},
    }
    return Cues(kp2d=kp_px.astype(np.float32), kp2d_conf=conf_out, vel=vel, acc=acc, fps=float(fps), meta=meta)


def predict_cues(seq, model_path=None, device: str = "cpu") -> Cues:
    """PVA-Net cues for a :class:`~htd_refine.sequence.MotionSequence` with 2D keypoints.

    ``model_path`` None = the shipped model (:class:`FileNotFoundError` if none is shipped).
    """
    src = str(seq.meta.get("source", "sequence"))
    if seq.kp2d is None:
        raise InputError(f"{src}: no 2D keypoints (field 'kp2d'); PVA-Net needs COCO-17 detections")
    bbx = seq.meta.get("bbx_xys") if isinstance(seq.meta, dict) else None
    if bbx is not None and np.asarray(bbx).shape != (seq.num_frames, 3):
        bbx = None  # e.g. a cropped/gap-filled sequence whose boxes no longer line up
    return predict_from_keypoints(seq.kp2d, seq.kp2d_conf, seq.K, seq.fps, model_path=model_path, device=device,
                                  bbx_xys=bbx, source=src)


__all__ = ["predict_cues", "predict_from_keypoints", "run_model", "window_starts", "shipped_model_path",
           "resolve_model_path", "FILLED_CONF"]
