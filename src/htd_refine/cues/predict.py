"""Run PVA-Net (keypoint encoder) over a whole sequence: 2D detections -> :class:`Cues`.

Inputs are the sequence's COCO-17 detections ``kp2d (T,17,2)`` px with ``kp2d_conf (T,17)``
and intrinsics ``K (T,3,3)`` at ``fps``, and, for a model with the second input stream
(``config.init_feat_dim > 0``), the HMR initialization's camera-space COCO-17 joints
``init_joints_cam (T,17,3)`` m (:func:`predict_cues` computes them: body forward kinematics of
the sequence's world parameters, then ``R_w2c · J + t_w2c``).

**Frame rate.** The network runs at its training rate (``extra['fps']``, 30). Inputs at any
other rate are resampled to it (linear interpolation in time of keypoints, confidence,
intrinsics and init joints; a keypoint is missing at a resampled time if it is missing at
either neighbouring input frame), and the outputs are sampled back at the input frames: the
velocity, a backward difference, is read at ``(i − ½)/fps`` from the network's samples at
``(k − ½)/30``, the acceleration (a central difference) and the keypoints at ``i/fps``.
Velocities stay in m/s and accelerations in m/s² (they are physical rates, not per-frame
differences), so the optimizer's E_V and E_A compare like with like at any rate.

**Box.** One rule for training and inference: :func:`htd_refine.cues.boxes.bbox_from_keypoints`
on the detections (a detector's own ``bbx_xys`` is ignored; see that module).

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
* ``meta``: model path, config, window/stride, PCE reference ranges, box rule, rates.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from ..conventions import world_to_camera
from ..core.cue_gates import CUE_GATES
from ..core.errors import InputError
from .boxes import bbox_from_keypoints
from .calibration import MIN_CUE_CONF, conf_from_logstd  # noqa: F401 (re-exported)
from .calibration import uncertainty_outputs as _uncertainty
from .cues import Cues
from .features import camera_features, camera_induced_dynamics, init_features
from .pva import keypoints_to_pixels, load_model, make_keypoint_features
from .resample import _resample, _resample_missing, _resample_rotations  # noqa: F401 (re-exported)
from .windows import WINDOW_BATCH, run_model, window_starts  # noqa: F401 (re-exported)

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



def _checked_inputs(kp2d, kp2d_conf, K, fps, init_joints_cam, needs_init: bool, source: str, path: Path):
    """The inputs of :func:`predict_from_keypoints` checked (an :class:`InputError` naming ``source`` and the
    field): kp (T,17,2) and conf (T,17) float32, the missing mask (T,17), K (T,3,3) float32, fps, init or None."""
    kp = np.asarray(kp2d, np.float32)
    T = kp.shape[0]
    if kp.ndim != 3 or kp.shape[1:] != (17, 2):
        raise InputError(f"{source}: field 'kp2d' has shape {kp.shape}, expected (T,17,2)")
    if T < 3:
        raise InputError(f"{source}: PVA-Net needs at least 3 frames, got {T}")
    fps = float(fps)
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(f"{source}: field 'fps' must be a positive number, got {fps}")
    conf = np.ones((T, 17), np.float32) if kp2d_conf is None else np.asarray(kp2d_conf, np.float32).copy()
    if conf.shape != (T, 17):
        raise InputError(f"{source}: field 'kp2d_conf' has shape {conf.shape}, expected ({T},17)")
    missing = ~np.isfinite(kp).all(-1) | ~np.isfinite(conf)
    K = np.asarray(K, np.float32)
    K = np.broadcast_to(K, (T, 3, 3)).copy() if K.shape == (3, 3) else K
    if K.shape != (T, 3, 3):
        raise InputError(f"{source}: field 'K' has shape {K.shape}, expected (3,3) or ({T},3,3)")
    init = None
    if needs_init:
        if init_joints_cam is None:
            raise InputError(f"{source}: this PVA-Net model ({path.name}) takes the initialization's camera-space "
                             "joints as a second input; give the whole HMR sequence (refine / predict-pva on the "
                             "HMR output), not keypoints alone")
        init = np.asarray(init_joints_cam, np.float64)
        if init.shape != (T, 17, 3):
            raise InputError(f"{source}: init joints have shape {init.shape}, expected ({T},17,3)")
    return kp, conf, missing, K, fps, init


def _checked_camera(R_w2c, t_w2c, T: int, source: str, path: Path):
    """The camera of a camera-stream model checked: R (T,3,3), t (T,3) float64 (an :class:`InputError` naming
    ``source`` and the field when missing, mis-shaped or not finite)."""
    if R_w2c is None or t_w2c is None:
        raise InputError(f"{source}: this PVA-Net model ({path.name}) takes the camera's motion as an input; "
                         "give the sequence's camera (R_w2c, t_w2c), e.g. run it on the whole HMR sequence")
    R64 = np.asarray(R_w2c, np.float64)
    Rc = np.broadcast_to(R64, (T, 3, 3)).copy() if R64.ndim == 2 else R64
    tc = (
        np.broadcast_to(np.asarray(t_w2c, np.float64), (T, 3)).copy()
        if np.ndim(t_w2c) == 1
        else np.asarray(t_w2c, np.float64)
    )
    if Rc.shape != (T, 3, 3) or tc.shape != (T, 3):
        raise InputError(
            f"{source}: fields 'R_w2c' / 't_w2c' have shapes {Rc.shape} / {tc.shape}, expected ({T},3,3) / ({T},3)"
        )
    if not (np.isfinite(Rc).all() and np.isfinite(tc).all()):
        raise InputError(f"{source}: fields 'R_w2c' / 't_w2c' hold NaN/Inf")
    return Rc, tc


def _to_network_rate(kp, conf, missing, K, fps, init, Rc, tc, T, net_fps, resampled, source):
    """Inputs at ``fps`` resampled to the network's ``net_fps`` (or passed through); missing keypoints zeroed."""
    kp0 = np.where(missing[..., None], 0.0, kp).astype(np.float32)
    t_in = np.arange(T) / fps
    if resampled:
        t_net = np.arange(int(np.floor((T - 1) * net_fps / fps + 1e-6)) + 1) / net_fps
        if len(t_net) < 3:
            raise InputError(f"{source}: {T} frames at {fps:g} fps are too short for PVA-Net at {net_fps:g} fps")
        kp_n_in = _resample(np.where(missing[..., None], np.nan, kp0).astype(np.float64), t_in, t_net)
        miss_n = _resample_missing(missing, t_in, t_net) | ~np.isfinite(kp_n_in).all(-1)
        kp_net = np.where(miss_n[..., None], 0.0, kp_n_in).astype(np.float32)
        conf_net = np.where(miss_n, 0.0, _resample(np.where(missing, 0.0, conf), t_in, t_net)).astype(np.float32)
        K_net = _resample(K.astype(np.float64), t_in, t_net).astype(np.float32)
        init_net = None if init is None else _resample(init, t_in, t_net)
        R_net = None if Rc is None else _resample_rotations(Rc, t_in, t_net)
        t_cam_net = None if tc is None else _resample(tc, t_in, t_net)
    else:
        t_net, miss_n, kp_net, K_net, init_net = t_in, missing, kp0, K, init
        R_net, t_cam_net = Rc, tc
        conf_net = np.where(missing, 0.0, conf).astype(np.float32)
    return t_in, t_net, kp0, miss_n, kp_net, conf_net, K_net, init_net, R_net, t_cam_net


