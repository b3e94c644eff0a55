"""The refinement energy of the paper (Sec. 3.3), one pure function per term.

``E = λ_V E_V + λ_A E_A + λ_K E_K + λ_jerk E_jerk + λ_reg E_reg`` with the paper's weights
λ_K = 1, λ_V = 1, λ_A = 0.1, λ_jerk = 1e4, λ_reg = 1e4 (:class:`EnergyWeights`).

E_V, E_A and E_K are on the COCO-17 joints, the joints the cues are given on. E_jerk is on
the points given to :func:`total_energy` as ``jerk_points`` (by default, in :func:`refine`,
every skeleton joint and the four foot points: see :data:`JERK_POINT_SETS`). Reductions follow the paper's
formulas: **squared norms are summed over joints (and coordinates) and averaged over the
frames where a term is defined** (T−1 for E_V, T−2 for E_A, T for E_K and E_reg, T−3 for
E_jerk). Cue confidences, where given, multiply each joint's squared residual (the
divisor stays the frame count, so a low-confidence frame simply weighs less).

Units, and why the paper's weights balance with them:

* E_V: (m/s)², camera-space velocities of each frame's own camera (eq. 3).
* E_A: (m/s²)², camera-space accelerations (eq. 4).
* E_jerk: m², the plain third difference of world joints (no fps factor, as in the paper).
* E_reg: rad² for θ and Γ (axis-angle differences), m² for τ.
* E_K: **reference pixels²**: the reprojection residual divided by the frame's focal length
  (giving a resolution-free angle, radians) and multiplied by ``ref_focal_px = 1000``. It
  equals plain pixels for a camera with a 1000 px focal length (a 1080p frame with a ~57°
  vertical field of view, the typical phone / EMDB setting).

How the weights then balance: perturb one frame's root translation by δ (m), so that all
17 joints move, and look at frequency ω (rad/frame; ``x = 2 sin(ω/2)`` is the gain of one
finite difference). The stiffness of each weighted term is about (fps = 30, body at z = 4 m):
λ_reg E_reg ``1e4``; λ_jerk E_jerk ``1.7e5 x⁶``; λ_A E_A ``0.1·17·fps⁴ x⁴ = 1.4e6 x⁴``;
λ_V E_V ``17·fps² x² = 1.5e4 x²``; λ_K E_K ``17·(1000/z)² ≈ 1.1e6`` (lateral only, flat in ω).
So the acceleration cue beats the regulariser above ≈ 0.29 rad/frame (1.4 Hz), jerk above
≈ 3 Hz; the 2D keypoints hold the lateral position below ≈ 4.6 Hz and the regulariser holds
depth; the velocity cue is the weakest term everywhere. Normalising 2D by the image size or
the focal length alone (residuals ~1e-3) would make λ_K = 1 vanish next to λ_reg = 1e4,
and raw pixels would make the balance depend on the video resolution. Measured on the
synthetic walk of tests/test_optim_refine.py (120 frames, 300 iterations, exact vel/acc
cues): per-joint error falls to 22 % of the init's with f_ref = 1000 px, to 48 % with
f_ref = 100 px and to 49 % with f_ref = 1 (focal-normalised: the 2D term has no effect);
with 4 px of noise on the keypoints, 27 %, 48 % and 49 %.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np
import torch

from ..conventions import acceleration, project, velocity, world_to_camera

#: E_K is measured in pixels of a camera with this focal length (see the module docstring).
REF_FOCAL_PX = 1000.0

TERMS = ("vel", "acc", "kp2d", "jerk", "reg")

#: Point sets E_jerk can be taken on (``RefineConfig.energy.jerk_points``):
#: ``"all"`` (default): the body's skeleton joints (24 for SMPL / the open body, 22 for
#: SMPL-H / SMPL-X) and its four foot points (toes, heels) — what is shown and exported;
#: ``"all+coco17"``: those and the COCO-17 keypoints; ``"coco17"``: the 17 cue joints only
#: (the code before issue 10; the feet, hands and foot points then keep the init's jitter).
JERK_POINT_SETS = ("all", "all+coco17", "coco17")


def jerk_points(out, which: str = "all") -> torch.Tensor:
    """World points (T,P,3) E_jerk is taken on, from a :class:`~htd_refine.body.BodyOutput`."""
    if which == "all":
        return torch.cat((out.joints, out.feet), dim=1)
    if which == "all+coco17":
        return torch.cat((out.joints, out.feet, out.coco17), dim=1)
    if which == "coco17":
        return out.coco17
    raise ValueError(f"jerk_points must be one of {JERK_POINT_SETS}, got {which!r}")


@dataclass
class EnergyWeights:
    """λ of each term (paper Sec. 3.3 defaults)."""

    kp2d: float = 1.0
    vel: float = 1.0
    acc: float = 0.1
    jerk: float = 1e4
    reg: float = 1e4

    def as_dict(self) -> dict:
        return asdict(self)


def _weighted_sq(residual: torch.Tensor, conf: Optional[torch.Tensor]) -> torch.Tensor:
    """Σ over joints and coordinates of (conf ·) squared residuals, per frame → (N,)."""
    sq = residual.square().sum(-1)  # (N, J)
    if conf is not None:
        sq = sq * conf
    return sq.sum(-1)


def _mean_frames(per_frame: torch.Tensor) -> torch.Tensor:
    if per_frame.numel() == 0:
        return per_frame.new_zeros(())
    return per_frame.mean()


def energy_vel(
    joints_cam: torch.Tensor, vel_hat: torch.Tensor, fps: float, conf: Optional[torch.Tensor] = None
) -> torch.Tensor:
    """E_V, (m/s)²: ``1/(T−1) Σ_{t≥1} Σ_j c ‖V_c^t − V̂_c^t‖²``.

    joints_cam (T,J,3) m, each frame in its own camera; vel_hat (T,J,3) m/s with frame 0
    ignored; conf (T,J) or None.
    """
    v = velocity(joints_cam, fps)
    return _mean_frames(_weighted_sq(v - vel_hat[1:], None if conf is None else conf[1:]))


def energy_acc(
    joints_cam: torch.Tensor, acc_hat: torch.Tensor, fps: float, conf: Optional[torch.Tensor] = None
) -> torch.Tensor:
    """E_A, (m/s²)²: ``1/(T−2) Σ_{t=1}^{T−2} Σ_j c ‖A_c^t − Â_c^t‖²``; frames 0 and T−1 of acc_hat ignored."""
    a = acceleration(joints_cam, fps)
    return _mean_frames(_weighted_sq(a - acc_hat[1:-1], None if conf is None else conf[1:-1]))


def energy_kp2d(
    joints_cam: torch.Tensor,
    K: torch.Tensor,
    kp2d: torch.Tensor,
    conf: Optional[torch.Tensor] = None,
    ref_focal_px: float = REF_FOCAL_PX,
) -> torch.Tensor:
    """E_K, reference px²: ``1/T Σ_t Σ_j c ‖(π_t(J_c^t) − K̂^t) · f_ref / f_t‖²``.

    joints_cam (T,J,3) m; K (T,3,3) px; kp2d (T,J,2) px; conf (T,J). ``f_t`` is the mean of
    fx and fy of frame t; the rescaling makes the weight independent of the video resolution.
    """
    if K.dim() == 2:
        K = K.expand(joints_cam.shape[0], 3, 3)
    scale = ref_focal_px / (0.5 * (K[:, 0, 0] + K[:, 1, 1]))  # (T,)
    r = (project(joints_cam, K) - kp2d) * scale[:, None, None]
    return _mean_frames(_weighted_sq(r, conf))


def energy_jerk(joints_world: torch.Tensor) -> torch.Tensor:
    """E_jerk, m²: ``1/(T−3) Σ_t Σ_j ‖J^{t+3} − 3J^{t+2} + 3J^{t+1} − J^t‖²`` on world joints (T,J,3)."""
    d3 = joints_world[3:] - 3 * joints_world[2:-1] + 3 * joints_world[1:-2] - joints_world[:-3]
    return _mean_frames(d3.square().sum((-1, -2)))


def energy_reg(params: dict, init: dict) -> torch.Tensor:
    """E_reg: ``1/T Σ_t (‖θ−θ̆‖² + ‖Γ−Γ̆‖² + ‖τ−τ̆‖²)`` (rad², rad², m²).

    params / init: dicts with ``body_pose (T,D)``, ``global_orient (T,3)``, ``transl (T,3)``.
    """
    total = 0.0
    for name in ("body_pose", "global_orient", "transl"):
        total = total + (params[name] - init[name]).square().sum(-1)
    return _mean_frames(total)


@dataclass
class CueTensors:
    """Cues as tensors on the optimizer's device; a field is None when absent or switched off."""

    kp2d: Optional[torch.Tensor] = None
    kp2d_conf: Optional[torch.Tensor] = None
    vel: Optional[torch.Tensor] = None
    vel_conf: Optional[torch.Tensor] = None
    acc: Optional[torch.Tensor] = None
    acc_conf: Optional[torch.Tensor] = None

    @classmethod
    def from_cues(
        cls, cues, device=None, dtype=torch.float32, use_kp2d=True, use_vel=True, use_acc=True
    ) -> "CueTensors":
        def t(x):
            return None if x is None else torch.as_tensor(np.asarray(x), dtype=dtype, device=device)

        return cls(
            kp2d=t(cues.kp2d) if use_kp2d else None,
            kp2d_conf=t(cues.kp2d_conf) if use_kp2d else None,
            vel=t(cues.vel) if use_vel else None,
            vel_conf=t(cues.vel_conf) if use_vel else None,
            acc=t(cues.acc) if use_acc else None,
            acc_conf=t(cues.acc_conf) if use_acc else None,
        )


