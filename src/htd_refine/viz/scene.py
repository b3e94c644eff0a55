"""What the renderers draw, computed once for all frames: posed points, contacts, cameras.

A :class:`Motion` holds one person's version of the motion (e.g. the HMR initialization or
the refinement) as plain NumPy arrays in the world frame of
:mod:`htd_refine.conventions` (y up, metres), plus the camera that filmed it and the video
frame of each of its frames. Drawing code never calls the body model.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from ..conventions import SMPL_PARENTS, camera_centres, project, world_to_camera

#: Default colours (RGB): clearly different hues that stay apart for colour-blind viewers
#: (orange vs. blue) and on top of most video.
COLOURS = {
    "init": (255, 136, 34),
    "refined": (40, 160, 255),
    "gt": (90, 220, 110),
    "keypoints": (170, 255, 60),
    "contact": (255, 230, 40),
}

#: Bones drawn as capsules: (joint a, joint b, radius in metres). SMPL joint order; the hand
#: joints (22, 23) are kept short. Two extra bars (hips, shoulders) give the torso width.
BONES: tuple[tuple[int, int, float], ...] = tuple(
    (SMPL_PARENTS[j], j, r) for j, r in (
        (1, 0.085), (2, 0.085), (3, 0.11), (4, 0.07), (5, 0.07), (6, 0.12), (7, 0.05), (8, 0.05),
        (9, 0.12), (10, 0.04), (11, 0.04), (12, 0.055), (13, 0.07), (14, 0.07), (15, 0.06),
        (16, 0.055), (17, 0.055), (18, 0.045), (19, 0.045), (20, 0.038), (21, 0.038),
        (22, 0.035), (23, 0.035),
    )
) + ((1, 2, 0.085), (16, 17, 0.07))
HEAD_JOINT, NECK_JOINT = 15, 12
HEAD_RADIUS = 0.105  # m
#: The skeleton lines of the overlay: every SMPL bone.
OVERLAY_BONES: tuple[tuple[int, int], ...] = tuple((SMPL_PARENTS[j], j) for j in range(1, 24))
#: COCO-17 skeleton for the 2D keypoints.
COCO_EDGES: tuple[tuple[int, int], ...] = (
    (5, 7), (7, 9), (6, 8), (8, 10), (5, 6), (5, 11), (6, 12), (11, 12), (11, 13), (13, 15), (12, 14), (14, 16),
    (0, 1), (0, 2), (1, 3), (2, 4),
)


@dataclass
class Motion:
    """One version of one person's motion, ready to draw.

    label: legend text; kind: "init" | "refined" | "gt" (picks the default colour).
    joints (T,24,3), coco17 (T,17,3), feet (T,4,3): world points, metres.
    contact_points (T,8,3), contact (T,8) bool: contact points (ankles, wrists, toes, heels, in
    :data:`htd_refine.optim.postproc.CONTACT_NAMES` order) and whether each is locked (stationary).
    R_w2c (T,3,3), t_w2c (T,3), K (T,3,3): the video camera; image_size (w, h) px.
    kp2d (T,17,2), kp2d_conf (T,17): the 2D keypoints the refinement used, or None.
    frames (T,): the video frame of each frame (0-based).
    fps: frames per second. person: person id (for several people).
    """

    label: str
    kind: str
    joints: np.ndarray
    coco17: np.ndarray
    feet: np.ndarray
    contact_points: np.ndarray
    contact: np.ndarray
    R_w2c: np.ndarray
    t_w2c: np.ndarray
    K: np.ndarray
    image_size: tuple[int, int]
    fps: float
    frames: np.ndarray
    kp2d: Optional[np.ndarray] = None
    kp2d_conf: Optional[np.ndarray] = None
    person: int = 0
    colour: tuple[int, int, int] = field(default=(255, 255, 255))
    sequence: Optional[object] = None  # the MotionSequence it was posed from (the skinned body needs its parameters)

    @property
    def num_frames(self) -> int:
        return int(self.joints.shape[0])

    def camera_centres(self) -> np.ndarray:
        """(T,3) world position of the video camera, metres: ``C = -R^T t``."""
        return camera_centres(self.R_w2c, self.t_w2c)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (T,N,3) → pixels (T,N,2) in the video camera and depth (T,N) in metres."""
        cam = world_to_camera(points, self.R_w2c, self.t_w2c)
        return project(cam, self.K, 1e-3), cam[..., 2]


