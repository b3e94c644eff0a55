"""Smoothing the input camera over time (pre-processing before refinement).

E_V and E_A compare velocities and accelerations in each frame's camera. A camera estimate
jitters from frame to frame (SLAM noise; and a camera recovered in closed form from GVHMR's or
WHAM's world and in-camera roots inherits the noise of both network outputs), while a real
phone or tripod camera moves smoothly. To match smooth camera-space cues through a jittery
camera, the optimizer has to copy the camera's jitter into the world motion. Measured:

* real GVHMR demo 1 (camera-centre jitter 14.8 against the body's 6.4, 10 m/s³): world jitter
  6.4 → 7.0 after refinement with PVA-Net cues on the raw camera, 6.4 → 2.9 on the smoothed one;
* simulated TRAM-like walks (synthetic, not benchmark clips; SLAM-like camera with 0.05° and
  2 mm per-frame noise): jitter after refinement 19–33 on the raw camera, 5–15 smoothed, MPJAE
  1.9–3.3 → 1.5–3.1, WA-MPJPE unchanged.

Rotations are low-passed as quaternions (one hemisphere, renormalised) and camera centres
directly, with a Gaussian of ``sigma_frames`` (default 3 frames = 0.1 s at 30 fps, short
enough to keep a deliberate pan). A static camera is unchanged.

**Policy** (:func:`camera_smoothing_sigma`, ``--camera-smoothing auto``, the default): only a
camera *recovered* from the HMR's world and in-camera roots (GVHMR, WHAM; ``meta['camera'] ==
FROM_ROOTS``) is smoothed. A *given* camera (TRAM's ``camera.npy``, Human3R's ``cam2world``, an
npz with ``R_w2c``/``t_w2c``, a file passed with ``refine --camera``) is left bit-identical: an
accurate camera's real hand shake is also in the camera-space cues, and smoothing it away copies
the shake into the world motion (measured on a simulated hand-held walk with the exact camera:
FS 5.5 → 20.1 mm, WA-MPJPE 44.9 → 66.0 mm, issue #10). A number forces σ (0 = off).
"""
from __future__ import annotations

import numpy as np

from ..conventions import CAMERA_FROM_ROOTS, CAMERA_GIVEN, CAMERA_STATIC, camera_centres
from ..sequence import MotionSequence

# The labels of ``meta['camera']`` are conventions (readers set them without importing the optimizer).
FROM_ROOTS, GIVEN, STATIC = CAMERA_FROM_ROOTS, CAMERA_GIVEN, CAMERA_STATIC
CAMERA_SOURCES = (FROM_ROOTS, GIVEN, STATIC)
#: σ (frames) that ``auto`` applies to a camera recovered from roots.
AUTO_SIGMA_FRAMES = 3.0


def camera_source(seq: MotionSequence) -> str:
    """Where the sequence's camera came from: one of :data:`CAMERA_SOURCES`.

    ``meta['camera']`` as the reader set it; anything else (older npz files, hand-made
    sequences) counts as :data:`GIVEN`, so that ``auto`` never alters a camera of unknown origin.
    """
    c = seq.meta.get("camera")
    return c if c in CAMERA_SOURCES else GIVEN


def parse_camera_smoothing(value) -> "float | str":
    """``"auto"`` or a σ ≥ 0 in frames, from a CLI string or a number; ValueError otherwise."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "auto"):
        return "auto"
    try:
        sigma = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"camera smoothing must be 'auto' or a sigma in frames >= 0, got {value!r}") from None
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"camera smoothing must be 'auto' or a sigma in frames >= 0, got {value!r}")
    return sigma


def camera_smoothing_sigma(setting, seq: MotionSequence) -> float:
    """σ (frames) to apply to ``seq``'s camera under ``setting`` ("auto" or a number; 0 = off)."""
    setting = parse_camera_smoothing(setting)
    if setting == "auto":
        return AUTO_SIGMA_FRAMES if camera_source(seq) == FROM_ROOTS else 0.0
    return float(setting)


#: Settings of ``RefineConfig.camera.refine`` / ``refine --camera-refine``.
CAMERA_REFINE_SETTINGS = ("auto", "on", "off")