def total_energy(
    joints_world: torch.Tensor,
    params: dict,
    init: dict,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    K: torch.Tensor,
    fps: float,
    cues: CueTensors,
    weights: EnergyWeights = EnergyWeights(),
    jerk_world: Optional[torch.Tensor] = None,
) -> tuple[torch.Tensor, dict]:
    """Weighted sum of the terms that have cues; returns (total, {term: unweighted value}).

    joints_world (T,17,3) world COCO-17 of the current parameters; jerk_world (T,P,3) the
    world points E_jerk is taken on (None: joints_world, i.e. COCO-17); the terms dict holds
    0-dim tensors (not detached) for the terms that were evaluated.
    """
    terms: dict[str, torch.Tensor] = {}
    need_cam = cues.vel is not None or cues.acc is not None or cues.kp2d is not None
    joints_cam = world_to_camera(joints_world, R_w2c, t_w2c) if need_cam else None
    if cues.vel is not None and weights.vel:
        terms["vel"] = energy_vel(joints_cam, cues.vel, fps, cues.vel_conf)
    if cues.acc is not None and weights.acc:
        terms["acc"] = energy_acc(joints_cam, cues.acc, fps, cues.acc_conf)
    if cues.kp2d is not None and weights.kp2d:
        terms["kp2d"] = energy_kp2d(joints_cam, K, cues.kp2d, cues.kp2d_conf)
    if weights.jerk:
        terms["jerk"] = energy_jerk(joints_world if jerk_world is None else jerk_world)
    if weights.reg:
        terms["reg"] = energy_reg(params, init)
    total = joints_world.new_zeros(())
    for name, value in terms.items():
        total = total + getattr(weights, name) * value
    return total, terms