def contact_flags(
    coco17: np.ndarray, feet: np.ndarray, fps: float, xi_v: Optional[float] = None
) -> tuple[np.ndarray, np.ndarray]:
    """Contact points (T,8,3) and locked flags (T,8) from a motion's own world speeds.

    The refinement's post-processing pins a point whose stationary probability
    ``p_s = max(0, 1 − speed/ξ_v)`` is high; after it, pinned points barely move, so
    ``p_s > 0.5`` on the written motion shows where it locked (the same rule as
    :func:`htd_refine.optim.postproc.postprocess` without velocity cues).
    """
    import torch

    from ..optim.postproc import COCO_CONTACTS, XI_V, contact_speeds, stationary_probability

    xi = XI_V if xi_v is None else xi_v
    pts = np.concatenate((coco17[:, list(COCO_CONTACTS.values())], feet), axis=1)
    if pts.shape[0] < 2:
        return pts, np.zeros(pts.shape[:2], bool)
    speed = contact_speeds(torch.as_tensor(coco17), torch.as_tensor(pts), fps)
    p = stationary_probability(speed, xi).numpy()
    return pts, p > 0.5


def motion_from_sequence(
    seq,
    kind: str,
    label: Optional[str] = None,
    body=None,
    frames: Optional[np.ndarray] = None,
    colour: Optional[tuple] = None,
    person: int = 0,
) -> Motion:
    """Pose a :class:`~htd_refine.sequence.MotionSequence` with ``body`` (default: the open skeleton of its family)."""
    from ..body import SkeletonBody, pose_sequence

    body = body or SkeletonBody(seq.family)
    out = pose_sequence(body, seq)
    joints = out.joints.cpu().double().numpy()
    if joints.shape[1] < 24:  # SMPL-H / SMPL-X bodies give 22 body joints: hands = wrists
        joints = np.concatenate((joints, joints[:, 20:22]), axis=1)
    coco, feet = out.coco17.cpu().double().numpy(), out.feet.cpu().double().numpy()
    pts, locked = contact_flags(coco, feet, seq.fps)
    T = seq.num_frames
    if frames is None:
        f = seq.meta.get("frames") if isinstance(seq.meta, dict) else None
        frames = np.asarray(f, np.int64) if f is not None and len(f) == T else np.arange(T)
    size = tuple(int(v) for v in seq.image_size) if seq.image_size is not None else _size_from_K(seq.K)
    return Motion(
        label=label or kind,
        kind=kind,
        joints=joints,
        coco17=coco,
        feet=feet,
        contact_points=pts,
        contact=locked,
        R_w2c=np.asarray(seq.R_w2c, np.float64),
        t_w2c=np.asarray(seq.t_w2c, np.float64),
        K=np.asarray(seq.K, np.float64),
        image_size=size,
        fps=float(seq.fps),
        frames=np.asarray(frames, np.int64),
        kp2d=None if seq.kp2d is None else np.asarray(seq.kp2d, np.float64),
        kp2d_conf=None if seq.kp2d_conf is None else np.asarray(seq.kp2d_conf, np.float64),
        person=person,
        colour=tuple(colour or COLOURS.get(kind, (255, 255, 255))),
        sequence=seq,
    )


def _size_from_K(K: np.ndarray) -> tuple[int, int]:
    """Image size from the principal point when a sequence does not state it (cx, cy at the centre)."""
    k = np.asarray(K)[0]
    return int(round(2 * k[0, 2])), int(round(2 * k[1, 2]))