def camera_refine_active(setting, seq: MotionSequence) -> bool:
    """Whether the joint camera refinement runs for ``seq`` under ``setting``.

    "auto": only for a camera recovered from the HMR's roots (:data:`FROM_ROOTS`): such a camera is
    as smooth as the network's in-camera root and lacks the real hand shake that the camera-space
    cues (2D keypoints, PVA velocities) still hold, so the refinement may move it by a small
    per-frame translation ε_t (``RefineConfig.camera.refine_weight``). A given camera is trusted and
    comes back bit-identical. "on": any camera (not a static one's meaning: ε may make it shake);
    "off": never.
    """
    return camera_refine_decision(setting, seq)[0]


def camera_refine_decision(setting, seq: MotionSequence, min_travel_m: float = 0.0) -> tuple[bool, str | None]:
    """(refine?, why not) for ``seq`` under ``setting`` (see :func:`camera_refine_active`).

    Under "auto" a recovered camera whose centre stays within ``min_travel_m`` of its mean is a
    tripod: there is no hand shake to recover, so it is left alone and the second item says so
    (``RefineConfig.camera.min_travel_m``). "on" refines every camera.
    """
    key = str(setting).strip().lower() if setting is not None else "auto"
    if key in ("true", "1", "yes"):
        key = "on"
    if key in ("false", "0", "no", "none"):
        key = "off"
    if key not in CAMERA_REFINE_SETTINGS:
        raise ValueError(f"camera refinement must be one of {CAMERA_REFINE_SETTINGS}, got {setting!r}")
    if key != "auto":
        return key == "on", None
    if camera_source(seq) != FROM_ROOTS:
        return False, None
    C = camera_centres(np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64))
    travel = float(np.linalg.norm(C - C.mean(0), axis=-1).max())
    if travel < min_travel_m:
        return False, f"static camera (centre within {travel * 100:.1f} cm)"
    return True, None


def apply_camera_policy(seq: MotionSequence, setting="auto") -> tuple[MotionSequence, dict]:
    """(sequence, info) after the camera policy; info = ``{"camera_source", "camera_smoothing",
    "camera_smoothing_sigma_frames"}`` (σ actually applied, 0 = untouched).

    Under ``auto`` a given camera comes back as the same object (bit-identical).
    """
    sigma = camera_smoothing_sigma(setting, seq)
    info = {"camera_source": camera_source(seq), "camera_smoothing": str(parse_camera_smoothing(setting)),
            "camera_smoothing_sigma_frames": float(sigma)}
    if seq.meta.get("camera_file"):
        info["camera_file"] = str(seq.meta["camera_file"])
    if sigma <= 0:
        return seq, info
    return smooth_camera(seq, sigma), info


def policy_camera(seq: MotionSequence, setting="auto"):
    """``(R_w2c, t_w2c)`` the camera policy gives ``seq`` (world→OpenCV camera, m), or None where it leaves the
    camera as it is — the camera a camera-aware PVA-Net predicts its cues in (issue 27)."""
    sigma = camera_smoothing_sigma(setting, seq)
    if sigma <= 0 or seq.num_frames < 3:
        return None
    s = smooth_camera(seq, sigma)
    return s.R_w2c, s.t_w2c


def smooth_camera(seq: MotionSequence, sigma_frames: float = 3.0) -> MotionSequence:
    """The sequence with its world-to-camera extrinsics low-passed over time (σ in frames)."""
    if sigma_frames <= 0 or seq.num_frames < 3:
        return seq
    R = np.asarray(seq.R_w2c, np.float64)
    C = camera_centres(R, np.asarray(seq.t_w2c, np.float64))
    from scipy.ndimage import gaussian_filter1d  # lazy: scipy.spatial costs ~0.4 s of start-up, only smoothing needs it
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat()
    for i in range(1, len(q)):  # one hemisphere, so that averaging neighbours is meaningful
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    q = gaussian_filter1d(q, sigma_frames, axis=0, mode="nearest")
    Rs = Rotation.from_quat(q / np.linalg.norm(q, axis=-1, keepdims=True)).as_matrix()
    Cs = gaussian_filter1d(C, sigma_frames, axis=0, mode="nearest")
    ts = -np.einsum("tij,tj->ti", Rs, Cs)
    meta = {**seq.meta, "camera_smoothing_sigma_frames": float(sigma_frames)}
    return seq.replace(R_w2c=Rs.astype(seq.R_w2c.dtype), t_w2c=ts.astype(seq.t_w2c.dtype), meta=meta)