def _network_features(kp_net, miss_n, conf_net, K_net, init_net, R_net, t_cam_net, net_fps, stabilised, needs_cam,
                      source):
    """Keypoint box (centre, side px), keypoint features and the init / camera stream features at the network rate."""
    try:
        center, side = bbox_from_keypoints(np.where(miss_n[..., None], np.nan, kp_net), conf_net, net_fps)
    except ValueError as e:
        raise InputError(f"{source}: field 'kp2d': {e}") from None
    feat = make_keypoint_features(
        torch.from_numpy(kp_net)[None],
        torch.from_numpy(center)[None],
        torch.from_numpy(side)[None],
        torch.from_numpy(K_net)[None],
    )[0].numpy()
    if init_net is None:
        ifeat = None
    elif stabilised:
        ifeat = init_features(init_net, net_fps, R_net, t_cam_net)
    else:
        ifeat = init_features(init_net, net_fps)
    cfeat = camera_features(R_net, t_cam_net, init_net, net_fps) if needs_cam else None
    return center, side, feat, ifeat, cfeat


def _to_input_rate(vel, acc, kp_px, vconf, aconf, vstd, astd, t_in, t_net, T, fps, net_fps):
    """Network outputs back at the input frames (vel at half-frame times: see the module doc)."""
    Tn = len(t_net)
    vel = _resample(vel[1:].astype(np.float64), (np.arange(1, Tn) - 0.5) / net_fps, (np.arange(T) - 0.5) / fps)
    acc = _resample(acc[1:-1].astype(np.float64), np.arange(1, Tn - 1) / net_fps, t_in)
    kp_px = _resample(kp_px.astype(np.float64), t_net, t_in)
    vel, acc = vel.astype(np.float32), acc.astype(np.float32)
    if vconf is not None:
        vconf = _resample(
            vconf[1:].astype(np.float64), (np.arange(1, Tn) - 0.5) / net_fps, (np.arange(T) - 0.5) / fps
        ).astype(np.float32)
        aconf = _resample(aconf[1:-1].astype(np.float64), np.arange(1, Tn - 1) / net_fps, t_in).astype(np.float32)
    if vstd is not None:
        vstd = _resample(vstd[1:], (np.arange(1, Tn) - 0.5) / net_fps, (np.arange(T) - 0.5) / fps)
        astd = _resample(astd[1:-1], np.arange(1, Tn - 1) / net_fps, t_in)
    return vel, acc, kp_px, vconf, aconf, vstd, astd


