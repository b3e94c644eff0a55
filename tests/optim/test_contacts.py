"""Contact detection of the post-processing (issue 21, round 2): the feet's speeds low-passed before ξ_v, the depth
lock's own ξ; a planted foot the cue calls moving (noise) is held, a jump with no contact is left alone."""
import numpy as np
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.optim import RefineConfig, ScaleConfig, SolverConfig, refine
from htd_refine.optim.contacts import FEET_IDX, contact_speeds, smooth_feet
from htd_refine.optim.postproc import PostprocConfig
from tests.helpers.postproc import A, B, sliding_foot_case
from tests.helpers.walks import exact_cues, make_walk

OLD = dict(speed_sigma=0.0, foot_xi_v=None, depth_xi_v=None)  # the detector before round 2


def test_smooth_feet_averages_noise_and_keeps_a_steady_velocity():
    rng = np.random.default_rng(0)
    T = 200
    v = torch.as_tensor(rng.normal(0, 0.1, (T, 8, 3)))
    v[:, 4, 0] += 0.5  # the left toe moves steadily at 0.5 m/s
    s = smooth_feet(v, 1.5)
    assert smooth_feet(v, 0.0) is v
    assert torch.equal(s[:, 2:4], v[:, 2:4])  # the wrists are not smoothed
    feet = [i for i in FEET_IDX if i != 4]
    raw, low = v[:, feet].norm(dim=-1).mean(), s[:, feet].norm(dim=-1).mean()
    assert low < 0.5 * raw, (raw, low)  # zero-mean noise averages out (σ = 1.5 frames: ≈ 0.43×)
    assert abs(float(s[20:-20, 4, 0].mean()) - 0.5) < 0.02  # a steady velocity is kept
    # contact_speeds: sigma 0 is the per-frame speed, unchanged
    P = torch.as_tensor(rng.normal(0, 1, (T, 8, 3)))
    coco = torch.zeros(T, 17, 3)
    ref = (P[1:] - P[:-1]).norm(dim=-1) * 30.0
    assert torch.equal(contact_speeds(coco, P, 30.0)[1:], ref)


def _slide_case(noise: float, seed: int = 0):
    """Standing, static camera to the side; on [A, B) the left leg swings in and out (±0.04 rad, 1.7 Hz) so that
    the left foot slides back and forth at ≈ 0.2 m/s, mostly along the camera ray (the residual sliding of a refined
    motion), while the (noisy) cue says it is planted there."""
    body, seq, cues = sliding_foot_case()
    T = seq.num_frames
    pose = np.asarray(seq.body_pose).reshape(T, 23, 3).copy()
    k = np.arange(T)
    pose[:, 0, 2] = np.where((k >= A) & (k < B), 0.04 * np.sin(10.5 * (k - A) / seq.fps), 0.0)
    seq = seq.replace(body_pose=pose.reshape(T, 69).astype(np.float32))
    cues = exact_cues(body, seq)
    vel = cues.vel.copy()
    rng = np.random.default_rng(seed)
    vel[A:B, 15] = rng.normal(0.0, noise, (B - A, 3))  # planted: zero speed plus the cue's noise
    return body, seq, cues.replace(vel=vel)


def _foot_speed(body, seq, a, b):
    f = pose_sequence(body, seq).feet.double().numpy()
    return np.linalg.norm(np.diff(f[a:b, :2], axis=0), axis=-1).mean() * seq.fps


def _pp(body, seq, cues, **kw):
    cfg = RefineConfig(solver=SolverConfig(iters=0), postproc=True, scale=ScaleConfig(calibration=False),
                       progress=False, postproc_config=PostprocConfig(**kw))
    return refine(seq, body, cues, cfg).sequence


def test_planted_foot_the_noisy_cue_calls_moving_is_held():
    body, seq, cues = _slide_case(noise=0.12)
    a, b = A + 6, B - 6
    before = _foot_speed(body, seq, a, b)
    assert before > 0.15, before
    old = _foot_speed(body, _pp(body, seq, cues, **OLD), a, b)
    new = _foot_speed(body, _pp(body, seq, cues), a, b)
    assert new < 0.1 < old, (before, old, new)


def test_jump_without_contact_is_untouched():
    # a walk carried upwards at 2 m/s: every foot point moves ≥ 2 m/s on every frame, no contact at all
    body, seq = SkeletonBody("smpl"), make_walk(60)
    T = seq.num_frames
    t = np.arange(T) / seq.fps
    transl = np.asarray(seq.transl, np.float64).copy()
    transl[:, 1] += 0.5 + 2.0 * t  # rising at 2 m/s
    seq = seq.replace(transl=transl.astype(np.float32))
    out = _pp(body, seq, exact_cues(body, seq))
    o0, o1 = pose_sequence(body, seq), pose_sequence(body, out)
    assert (o1.joints - o0.joints).norm(dim=-1).max().item() < 0.001
    assert (o1.feet - o0.feet).norm(dim=-1).max().item() < 0.001
