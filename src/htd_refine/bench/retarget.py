"""Retarget mocap clips onto the body by inverse kinematics: the benchmark's ground truth.

A clip (:class:`htd_refine.mocap.clip.MocapClip`: world y-up, metres, joint positions) is
first scaled into the body's size by one scalar ``scale`` (``clip_in_body = scale * clip``;
the body keeps its own proportions), then the body's SMPL-style parameters are fitted to the
corresponding joints (:data:`CORRESPONDENCE`) with Adam, batched over all frames.

GT is the forward kinematics of the fit, not the clip: every method is then scored against
something the body can represent exactly. The fit error (body joint vs scaled clip joint, mm)
is reported per clip so that badly matched clips can be dropped.

Conventions of the result (:class:`GroundTruth`):

* family ``"smplx"`` by default: ``transl`` is the SMPL-X model origin, the pelvis sits at
  ``transl + FAMILY_REST_PELVIS["smplx"]`` (SkeletonBody(family="smplx") reproduces it);
  ``body_pose`` is (T, 63) (joints 1..21; SMPL-X hands are not modelled and stay 0).
* world y-up, the ground plane is y = 0: after the fit, ``transl[:,1]`` is shifted so that the
  lowest of the four foot points over the whole clip is at y = 0.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np
import torch

from ..body.base import BodyModel
from ..conventions import SMPL_JOINT_NAMES
from ..core import rotations as roma  # roma's two conversions without torch._dynamo
from ..sequence import MotionSequence

#: SMPL joint index -> (clip joint name, weight), per skeleton tag. Only joints whose
#: anatomical location matches well; weights < 1 where the locations differ by a few cm
#: (spines are placed differently by every rig; Bandai ``Hips`` sits at hip-joint height,
#: ~7 cm below SMPL's pelvis; Bandai ``Head`` is the skull base, as SMPL's head joint).
CORRESPONDENCE: dict[str, dict[int, tuple[str, float]]] = {
    "bandai": {
        0: ("Hips", 0.2), 1: ("UpperLeg_L", 1.0), 2: ("UpperLeg_R", 1.0),
        4: ("LowerLeg_L", 1.0), 5: ("LowerLeg_R", 1.0), 7: ("Foot_L", 1.0), 8: ("Foot_R", 1.0),
        10: ("Toes_L", 1.0), 11: ("Toes_R", 1.0), 6: ("Chest", 0.3), 12: ("Neck", 0.5),
        15: ("Head", 1.0), 13: ("Shoulder_L", 0.2), 14: ("Shoulder_R", 0.2),
        16: ("UpperArm_L", 1.0), 17: ("UpperArm_R", 1.0), 18: ("LowerArm_L", 1.0),
        19: ("LowerArm_R", 1.0), 20: ("Hand_L", 1.0), 21: ("Hand_R", 1.0),
    },
    "cmu": {
        0: ("Hips", 1.0), 1: ("LeftHip", 1.0), 2: ("RightHip", 1.0), 4: ("LeftKnee", 1.0),
        5: ("RightKnee", 1.0), 7: ("LeftAnkle", 1.0), 8: ("RightAnkle", 1.0),
        10: ("LeftToe", 1.0), 11: ("RightToe", 1.0), 6: ("Chest2", 0.3), 12: ("Neck", 0.5),
        15: ("Head", 0.7), 16: ("LeftShoulder", 1.0), 17: ("RightShoulder", 1.0),
        18: ("LeftElbow", 1.0), 19: ("RightElbow", 1.0), 20: ("LeftWrist", 1.0), 21: ("RightWrist", 1.0),
    },
    # CMU's native ASF/AMC (:func:`htd_refine.mocap.load_asf_amc`): a joint position is its
    # bone's *tip*, so each SMPL joint is the tip of the bone that ends there (``lhipjoint`` ends
    # at the hip, ``lfemur`` at the knee, ``ltibia`` at the ankle, ``lfoot`` at the toe base,
    # ``lclavicle`` at the shoulder, ``lhumerus`` at the elbow, ``lradius`` at the wrist,
    # ``upperback`` at mid-chest, ``lowerneck`` mid-neck, ``upperneck`` at the skull base).
    # The same anatomical points as the BVH conversion's table above (its joints are the
    # ASF bones' start points), weighted the same.
    "cmu_asf": {
        0: ("root", 1.0), 1: ("lhipjoint", 1.0), 2: ("rhipjoint", 1.0), 4: ("lfemur", 1.0),
        5: ("rfemur", 1.0), 7: ("ltibia", 1.0), 8: ("rtibia", 1.0),
        10: ("lfoot", 1.0), 11: ("rfoot", 1.0), 6: ("upperback", 0.3), 12: ("lowerneck", 0.5),
        15: ("upperneck", 0.7), 16: ("lclavicle", 1.0), 17: ("rclavicle", 1.0),
        18: ("lhumerus", 1.0), 19: ("rhumerus", 1.0), 20: ("lradius", 1.0), 21: ("rradius", 1.0),
    },
    # DeepMimic humanoid3d: no head or toe joints (head/feet are bodies on neck/ankles).
    "deepmimic": {
        0: ("root", 1.0), 1: ("left_hip", 1.0), 2: ("right_hip", 1.0), 4: ("left_knee", 1.0),
        5: ("right_knee", 1.0), 7: ("left_ankle", 1.0), 8: ("right_ankle", 1.0),
        6: ("chest", 0.3), 12: ("neck", 0.5), 16: ("left_shoulder", 1.0),
        17: ("right_shoulder", 1.0), 18: ("left_elbow", 1.0), 19: ("right_elbow", 1.0),
        20: ("left_wrist", 1.0), 21: ("right_wrist", 1.0),
    },
    # ASE / AMP humanoid: bodies are named, each body's origin is its joint with the parent
    # (``head`` = neck joint, ``*_foot`` = ankle, ``*_hand`` = wrist).
    "ase": {
        0: ("pelvis", 1.0), 1: ("left_thigh", 1.0), 2: ("right_thigh", 1.0), 4: ("left_shin", 1.0),
        5: ("right_shin", 1.0), 7: ("left_foot", 1.0), 8: ("right_foot", 1.0),
        6: ("torso", 0.3), 12: ("head", 0.5), 16: ("left_upper_arm", 1.0),
        17: ("right_upper_arm", 1.0), 18: ("left_lower_arm", 1.0), 19: ("right_lower_arm", 1.0),
        20: ("left_hand", 1.0), 21: ("right_hand", 1.0),
    },
}

#: Bone pairs (SMPL indices) whose lengths estimate the initial scale.
_SCALE_BONES = ((1, 4), (2, 5), (4, 7), (5, 8), (16, 18), (17, 19), (18, 20), (19, 21), (0, 12), (1, 2))


@dataclass
class RetargetConfig:
    """IK settings.

    iters: Adam iterations over all frames (after ``root_iters`` fitting only the root).
    lr: Adam learning rate (radians / metres per step scale).
    w_pose_prior: weight of ``mean ‖θ‖²`` (rad²) keeping unobserved DOFs (twists, hands) at 0.
    w_smooth: weight of ``mean ‖θ_{t+1} − θ_t‖²`` on all rotations (rad² per frame²).
    fit_scale: refine the bone-length scale estimate jointly (else keep the estimate).
    fps: resample the clip to this frame rate first (linear interpolation); None keeps it.
    family: ``transl`` convention of the GT; must match the body passed in.
    """

    iters: int = 400
    root_iters: int = 60
    lr: float = 0.05
    w_pose_prior: float = 1e-4
    w_smooth: float = 1e-3
    fit_scale: bool = True
    fps: Optional[float] = 30.0
    family: str = "smplx"


@dataclass
class GroundTruth:
    """A retargeted clip: SMPL-style parameters in the world (y-up, ground at y = 0) and FK.

    global_orient (T,3), body_pose (T,63), transl (T,3): parameters of ``family`` (metres,
        radians). ``betas`` None (mean shape of the body).
    joints (T,24,3), coco17 (T,17,3), feet (T,4,3): forward kinematics, metres, world.
    fps: frames per second after resampling.
    scale: the clip was multiplied by this to match the body (dimensionless).
    fit_error_mm_mean / fit_error_mm_max: weighted-joint IK residual, mm (max over joints and frames).
    fit_error_mm_per_joint: {SMPL joint name: mean residual mm}.
    """

    name: str
    global_orient: np.ndarray
    body_pose: np.ndarray
    transl: np.ndarray
    joints: np.ndarray
    coco17: np.ndarray
    feet: np.ndarray
    fps: float
    scale: float
    family: str
    fit_error_mm_mean: float
    fit_error_mm_max: float
    fit_error_mm_per_joint: dict = field(default_factory=dict)
    source: str = ""
    skeleton: str = ""
    betas: Optional[np.ndarray] = None
    seconds: float = 0.0

    @property
    def num_frames(self) -> int:
        return int(self.global_orient.shape[0])

    def to_sequence(self, R_w2c, t_w2c, K, image_size=None, **meta) -> MotionSequence:
        """GT as a :class:`MotionSequence` seen by the given camera."""
        return MotionSequence(
            global_orient=self.global_orient.astype(np.float32),
            body_pose=self.body_pose.astype(np.float32),
            transl=self.transl.astype(np.float32),
            R_w2c=np.asarray(R_w2c, np.float32),
            t_w2c=np.asarray(t_w2c, np.float32),
            K=np.asarray(K, np.float32),
            fps=self.fps,
            family=self.family,
            betas=self.betas,
            image_size=image_size,
            meta={"source": self.source, "kind": "gt", "clip": self.name, **meta},
        )


RetargetResult = GroundTruth


@contextlib.contextmanager
def few_threads(n: int = 1):
    """Run small-tensor torch work on ``n`` intra-op threads (much faster on busy CPUs), then restore."""
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def resample(positions: np.ndarray, times: np.ndarray, fps: float) -> np.ndarray:
    """Linear resampling of (T,J,3) positions given at ``times`` (s) onto a regular grid at ``fps``."""
    t_new = np.arange(times[0], times[-1] + 1e-9, 1.0 / fps)
    flat = positions.reshape(len(times), -1)
    out = np.stack([np.interp(t_new, times, flat[:, k]) for k in range(flat.shape[1])], axis=1)
    return out.reshape(len(t_new), *positions.shape[1:])


def _frame_from_axes(left: torch.Tensor, up: torch.Tensor) -> torch.Tensor:
    """Rotation (T,3,3) mapping the body rest axes (x = subject's left, y = up, z = forward) onto the given world
    directions."""
    x = left / left.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    y = up - (up * x).sum(-1, keepdim=True) * x
    y = y / y.norm(dim=-1, keepdim=True).clamp(min=1e-8)
    z = torch.cross(x, y, dim=-1)
    return torch.stack((x, y, z), dim=-1)


def initial_scale(body_rest: np.ndarray, targets: np.ndarray, idx: Sequence[int]) -> float:
    """Ratio body/clip of summed median bone lengths over the matched bones of :data:`_SCALE_BONES`."""
    pos = {j: k for k, j in enumerate(idx)}
    num = den = 0.0
    for a, b in _SCALE_BONES:
        if a in pos and b in pos:
            num += float(np.linalg.norm(body_rest[a] - body_rest[b]))
            den += float(np.median(np.linalg.norm(targets[:, pos[a]] - targets[:, pos[b]], axis=-1)))
    return num / den if den > 0 else 1.0


def retarget_positions(
    positions: np.ndarray,
    joint_names: Sequence[str],
    correspondence: dict[int, tuple[str, float]],
    body: BodyModel,
    fps: float,
    cfg: RetargetConfig = RetargetConfig(),
    name: str = "clip",
    source: str = "",
    skeleton: str = "",
) -> GroundTruth:
    """Fit ``body`` to (T,J,3) world positions (y-up, metres) through a correspondence table."""
    with few_threads(1), torch.enable_grad():
        return _retarget(positions, joint_names, correspondence, body, fps, cfg, name, source, skeleton)


def _initial_root(tgt0: torch.Tensor, smpl_idx: list, body):
    """Initial root (rotation vector, transl) of a clip's targets (T,M,3): orientation from the hips (left-right)
    and the hips->neck axis, pelvis on the clip's."""
    T = tgt0.shape[0]
    pos = {j: k for k, j in enumerate(smpl_idx)}
    left = tgt0[:, pos[1]] - tgt0[:, pos[2]] if (1 in pos and 2 in pos) else torch.tensor([[1.0, 0, 0]]).expand(T, 3)
    if 12 in pos:
        hip_mid = 0.5 * (tgt0[:, pos[1]] + tgt0[:, pos[2]]) if (1 in pos and 2 in pos) else tgt0[:, pos[0]]
        up = tgt0[:, pos[12]] - hip_mid
    else:
        up = torch.tensor([[0.0, 1, 0]]).expand(T, 3)
    R0 = _frame_from_axes(left, up)
    go0 = roma.rotmat_to_rotvec(R0)
    J0 = body.rest_pelvis().to(torch.float32)
    pelvis0 = tgt0[:, pos[0]] if 0 in pos else 0.5 * (tgt0[:, pos[1]] + tgt0[:, pos[2]])
    return go0, pelvis0 - J0


def _fit(go, tr, pose, log_s, loss_fn, cfg) -> None:
    """Adam on the IK energy ``loss_fn(with_pose)``, in place: the root first, then everything (and the scale)."""
    # Phase 1: root only (pose is held at 0), so that limbs start from a sane global frame.
    opt = torch.optim.Adam([go, tr], lr=cfg.lr)
    for _ in range(cfg.root_iters):
        opt.zero_grad()
        loss_fn(False).backward()
        opt.step()
    params = [go, tr, pose] + ([log_s] if cfg.fit_scale else [])
    opt = torch.optim.Adam(params, lr=cfg.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=[int(cfg.iters * 0.7)], gamma=0.2)
    for _ in range(cfg.iters):
        opt.zero_grad()
        loss_fn(True).backward()
        opt.step()
        sched.step()


def _retarget(positions, joint_names, correspondence, body, fps, cfg, name, source, skeleton) -> GroundTruth:
    t0 = time.perf_counter()
    names = list(joint_names)
    missing = [n for n, _ in correspondence.values() if n not in names]
    if missing:
        raise ValueError(f"{source or name}: clip lacks joints {missing} needed by the correspondence")
    smpl_idx = sorted(correspondence)
    clip_idx = [names.index(correspondence[j][0]) for j in smpl_idx]
    w = torch.tensor([correspondence[j][1] for j in smpl_idx], dtype=torch.float32)
    tgt_raw = np.asarray(positions, np.float64)[:, clip_idx]
    if not np.isfinite(tgt_raw).all():
        raise ValueError(f"{source or name}: non-finite joint positions")
    T = tgt_raw.shape[0]
    dt = dict(dtype=torch.float32)
    rest = body.rest_joints().detach().cpu().double().numpy()
    s0 = initial_scale(rest, tgt_raw, smpl_idx)
    # Centre the clip on its mean pelvis-ish point so that scaling does not move it far.
    centre = tgt_raw.reshape(-1, 3).mean(0)
    tgt_c = torch.tensor(tgt_raw - centre, **dt)
    log_s = torch.tensor(np.log(s0), **dt, requires_grad=cfg.fit_scale)

    with torch.no_grad():
        go0, tr0 = _initial_root(tgt_c * s0, smpl_idx, body)
    go = go0.clone().requires_grad_(True)
    tr = tr0.clone().requires_grad_(True)
    pose = torch.zeros(T, 21, 3, **dt, requires_grad=True)

    def loss_fn(with_pose: bool):
        s = log_s.exp()
        out = body(go, pose.reshape(T, 63) if with_pose else pose.detach().reshape(T, 63), tr)
        pred = out.joints[:, smpl_idx]
        tgt = tgt_c * s
        data = (((pred - tgt) ** 2).sum(-1) * w).sum(-1).mean() / w.sum()
        rot = torch.cat((go[:, None], pose), 1)
        smooth = ((rot[1:] - rot[:-1]) ** 2).sum(-1).mean() if T > 1 else rot.sum() * 0
        prior = (pose**2).sum(-1).mean()
        return data + cfg.w_smooth * smooth + cfg.w_pose_prior * prior

    _fit(go, tr, pose, log_s, loss_fn, cfg)

    with torch.no_grad():
        s = float(log_s.exp())
        out = body(go, pose.reshape(T, 63), tr)
        err = (out.joints[:, smpl_idx] - tgt_c * s).norm(dim=-1).numpy() * 1000.0  # (T,M) mm
        # Undo the centring in body scale and put the lowest foot point on y = 0.
        shift = torch.tensor(centre * s, **dt)
        floor = float((out.feet[..., 1] + shift[1]).min())
        shift = shift - torch.tensor([0.0, floor, 0.0])
        tr_w = tr + shift
        out = body(go, pose.reshape(T, 63), tr_w)
    wmask = w.numpy() > 0
    return GroundTruth(
        name=name,
        global_orient=go.detach().numpy().astype(np.float64),
        body_pose=pose.detach().reshape(T, 63).numpy().astype(np.float64),
        transl=tr_w.detach().numpy().astype(np.float64),
        joints=out.joints.numpy().astype(np.float64),
        coco17=out.coco17.numpy().astype(np.float64),
        feet=out.feet.numpy().astype(np.float64),
        fps=float(fps),
        scale=s,
        family=body.family,
        fit_error_mm_mean=float(err[:, wmask].mean()),
        fit_error_mm_max=float(err[:, wmask].max()),
        fit_error_mm_per_joint={SMPL_JOINT_NAMES[j]: float(err[:, k].mean()) for k, j in enumerate(smpl_idx)},
        source=source,
        skeleton=skeleton,
        seconds=time.perf_counter() - t0,
    )


def retarget_clip(
    clip,
    body: Optional[BodyModel] = None,
    cfg: RetargetConfig = RetargetConfig(),
    correspondence: Optional[dict] = None,
) -> GroundTruth:
    """Retarget a :class:`~htd_refine.mocap.clip.MocapClip` (table chosen by ``clip.skeleton``)."""
    if body is None:
        from ..body.skeleton import SkeletonBody

        body = SkeletonBody(family=cfg.family)
    if correspondence is None:
        tag = clip.skeleton
        names = set(clip.joint_names)
        if tag in CORRESPONDENCE and not {n for n, _ in CORRESPONDENCE[tag].values()} <= names:
            # A tag shared by two namings (CMU: BVH conversion vs native ASF bones): take the
            # table whose joints the clip has.
            tag = next((t for t, tab in CORRESPONDENCE.items() if {n for n, _ in tab.values()} <= names), tag)
        clip = clip.replace(skeleton=tag) if tag != clip.skeleton else clip
        if clip.skeleton not in CORRESPONDENCE:
            raise ValueError(
                f"{clip.source}: no joint correspondence for skeleton {clip.skeleton!r} "
                f"(known: {sorted(CORRESPONDENCE)}); pass one explicitly"
            )
        correspondence = CORRESPONDENCE[clip.skeleton]
    positions, fps = clip.positions, float(clip.fps)
    if cfg.fps is not None and (abs(fps - cfg.fps) > 1e-6 or clip.times is not None):
        positions, fps = resample(positions, clip.frame_times(), cfg.fps), float(cfg.fps)
    if positions.shape[0] < 4:
        raise ValueError(f"{clip.source}: clip {clip.name!r} has {positions.shape[0]} frames at {fps} fps; need >= 4")
    return retarget_positions(
        positions,
        clip.joint_names,
        correspondence,
        body,
        fps,
        cfg,
        name=clip.name,
        source=clip.source,
        skeleton=clip.skeleton,
    )


def gt_from_params(
    body: BodyModel, global_orient, body_pose, transl, fps: float, name: str = "synthetic", floor: bool = True
) -> GroundTruth:
    """A :class:`GroundTruth` straight from parameters (FK; optional ground shift to y = 0); fit error 0."""
    dt = dict(dtype=torch.float32)
    go, bp, tr = (torch.as_tensor(np.asarray(x), **dt) for x in (global_orient, body_pose, transl))
    with torch.no_grad():
        out = body(go, bp, tr)
        if floor:
            tr = tr - torch.tensor([0.0, float(out.feet[..., 1].min()), 0.0])
            out = body(go, bp, tr)
    return GroundTruth(
        name=name,
        global_orient=go.double().numpy(),
        body_pose=bp.double().numpy(),
        transl=tr.double().numpy(),
        joints=out.joints.double().numpy(),
        coco17=out.coco17.double().numpy(),
        feet=out.feet.double().numpy(),
        fps=float(fps),
        scale=1.0,
        family=body.family,
        fit_error_mm_mean=0.0,
        fit_error_mm_max=0.0,
        source="synthetic",
        skeleton="synthetic",
    )


def synthetic_walk_params(
    T: int, fps: float, rng: np.random.Generator, speed_m_s: float = 1.2, turn_deg_s: float = 10.0
):
    """Walking-like SMPL-style parameters (global_orient (T,3), body_pose (T,63), transl (T,3)) for tests and demos.

    Legs and arms swing at ~0.9 Hz strides, the heading turns at ``turn_deg_s`` (± a random
    wiggle), the root advances at ``speed_m_s`` along the heading. Not physically exact (the
    stance foot slides a little), which is fine for geometry tests.
    """
    t = np.arange(T) / fps
    w = 2 * np.pi * rng.uniform(0.8, 1.0)
    ph = rng.uniform(0, 2 * np.pi)
    heading = np.deg2rad(turn_deg_s) * t + 0.2 * np.sin(0.3 * t + ph)
    pose = np.zeros((T, 21, 3))
    swing = 0.45 * np.sin(w * t + ph)
    pose[:, 0, 0] = -swing  # left hip (joint 1) flexes forward with -x rotation in SMPL's frame
    pose[:, 1, 0] = swing
    pose[:, 3, 0] = 0.6 * np.clip(np.sin(w * t + ph + 1.2), 0, None)  # knees (4, 5)
    pose[:, 4, 0] = 0.6 * np.clip(np.sin(w * t + ph + 1.2 + np.pi), 0, None)
    pose[:, 15, 2] = -1.2 + 0.1 * np.sin(w * t)  # shoulders (16, 17) arms down
    pose[:, 16, 2] = 1.2 - 0.1 * np.sin(w * t)
    pose[:, 15, 0] = 0.3 * swing
    pose[:, 16, 0] = -0.3 * swing
    pose[:, 17, 1] = -0.3  # elbows (18, 19)
    pose[:, 18, 1] = 0.3
    go = np.stack((np.zeros(T), heading, np.zeros(T)), -1)
    fwd = np.stack((np.sin(heading), np.zeros(T), np.cos(heading)), -1)
    transl = np.cumsum(fwd * speed_m_s / fps, axis=0)
    transl[:, 1] = 0.02 * np.sin(2 * w * t)
    return go, pose.reshape(T, 63), transl