def ground_height(motions: Sequence[Motion]) -> float:
    """World height of the ground plane (m): a low percentile of all feet, robust to a few bad frames."""
    ys = np.concatenate([m.feet[..., 1].ravel() for m in motions] + [m.joints[..., 1].ravel() for m in motions])
    return float(np.percentile(ys, 1.0))


def timeline(motions: Sequence[Motion]) -> tuple[int, int]:
    """First and one-past-last video frame that any motion covers."""
    return int(min(m.frames[0] for m in motions)), int(max(m.frames[-1] for m in motions)) + 1


#: a timeline may span this many video frames beyond 4x the frames its motions hold (tracks far apart), no more:
#: the viewer and the renderer allocate per timeline frame
MAX_TIMELINE_GAP = 100_000


def check_timeline(motions: Sequence[Motion], where) -> None:
    """Refuse (``InputError`` naming ``where`` and the field) motions whose video frames lie so far apart that the
    timeline would need memory out of proportion to the data (frames 10^8 apart), before anything is allocated."""
    if not motions:
        return
    start, stop = timeline(motions)
    held = sum(m.num_frames for m in motions)
    if stop - start > 4 * held + MAX_TIMELINE_GAP:
        from ..core.errors import InputError

        raise InputError(
            f"{where}: field 'frames' spans video frames {start}..{stop - 1} ({stop - start} frames) for "
            f"{held} frames of motion; at most {4 * held + MAX_TIMELINE_GAP} are drawn"
        )


def frame_lookup(m: Motion, start: int, stop: int) -> np.ndarray:
    """For each video frame in ``[start, stop)``: the motion's frame index there, or -1 (not covered)."""
    idx = np.full(stop - start, -1, np.int64)
    ok = (m.frames >= start) & (m.frames < stop)
    idx[m.frames[ok] - start] = np.nonzero(ok)[0]
    return idx


def take_rows(m: Motion, rows: np.ndarray, frames: Optional[np.ndarray] = None, fps: Optional[float] = None) -> Motion:
    """The motion at the given rows (frame indices of ``m``); ``frames``/``fps`` replace its own."""
    import dataclasses

    pick = lambda a: None if a is None else np.asarray(a)[rows]  # noqa: E731
    return dataclasses.replace(
        m,
        joints=m.joints[rows],
        coco17=m.coco17[rows],
        feet=m.feet[rows],
        contact_points=m.contact_points[rows],
        contact=m.contact[rows],
        R_w2c=m.R_w2c[rows],
        t_w2c=m.t_w2c[rows],
        K=m.K[rows],
        kp2d=pick(m.kp2d),
        kp2d_conf=pick(m.kp2d_conf),
        frames=m.frames[rows] if frames is None else frames,
        fps=m.fps if fps is None else fps,
        sequence=_seq_rows(getattr(m, "sequence", None), rows, fps),
    )


def _seq_rows(seq, rows, fps=None):
    if seq is None:
        return None
    pick = lambda a: None if a is None else np.asarray(a)[rows]  # noqa: E731
    return seq.replace(
        global_orient=pick(seq.global_orient),
        body_pose=pick(seq.body_pose),
        transl=pick(seq.transl),
        R_w2c=pick(seq.R_w2c),
        t_w2c=pick(seq.t_w2c),
        K=pick(seq.K),
        kp2d=pick(seq.kp2d),
        kp2d_conf=pick(seq.kp2d_conf),
        fps=seq.fps if fps is None else fps,
    )


def frame_range(motions: Sequence[Motion], a: Optional[int], b: Optional[int]) -> list:
    """The motions' frames whose video frame is in ``[a, b)`` (None: open end), frame numbers kept.

    Pages through a long motion (``render --range``, ``view --range``); ValueError if nothing is left."""
    lo, hi = timeline(motions)
    a, b = (lo if a is None else int(a)), (hi if b is None else int(b))
    out = []
    for m in motions:
        rows = np.flatnonzero((m.frames >= a) & (m.frames < b))
        if rows.size:
            out.append(take_rows(m, rows))
    if not out:
        raise ValueError(f"--range {a}:{b} holds none of the motion's frames ({lo}..{hi - 1})")
    return out
