"""A camera trajectory from another method, for ``refine --camera FILE``.

The paper evaluates GVHMR with TRAM's camera (Sec. 4.2): GVHMR's in-camera motion is kept and
its world motion is re-expressed in the world of TRAM's SLAM camera, whose metric scale may
disagree with the human's, which is where scale calibration acts. Here:

``world' = cam'^-1 ∘ cam ∘ world``

per frame: the input's world root is mapped into its own camera (``cam`` = the input's
world-to-camera), then out of the new camera (``cam'^-1`` = the file's camera-to-world). The
body pose, the in-camera root, the 2D keypoints and the intrinsics of the input are unchanged
(the in-camera motion and the keypoints were estimated with the input's intrinsics, so a K in
the file is reported, not used).

Accepted files:

* a TRAM ``camera.npy`` (a pickled dict read with the project's restricted unpickler):
  camera-to-world ``world_cam_R/T`` (gravity-aligned) when present, else ``pred_cam_R/T``
  (the first camera's world);
* an npz with world-to-camera ``R_w2c (N,3,3)``, ``t_w2c (N,3)`` metres, optional ``K``.

Frames: a file with as many cameras as the input has frames is used frame by frame; a longer
one (a whole video's cameras) is indexed by the input's video frame numbers
(``meta['frames']``). Anything else is refused with a message naming the file.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..core.errors import InputError
from ..core.geometry import incam_to_world, invert_rigid, world_to_incam
from ..sequence import MotionSequence


@dataclass
class CameraTrajectory:
    """World-to-camera extrinsics R_w2c (N,3,3), t_w2c (N,3) metres; K (3,3) px or None; where from."""

    R_w2c: np.ndarray
    t_w2c: np.ndarray
    K: Optional[np.ndarray]
    world: str
    source: str
    kind: str

    @property
    def num_frames(self) -> int:
        return int(self.R_w2c.shape[0])


def _finite(arr, path, name, shape, limit=None):
    """Numeric (never text or objects, :func:`~htd_refine.io.validate.as_array`), finite, of ``shape``; translations
    (``limit`` metres) within the readers' plausible range, so nothing overflows later under another file's name."""
    from .validate import as_array, check_max_abs

    a = as_array(arr, path, name)
    if a.ndim == 3 and len(shape) == 2 and a.shape[1:] in ((3, 1), (1, 3)):  # TRAM writes (N,3,1) or (N,1,3) too
        a = a.reshape(a.shape[0], 3)
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        raise InputError(
            f"{path}: field {name!r} must have shape {tuple('N' if s is None else s for s in shape)}, got {a.shape}"
        )
    if limit is not None:
        check_max_abs(a, path, name, limit, "m", per_row=True)
    return a


def _check_rotations(R, path, name):
    err = np.abs(np.einsum("nij,nkj->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > 1e-3) | (det < 0))
    if bad.size:
        raise InputError(f"{path}: field {name!r} is not a rotation at frames {bad[:10].tolist()}")


def load_camera_file(path) -> CameraTrajectory:
    """Read a TRAM ``camera.npy`` or an npz with ``R_w2c``/``t_w2c`` (see the module docstring)."""
    p = Path(path)
    if p.is_dir() and (p / "camera.npy").exists():
        p = p / "camera.npy"
    if not p.exists():
        raise InputError(f"{p}: no such camera file")
    suf = p.suffix.lower()
    if suf == ".npy":
        from .readers.tram import load_npy_dict

        cam = load_npy_dict(p, "TRAM camera file")
        if cam.get("world_cam_R") is not None:
            kR, kT, world = "world_cam_R", "world_cam_T", "gravity-aligned, y up (TRAM world_cam_R/T)"
        elif cam.get("pred_cam_R") is not None:
            kR, kT, world = "pred_cam_R", "pred_cam_T", "first camera (TRAM pred_cam_R/T), not gravity-aligned"
        else:
            raise InputError(f"{p}: missing field 'world_cam_R' (or 'pred_cam_R') of a TRAM camera file")
        if cam.get(kT) is None:
            raise InputError(f"{p}: missing field {kT!r}")
        from .validate import MAX_PIXELS, MAX_TRANSL_M

        Rc = _finite(cam[kR], p, kR, (None, 3, 3))
        tc = _finite(cam[kT], p, kT, (None, 3), limit=MAX_TRANSL_M)
        if Rc.shape[0] != tc.shape[0]:
            raise InputError(f"{p}: fields {kR!r}/{kT!r} have {Rc.shape[0]}/{tc.shape[0]} frames")
        _check_rotations(Rc, p, kR)
        R, t = invert_rigid(Rc, tc)
        K = None
        if cam.get("img_focal") is not None and cam.get("img_center") is not None:
            from .validate import as_array

            f, c = (as_array(cam[k], p, k).reshape(-1) for k in ("img_focal", "img_center"))
            if f.size < 1 or not 0 < f[0] < MAX_PIXELS:
                raise InputError(
                    f"{p}: field 'img_focal' must be one focal length in (0, {MAX_PIXELS:g}) px, got {f[:3].tolist()}"
                )
            if c.size < 2 or (np.abs(c[:2]) >= MAX_PIXELS).any():
                raise InputError(
                    f"{p}: field 'img_center' must hold two pixel coordinates (cx, cy), got {c[:3].tolist()}"
                )
            K = np.array([[f[0], 0, c[0]], [0, f[0], c[1]], [0, 0, 1]], np.float64)
        return CameraTrajectory(R, t, K, world, str(p), "tram")
    if suf == ".npz":
        try:
            with np.load(p, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except Exception as e:
            raise InputError(f"{p}: not a readable npz file ({e.__class__.__name__}: {e})") from None
        for k in ("R_w2c", "t_w2c"):
            if k not in data:
                raise InputError(
                    f"{p}: missing field {k!r} (a camera npz holds world-to-camera R_w2c, t_w2c, optional K)"
                )
        from .validate import MAX_TRANSL_M

        R = _finite(data["R_w2c"], p, "R_w2c", (None, 3, 3))
        t = _finite(data["t_w2c"], p, "t_w2c", (None, 3), limit=MAX_TRANSL_M)
        if R.shape[0] != t.shape[0]:
            raise InputError(f"{p}: fields 'R_w2c'/'t_w2c' have {R.shape[0]}/{t.shape[0]} frames")
        _check_rotations(R, p, "R_w2c")
        K = None
        if "K" in data:
            K = np.asarray(data["K"], np.float64)
            K = K[0] if K.ndim == 3 else K
            K = _finite(K, p, "K", (3, 3))
        return CameraTrajectory(R, t, K, "as written in the camera file", str(p), "npz")
    raise InputError(
        f"{p}: a camera file is a TRAM camera.npy or an npz with R_w2c/t_w2c, got {p.suffix or 'no suffix'!r}"
    )


def align_frames(cam: CameraTrajectory, seq: MotionSequence) -> tuple[np.ndarray, np.ndarray, str]:
    """(R_w2c (T,3,3), t_w2c (T,3), how) of the camera at each of the sequence's frames."""
    T = seq.num_frames
    if cam.num_frames == T:
        return cam.R_w2c, cam.t_w2c, "frame by frame"
    frames = seq.meta.get("frames")
    if frames is not None and len(frames) == T:
        fr = np.asarray(frames, np.int64)
        if fr.min() >= 0 and fr.max() < cam.num_frames:
            return cam.R_w2c[fr], cam.t_w2c[fr], f"video frames {int(fr[0])}..{int(fr[-1])}"
    raise InputError(
        f"{cam.source}: {cam.num_frames} cameras for an input of {T} frames"
        + ("" if frames is None else f" (video frames {int(np.min(frames))}..{int(np.max(frames))})")
    )


