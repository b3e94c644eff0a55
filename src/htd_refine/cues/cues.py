"""The cues that drive refinement: 2D keypoints, camera-space 3D velocities and accelerations.

These are PVA-Net's three outputs (paper Sec. 3.2), or any stand-in for them. Joints are
COCO-17 (:data:`htd_refine.conventions.COCO17_NAMES`). Units and frames:

* ``kp2d (T,17,2)``: full-image pixels; ``kp2d_conf (T,17)`` in [0,1].
* ``vel (T,17,3)``: ``V_c^t = (J_c^t − J_c^{t−1}) · fps`` in m/s, where ``J_c^t`` are the joints
  in frame t's own camera (OpenCV) frame (paper eq. 3). Frame 0 has no value and is ignored.
* ``acc (T,17,3)``: ``A_c^t = (J_c^{t+1} − 2 J_c^t + J_c^{t−1}) · fps²`` in m/s² (eq. 4); frames
  0 and T−1 are ignored.
* ``vel_conf``, ``acc_conf (T,17)``: optional per-joint weights in [0,1] (None = all ones).

Invalid frames may hold anything finite (writers put zeros) or NaN; readers zero them.

Cue npz files hold the same field names (``fps`` a scalar); every field is optional.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional, Union

import numpy as np

from ..core.errors import InputError
from ..io.atomic import save_npz
from ..io.npz import open_npz

NUM_KP = 17
ARRAY_FIELDS = ("kp2d", "kp2d_conf", "vel", "vel_conf", "acc", "acc_conf")


@dataclass
class Cues:
    """Refinement cues for one person over T frames (see the module docstring for units)."""

    kp2d: Optional[np.ndarray] = None
    kp2d_conf: Optional[np.ndarray] = None
    vel: Optional[np.ndarray] = None
    acc: Optional[np.ndarray] = None
    vel_conf: Optional[np.ndarray] = None
    acc_conf: Optional[np.ndarray] = None
    fps: Optional[float] = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        # A mistake in code that builds cues should fail here, not deep in the optimizer.
        self.validate(self.meta.get("source", "cues"))

    @property
    def num_frames(self) -> Optional[int]:
        for name in ("kp2d", "vel", "acc"):
            v = getattr(self, name)
            if v is not None:
                return int(v.shape[0])
        return None

    @property
    def has_vel(self) -> bool:
        return self.vel is not None

    @property
    def has_acc(self) -> bool:
        return self.acc is not None

    def replace(self, **changes) -> "Cues":
        return replace(self, **changes)

    def validate(self, where: str = "cues") -> None:
        """Check shapes and values, zero the invalid frames; raise :class:`InputError` naming ``where`` and the
        field."""
        T = self.num_frames
        shapes = {
            "kp2d": (NUM_KP, 2),
            "kp2d_conf": (NUM_KP,),
            "vel": (NUM_KP, 3),
            "vel_conf": (NUM_KP,),
            "acc": (NUM_KP, 3),
            "acc_conf": (NUM_KP,),
        }
        for name, tail in shapes.items():
            v = getattr(self, name)
            if v is None:
                continue
            v = np.asarray(v, dtype=np.float32)
            if v.shape != (T, *tail):
                raise InputError(f"{where}: field {name!r} has shape {v.shape}, expected {(T, *tail)}")
            # Frames without a defined value (vel: 0; acc: 0 and T-1) may be NaN; others may not.
            invalid = {"vel": [0], "vel_conf": [0], "acc": [0, T - 1], "acc_conf": [0, T - 1]}.get(name, [])
            if invalid:
                v = v.copy()
                v[invalid] = 0.0
            if not np.isfinite(v).all():
                bad = np.flatnonzero(~np.isfinite(v.reshape(T, -1)).all(-1))
                raise InputError(f"{where}: field {name!r} has NaN/Inf at frames {bad[:10].tolist()}")
            if name.endswith("conf") and ((v < 0).any() or (v > 1.0 + 1e-6).any()):
                raise InputError(f"{where}: field {name!r} must lie in [0, 1], got [{v.min():.3g}, {v.max():.3g}]")
            setattr(self, name, v)
        for conf, base in (("kp2d_conf", "kp2d"), ("vel_conf", "vel"), ("acc_conf", "acc")):
            if getattr(self, conf) is not None and getattr(self, base) is None:
                raise InputError(f"{where}: field {conf!r} given without {base!r}")
        if self.kp2d is not None and self.kp2d_conf is None:
            self.kp2d_conf = np.ones(self.kp2d.shape[:2], np.float32)
        if self.fps is not None:
            try:
                self.fps = float(self.fps)
            except (TypeError, ValueError):
                raise InputError(f"{where}: field 'fps' is not a number ({self.fps!r})") from None
            if not np.isfinite(self.fps) or self.fps <= 0:
                raise InputError(f"{where}: field 'fps' must be positive, got {self.fps}")

    def check_against(self, num_frames: int, fps: float, where: Optional[str] = None) -> None:
        """Raise :class:`InputError` unless the cues fit a sequence of ``num_frames`` frames at ``fps``."""
        where = where or self.meta.get("source", "cues")
        T = self.num_frames
        if T is not None and T != num_frames:
            raise InputError(f"{where}: cues have {T} frames, the sequence has {num_frames}")
        if self.fps is not None and abs(self.fps - fps) > 1e-3 * fps:
            raise InputError(
                f"{where}: field 'fps' is {self.fps:g}, the sequence runs at {fps:g} fps "
                "(velocities and accelerations are per second of that frame rate)"
            )


def load_cues_npz(path: Union[str, Path]) -> Cues:
    """Read and validate a cues npz (fields as in :class:`Cues`, all optional)."""
    # Loader validation (htd_refine.io.validate, the checks every input goes through): numbers only
    # (no text/bytes/objects), finite where defined, pixels and speeds in plausible ranges, fps in (0, 1000].
    from ..io.npz import npz_get
    from ..io.validate import MAX_PIXELS, MAX_TRANSL_M, as_array, check_fps, check_max_abs, check_min_frames

    path = Path(path)
    with open_npz(path) as data:
        arrays = {}
        for name in ARRAY_FIELDS:
            if name in data:
                raw = npz_get(data, path, name)
                if raw.dtype.kind not in "biuf":
                    raise InputError(f"{path}: field {name!r} is not numeric (dtype {raw.dtype})")
                # vel/acc may be NaN at their undefined first/last frames: Cues.validate checks the rest
                with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32 -> inf, refused below
                    arr = (
                        raw.astype(np.float32)
                        if name in ("vel", "acc", "vel_conf", "acc_conf")
                        else as_array(raw, path, name, dtype=np.float32)
                    )
                if arr.ndim == 0:
                    raise InputError(f"{path}: field {name!r} is a scalar, expected per-frame values")
                limit, unit = (MAX_PIXELS, "px") if name == "kp2d" else (MAX_TRANSL_M, "m/s or m/s^2")
                if not name.endswith("conf"):
                    check_max_abs(np.nan_to_num(arr), path, name, limit, unit)
                arrays[name] = arr
        if not any(k in arrays for k in ("kp2d", "vel", "acc")):
            raise InputError(f"{path}: no cue fields; expected at least one of 'kp2d', 'vel', 'acc'")
        fps = None
        if "fps" in data:
            fps = check_fps(as_array(npz_get(data, path, "fps"), path, "fps"), path)
        lengths = {k: int(v.shape[0]) for k, v in arrays.items() if v.ndim >= 1}
        if len(set(lengths.values())) > 1:
            raise InputError(f"{path}: fields disagree on the number of frames: {lengths}")
        check_min_frames(next(iter(lengths.values())), path, next(iter(lengths)))
    return Cues(**arrays, fps=fps, meta={"source": str(path)})


def save_cues_npz(path: Union[str, Path], cues: Cues) -> Path:
    """Write cues atomically (absent fields are left out)."""
    arrays = {name: getattr(cues, name) for name in ARRAY_FIELDS if getattr(cues, name) is not None}
    if cues.fps is not None:
        arrays["fps"] = np.float64(cues.fps)
    return save_npz(path, **arrays)


def cues_from_sequence(seq) -> Cues:
    """The HMR's own 2D keypoints as the only cue (the paper's "w/o vel & acc" variant)."""
    kp = None if seq.kp2d is None else np.asarray(seq.kp2d, np.float32)
    conf = None if seq.kp2d_conf is None or kp is None else np.asarray(seq.kp2d_conf, np.float32)
    return Cues(
        kp2d=kp,
        kp2d_conf=conf,
        fps=float(seq.fps),
        meta={"source": f"{seq.meta.get('source', 'sequence')} (kp2d)", "kind": "kp2d"},
    )


def cues_from_joints_cam(coco17_cam, K, fps: float) -> Cues:
    """Exact cues from camera-space COCO-17 joints (T,17,3) m and intrinsics (T,3,3)|(3,3) px.

    Each frame's joints are in that frame's camera; velocities/accelerations follow
    :func:`htd_refine.conventions.velocity` / ``acceleration`` with invalid frames zeroed.
    Used by tests, the demo and the benchmark (as if PVA-Net were perfect).
    """
    import torch

    from ..conventions import acceleration, project, velocity

    J = torch.as_tensor(np.asarray(coco17_cam), dtype=torch.float64)
    if J.dim() != 3 or J.shape[1:] != (NUM_KP, 3):
        raise ValueError(f"coco17_cam must be (T,17,3), got {tuple(J.shape)}")
    T = J.shape[0]
    Kt = torch.as_tensor(np.asarray(K), dtype=torch.float64)
    kp = project(J, Kt)
    vel = torch.zeros_like(J)
    acc = torch.zeros_like(J)
    if T >= 2:
        vel[1:] = velocity(J, fps)
    if T >= 3:
        acc[1:-1] = acceleration(J, fps)
    f32 = lambda x: x.numpy().astype(np.float32)  # noqa: E731
    return Cues(
        kp2d=f32(kp),
        kp2d_conf=np.ones((T, NUM_KP), np.float32),
        vel=f32(vel),
        acc=f32(acc),
        fps=float(fps),
        meta={"source": "exact cues from camera-space joints", "kind": "exact"},
    )
