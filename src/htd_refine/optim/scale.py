"""Scale calibration before refinement (paper Sec. 3.3, "Input and Pre-Processing").

Monocular pipelines get the metric scale of the world layout (camera trajectory, and the
human root path composed with it) from depth networks or body-size priors, and the two may
disagree. The body itself (bone lengths, from the HMR's shape) is taken as right. We pick
one scale ``s`` so that the camera-space joint speeds induced by the initial motion match
the speeds PVA-Net predicts.

What is rescaled (``mode``):

* ``"layout"`` (default): the world translations of **both** the camera centres ``C^t`` and
  the pelvis ``p^t`` about the first camera centre ``C^0``: ``C' = C^0 + s (C − C^0)``,
  ``p' = C^0 + s (p − C^0)``. Rotations and the pose are unchanged, so every frame's
  camera-to-pelvis vector is scaled by s (depth and root motion), the limbs are not. This is
  the error of a reconstruction whose whole layout has the wrong metric scale (TRAM's
  depth-scaled SLAM trajectory composed with the human, a wrong focal length).
* ``"camera"``: only the camera centres (the human world motion is taken as metric, the
  camera trajectory came from a separately scaled SLAM).

In both modes the camera-space joints are affine in s: ``J_c(s) = a + s b``. The estimator,
chosen to be robust to the jitter of the initial motion (which inflates its speeds):

* the COCO-17 joints are averaged to the body centroid (the root motion is what s scales;
  averaging cancels most pose jitter);
* speeds are compared on displacements over a window (``window_s`` = 1 s): the predicted
  displacement ``Σ V̂^k / fps`` over the window against ``J_c^t − J_c^{t−w}`` of the init
  (each frame in its own camera, so the sum telescopes exactly);
* both sides are averaged over ±``smooth_s`` = 0.15 s at the window ends (the same linear
  filter on both keeps exact cues exact);
* ``s`` minimises ``Σ w (‖a_d + s b_d‖ − ‖D̂‖)²`` (magnitudes, as the paper says; w = the
  velocity confidences) over 121 log-spaced values in ``bounds`` = [0.5, 2], then 81 finer ones
  around the best; an optimum on a bound is reported as clamped.

s stays 1 without velocity cues, when the cost does not depend on s (static camera and
static person), or when |log s| < ``deadband`` = 2 %: with 1.5 cm of per-frame root jitter
on a tracking shot the estimate scatters by about 0.5 %, and a needless rescale about the
first camera moves frames 5 m away by centimetres.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np
import torch

from ..conventions import world_to_camera
from ..sequence import MotionSequence

MODES = ("layout", "camera")


@dataclass
class ScaleResult:
    """Outcome of :func:`estimate_scale` (``scale`` is what was applied)."""

    scale: float = 1.0
    raw_scale: float = 1.0
    clamped: bool = False
    mode: str = "layout"
    samples: int = 0
    cost_at_1: float = float("nan")
    cost_at_scale: float = float("nan")
    reason: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


def camera_centres(R_w2c: torch.Tensor, t_w2c: torch.Tensor) -> torch.Tensor:
    """World positions (T,3) m of the camera centres: ``C = −R^T t``."""
    return -(R_w2c.transpose(-1, -2) @ t_w2c[..., None])[..., 0]


def affine_camera_joints(
    joints_world: torch.Tensor, pelvis_world: torch.Tensor, R_w2c: torch.Tensor, t_w2c: torch.Tensor, mode: str = "layout"
) -> tuple[torch.Tensor, torch.Tensor]:
    """(a, b) with camera-space joints ``J_c(s) = a + s b`` (T,J,3) after rescaling by s."""
    if mode not in MODES:
        raise ValueError(f"scale mode must be one of {MODES}, got {mode!r}")
    C = camera_centres(R_w2c, t_w2c)
    if mode == "layout":
        a = torch.einsum("tij,tnj->tni", R_w2c, joints_world - pelvis_world[:, None])
        b = torch.einsum("tij,tj->ti", R_w2c, pelvis_world - C)[:, None].expand_as(a)
    else:
        a = world_to_camera(joints_world, R_w2c, R_w2c.new_zeros(t_w2c.shape)) - torch.einsum("tij,j->ti", R_w2c, C[0])[:, None]
        b = -torch.einsum("tij,tj->ti", R_w2c, C - C[0])[:, None].expand_as(a)
    return a, b


def _box(x: torch.Tensor, h: int) -> torch.Tensor:
    """Moving average over 2h+1 frames along dim 0, valid part only (T−2h frames)."""
    if h <= 0:
        return x
    c = torch.cumsum(torch.cat((x.new_zeros(1, *x.shape[1:]), x)), 0)
    return (c[2 * h + 1:] - c[:-2 * h - 1]) / (2 * h + 1)


def estimate_scale(
    joints_world: torch.Tensor,
    pelvis_world: torch.Tensor,
    R_w2c: torch.Tensor,
    t_w2c: torch.Tensor,
    vel_hat: torch.Tensor,
    fps: float,
    vel_conf: Optional[torch.Tensor] = None,
    mode: str = "layout",
    window_s: float = 1.0,
    bounds: tuple[float, float] = (0.5, 2.0),
    min_gain: float = 1e-3,
    centroid: bool = True,
    smooth_s: float = 0.15,
    deadband: float = 0.02,
) -> ScaleResult:
    """Scale s that matches induced to predicted camera-space speeds (see the module docstring).

    joints_world (T,J,3) m and pelvis_world (T,3) m of the initial motion; vel_hat (T,J,3) m/s
    with frame 0 ignored; vel_conf (T,J) or None. ``min_gain``: keep s = 1 unless the best s
    lowers the cost by at least this fraction; ``deadband``: keep s = 1 when |log s| is below it.
    """
    f64 = dict(dtype=torch.float64, device="cpu")
    Jw, p = joints_world.detach().to(**f64), pelvis_world.detach().to(**f64)
    R, t = R_w2c.detach().to(**f64), t_w2c.detach().to(**f64)
    V = vel_hat.detach().to(**f64).clone()
    V[0] = 0.0
    T = Jw.shape[0]
    w = int(max(1, min(round(window_s * fps), (T - 1) // 2)))
    if T < 3:
        return ScaleResult(mode=mode, reason="too few frames")
    a, b = affine_camera_joints(Jw, p, R, t, mode)
    if centroid:
        # The body centroid carries the root motion that s scales; averaging the joints
        # cancels most of the initial pose jitter, which would otherwise inflate the
        # induced speeds (|D + noise| is biased upwards) and bias s low.
        a, b, V = a.mean(1, keepdim=True), b.mean(1, keepdim=True), V.mean(1, keepdim=True)
        if vel_conf is not None:
            vel_conf = vel_conf.mean(1, keepdim=True)
    # Windowed displacements: D^t = J_c^t − J_c^{t−w} (each in its own camera), t = w..T−1,
    # and the same from the predicted velocities, Σ_{k=t−w+1..t} V̂^k / fps.
    S = torch.cumsum(V / fps, dim=0)
    # Endpoints are averaged over ±h frames (the same linear filter on both sides keeps
    # exact cues exact), which divides the initial jitter in a and b by √(2h+1).
    h = int(max(0, min(round(smooth_s * fps), (T - 1 - w) // 2 - 1)))
    S, a, b = _box(S, h), _box(a, h), _box(b, h)
    d_hat = (S[w:] - S[:-w]).norm(dim=-1)  # (T−w−2h, J)
    a_d, b_d = a[w:] - a[:-w], b[w:] - b[:-w]
    if vel_conf is None:
        weight = torch.ones_like(d_hat)
    else:
        c = vel_conf.detach().to(**f64).clone()
        c[0] = 0.0
        Sc = _box(torch.cumsum(c, 0), h)
        weight = (Sc[w:] - Sc[:-w]) / w
    n = int((weight > 0).sum())
    if n == 0:
        return ScaleResult(mode=mode, reason="no confident velocity cues")

    def cost(s: torch.Tensor) -> torch.Tensor:  # s: (S,) → (S,)
        d = (a_d[None] + s[:, None, None, None] * b_d[None]).norm(dim=-1)
        return ((d - d_hat[None]).square() * weight[None]).sum((1, 2)) / weight.sum()

    lo, hi = np.log(bounds[0]), np.log(bounds[1])
    grid = torch.exp(torch.linspace(lo, hi, 121, dtype=torch.float64))
    c = torch.cat([cost(g) for g in grid.split(16)])
    k = int(torch.argmin(c))
    g_lo, g_hi = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, len(grid) - 1)])
    fine = torch.exp(torch.linspace(np.log(g_lo), np.log(g_hi), 81, dtype=torch.float64))
    cf = torch.cat([cost(g) for g in fine.split(16)])
    kf = int(torch.argmin(cf))
    s_best, c_best = float(fine[kf]), float(cf[kf])
    c1 = float(cost(torch.ones(1, dtype=torch.float64))[0])
    clamped = k in (0, len(grid) - 1) and (kf in (0, len(fine) - 1))
    res = ScaleResult(scale=s_best, raw_scale=s_best, clamped=clamped, mode=mode, samples=n, cost_at_1=c1, cost_at_scale=c_best)
    c_max = float(c.max())
    if not (c_max - c_best > min_gain * max(c_max, 1e-12)):
        res.scale, res.cost_at_scale, res.reason = 1.0, c1, "cost does not depend on the scale"
    elif abs(np.log(s_best)) < deadband:
        # Below the estimator's noise floor (about 0.5 % with 1.5 cm of per-frame jitter on
        # a tracking shot); rescaling about the first camera would move distant frames by
        # centimetres for no gain.
        res.scale, res.cost_at_scale, res.reason = 1.0, c1, f"within the ±{deadband:.0%} dead band"
    elif clamped:
        res.reason = f"optimum at the bound {bounds}"
    return res


def apply_scale(seq: MotionSequence, J0: np.ndarray, s: float, mode: str = "layout") -> MotionSequence:
    """Rescale a sequence's world layout by s about the first camera centre (see module docstring).

    J0 (3,) m: rest pelvis of the body in use (``transl`` moves the model origin, the pelvis
    sits at ``transl + J0`` because the root rotation turns about the pelvis).
    """
    if mode not in MODES:
        raise ValueError(f"scale mode must be one of {MODES}, got {mode!r}")
    if s == 1.0:
        return seq
    R = np.asarray(seq.R_w2c, np.float64)
    t = np.asarray(seq.t_w2c, np.float64)
    C = -np.einsum("tji,tj->ti", R, t)
    C0 = C[0]
    C_new = C0 + s * (C - C0)
    t_new = -np.einsum("tij,tj->ti", R, C_new)
    changes = {"t_w2c": t_new.astype(seq.t_w2c.dtype)}
    if mode == "layout":
        J0 = np.asarray(J0, np.float64).reshape(3)
        pelvis = np.asarray(seq.transl, np.float64) + J0
        changes["transl"] = (C0 + s * (pelvis - C0) - J0).astype(seq.transl.dtype)
    return seq.replace(**changes)