def rebase_on_camera(seq: MotionSequence, cam: CameraTrajectory, J0) -> MotionSequence:
    """The sequence re-expressed in ``cam``'s world (``world' = cam'^-1 ∘ cam ∘ world``).

    J0 (3,) m: rest pelvis of the body in use (the root rotates about it). The result carries
    ``meta['camera'] = "given"`` (so ``--camera-smoothing auto`` leaves it untouched),
    ``meta['camera_file']`` and a note.
    """
    from ..conventions import CAMERA_GIVEN as GIVEN

    R_new, t_new, how = align_frames(cam, seq)
    go_c, tr_c = world_to_incam(
        np.asarray(seq.global_orient, np.float64),
        np.asarray(seq.transl, np.float64),
        np.asarray(seq.R_w2c, np.float64),
        np.asarray(seq.t_w2c, np.float64),
        np.asarray(J0, np.float64),
    )
    go_w, tr_w = incam_to_world(go_c, tr_c, *invert_rigid(R_new, t_new), np.asarray(J0, np.float64))
    notes = list(seq.meta.get("notes") or [])
    notes.append(
        f"camera trajectory from {cam.source} ({cam.kind}, {how}); world motion re-expressed in its world "
        f"({cam.world}) through the input's in-camera motion"
    )
    if cam.K is not None and not np.allclose(cam.K, np.asarray(seq.K)[0], rtol=1e-3, atol=0.5):
        notes.append(
            f"{cam.source}: its intrinsics (fx {cam.K[0, 0]:.1f} px) differ from the input's "
            f"(fx {float(np.asarray(seq.K)[0, 0, 0]):.1f} px); the input's are kept "
            "(its in-camera motion and keypoints use them)"
        )
    meta = {
        **seq.meta,
        "camera": GIVEN,
        "camera_file": cam.source,
        "world": cam.world,
        "notes": notes,
        "camera_replaced": {"file": cam.source, "kind": cam.kind, "frames": how},
    }
    dt = seq.transl.dtype
    return seq.replace(
        global_orient=go_w.astype(seq.global_orient.dtype),
        transl=tr_w.astype(dt),
        R_w2c=R_new.astype(seq.R_w2c.dtype),
        t_w2c=t_new.astype(seq.t_w2c.dtype),
        meta=meta,
    )