def _cues_meta(source, path, model, extra, window, use_head, needs_init, fps, net_fps, resampled, needs_cam,
               stabilised, vconf) -> dict:
    """The ``meta`` of PVA-Net cues: model, window, rates, frames and units."""
    meta = {
        "source": f"PVA-Net on {source}",
        "kind": "pva",
        "model": str(path),
        "model_config": model.config.to_dict(),
        "window": window,
        "stride": max(1, window // 2),
        "bbox": "keypoints (htd_refine.cues.boxes)",
        "filled_conf": FILLED_CONF,
        "kp2d_from": "pva-net" if use_head else "input detections",
        "init_stream": bool(needs_init),
        "input_fps": fps,
        "network_fps": net_fps,
        "resampled": bool(resampled),
        "vel_range": extra.get("vel_range"),
        "acc_range": extra.get("acc_range"),
        "frame": "camera (OpenCV), per frame",
        "units": {"kp2d": "px", "vel": "m/s", "acc": "m/s^2"},
        "camera_stream": bool(needs_cam),
        "dyn_frame": "stabilised" if stabilised else "camera",
        "cue_conf": "uncertainty heads (inverse variance)" if vconf is not None else None,
    }
    return meta


def _output_keypoints(use_head, kp_px, kp0, conf, missing, model):
    """The output keypoints (px) and confidences: the network's refined ones, or the detections passed through."""
    if use_head:
        filled = conf < model.config.kp_conf_threshold
        conf_out = np.where(filled | missing, FILLED_CONF, conf).astype(np.float32)
    else:  # the model's keypoint head did not beat its input on validation: pass detections through
        kp_px, conf_out = kp0, np.where(missing, 0.0, conf).astype(np.float32)
    return kp_px, conf_out


def _zero_edges(vel, acc, vconf, aconf) -> None:
    """Zero (in place) the frames where a finite difference has no neighbour: vel[0], acc[0] and acc[-1]."""
    vel[0] = 0.0
    acc[0] = acc[-1] = 0.0
    if vconf is not None:
        vconf[0] = 0.0
        aconf[0] = aconf[-1] = 0.0


def predict_from_keypoints(
    kp2d,
    kp2d_conf,
    K,
    fps: float,
    model_path=None,
    device: str = "cpu",
    bbx_xys=None,
    source: str = "keypoints",
    use_kp_head: Optional[bool] = None,
    init_joints_cam=None,
    R_w2c=None,
    t_w2c=None,
    return_std: bool = False,
):
    """PVA-Net cues from detections kp2d (T,17,2) px, conf (T,17), K (3,3)|(T,3,3) px at ``fps``; see the module doc.

    ``init_joints_cam`` (T,17,3) m: the initialization's camera-space joints, required by a
    model with the second input stream (ignored by a keypoints-only model).
    ``R_w2c`` (T,3,3), ``t_w2c`` (T,3) m: the camera the motion is refined with (world-to-camera,
    OpenCV), required by a model with the camera stream (``config.cam_feat_dim > 0``, issue 27).
    A model with uncertainty heads also fills ``vel_conf`` / ``acc_conf`` (:func:`conf_from_logstd`);
    ``return_std`` then returns ``(cues, {"vel_std": (T,17,3) m/s, "acc_std": (T,17,3) m/s²})``, the
    predicted error std per joint-frame and axis (None values without uncertainty heads).
    ``bbx_xys`` is accepted for compatibility and ignored (one box rule, see the module doc).
    ``use_kp_head``: output the network's refined keypoints (True) or pass the detections
    through (False); None = the model's ``extra['use_kp_head']`` (default True).
    """
    path = resolve_model_path(model_path)
    model, extra = _load(path, device)
    needs_init = model.config.init_feat_dim > 0
    kp, conf, missing, K, fps, init = _checked_inputs(
        kp2d, kp2d_conf, K, fps, init_joints_cam, needs_init, source, path
    )
    T = kp.shape[0]
    needs_cam = getattr(model.config, "cam_feat_dim", 0) > 0
    stabilised = getattr(model.config, "dyn_frame", "camera") == "stabilised"
    Rc, tc = _checked_camera(R_w2c, t_w2c, T, source, path) if needs_cam else (None, None)
    # -- resample to the network's rate --------------------------------------------------
    net_fps = float(extra.get("fps", 30.0))
    resampled = abs(fps - net_fps) > 1e-3 * net_fps
    t_in, t_net, kp0, miss_n, kp_net, conf_net, K_net, init_net, R_net, t_cam_net = _to_network_rate(
        kp, conf, missing, K, fps, init, Rc, tc, T, net_fps, resampled, source
    )
    center, side, feat, ifeat, cfeat = _network_features(
        kp_net, miss_n, conf_net, K_net, init_net, R_net, t_cam_net, net_fps, stabilised, needs_cam, source
    )
    window = int(extra.get("window", 120))
    kp_n, vel, acc, lsv, lsa = run_model(
        model, feat, conf_net, window, device=device, init_feat=ifeat, cam_feat=cfeat, return_logstd=True
    )
    vi = ai = None
    if needs_cam or stabilised:
        vi, ai = camera_induced_dynamics(init_net, R_net, t_cam_net, net_fps)
    if stabilised:  # back to each frame's camera: add the camera's own share (cues.features)
        vel = (vel + vi).astype(np.float32)
        acc = (acc + ai).astype(np.float32)
    vconf, aconf, vstd, astd = _uncertainty(lsv, lsa, extra, model, return_std, (vi, ai), (R_net, t_cam_net, net_fps))
    use_head = bool(extra.get("use_kp_head", True)) if use_kp_head is None else bool(use_kp_head)
    kp_px = keypoints_to_pixels(torch.from_numpy(kp_n), torch.from_numpy(center), torch.from_numpy(side)).numpy()
    if resampled:  # back to the input frames (see the module doc for the half-frame shift of vel)
        vel, acc, kp_px, vconf, aconf, vstd, astd = _to_input_rate(
            vel, acc, kp_px, vconf, aconf, vstd, astd, t_in, t_net, T, fps, net_fps
        )
    kp_px, conf_out = _output_keypoints(use_head, kp_px, kp0, conf, missing, model)
    _zero_edges(vel, acc, vconf, aconf)
    meta = _cues_meta(
        source, path, model, extra, window, use_head, needs_init, fps, net_fps, resampled, needs_cam, stabilised,
        vconf,
    )
    cues = Cues(kp2d=kp_px.astype(np.float32), kp2d_conf=conf_out, vel=vel, acc=acc, vel_conf=vconf, acc_conf=aconf,
                fps=fps, meta=meta)
    return (cues, {"vel_std": vstd, "acc_std": astd}) if return_std else cues


def init_joints_from_sequence(seq, body=None) -> np.ndarray:
    """The sequence's own camera-space COCO-17 joints (T,17,3) m: FK of its world parameters, then R_w2c·J + t_w2c."""
    from ..body import make_body, pose_sequence

    body = body if body is not None else make_body("skeleton", family=seq.family)
    cw = pose_sequence(body, seq).coco17.detach().cpu().double().numpy()
    R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
    return world_to_camera(cw, R, t)


#: Settings of :func:`predict_cues`'s ``gate``.
GATES = CUE_GATES


def uses_camera(config) -> bool:
    """Whether a model reads the camera beyond the init stream's camera-space joints: a camera stream or
    stabilised dynamics (issue 27). Only such a model takes :func:`predict_cues`'s ``camera``."""
    return getattr(config, "cam_feat_dim", 0) > 0 or getattr(config, "dyn_frame", "camera") == "stabilised"


def predict_cues(seq, model_path=None, device: str = "cpu", body=None, camera=None, gate: str = "off") -> Cues:
    """PVA-Net cues for a :class:`~htd_refine.sequence.MotionSequence` with 2D keypoints.

    ``model_path`` None = the shipped model (:class:`FileNotFoundError` if none is shipped).
    ``body``: the body model that poses ``seq`` (for the second input stream; default the
    skeleton body of ``seq.family``).
    ``camera``: ``(R_w2c (T,3,3), t_w2c (T,3))``, world→OpenCV camera, metres — the camera the optimiser
    refines with (after its smoothing policy), or None for ``seq``'s own. Only a camera-aware model
    (:func:`uses_camera`) takes it, for its camera features, the camera share it adds back to stabilised
    dynamics and its init joints, so that the cues are camera-space in the very camera E_V / E_A use; a
    camera-frame model (the shipped one) reads ``seq``'s camera as it was trained to.
    ``gate`` (:mod:`htd_refine.cues.gate`): "off"; "camera": a camera-frame model's ``acc_conf`` times
    :func:`~htd_refine.cues.gate.camera_share_gate` of the share of the camera's acceleration its cue misses (1 on
    a tripod: bit-identical cues; a camera-aware model is left alone); "full-share": the same assuming it misses
    all of it (round 2); "all": also ``vel_conf`` / ``acc_conf`` times :func:`~htd_refine.cues.gate.keypoint_gate`
    (cues that explain the detections' motion worse than the init does weigh less), in the camera E_V / E_A use.
    """
    src = str(seq.meta.get("source", "sequence"))
    if gate not in GATES:
        raise ValueError(f"gate must be one of {GATES}, got {gate!r}")
    if seq.kp2d is None:
        raise InputError(f"{src}: no 2D keypoints (field 'kp2d'); PVA-Net needs COCO-17 detections")
    model, _ = _load(resolve_model_path(model_path), device)
    if camera is not None and uses_camera(model.config):
        R, t = (np.asarray(a, np.float64) for a in camera)
        if R.shape != (seq.num_frames, 3, 3) or t.shape != (seq.num_frames, 3):
            raise ValueError(f"{src}: camera for the cues must be (T,3,3), (T,3) with T = {seq.num_frames}, "
                             f"got {R.shape}, {t.shape}")
        seq = seq.replace(R_w2c=R.astype(seq.R_w2c.dtype), t_w2c=t.astype(seq.t_w2c.dtype))
    init = init_joints_from_sequence(seq, body) if model.config.init_feat_dim > 0 else None
    cues = predict_from_keypoints(
        seq.kp2d,
        seq.kp2d_conf,
        seq.K,
        seq.fps,
        model_path=model_path,
        device=device,
        source=src,
        init_joints_cam=init,
        R_w2c=seq.R_w2c,
        t_w2c=seq.t_w2c,
    )
    if gate == "off" or init is None:
        return cues
    from .gate import gate_cues

    X, cam = init, (seq.R_w2c, seq.t_w2c)
    if camera is not None and not uses_camera(model.config):  # the init joints in the optimiser's camera
        X = world_to_camera(np.einsum("tji,tnj->tni", np.asarray(seq.R_w2c, np.float64),
                                      init - np.asarray(seq.t_w2c, np.float64)[:, None]), *camera)
        cam = camera
    return gate_cues(cues, gate, X, *cam, seq.fps, kp2d=seq.kp2d, kp2d_conf=seq.kp2d_conf, K=seq.K,
                     camera_aware=uses_camera(model.config))


__all__ = [
    "predict_cues",
    "uses_camera",
    "predict_from_keypoints",
    "conf_from_logstd",
    "MIN_CUE_CONF",
    "init_joints_from_sequence",
    "run_model",
    "window_starts",
    "shipped_model_path",
    "resolve_model_path",
    "FILLED_CONF",
]
