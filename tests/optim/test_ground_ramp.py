"""The ramped lock release (issue 21, round 9: ``PostprocTrials.release_accel``, opt-in)."""
import numpy as np

from htd_refine.optim.ground import blended_lock, ramped_lock

FPS = 30.0


def _held_then_moving(T=120, t_release=20, speed=1.0):
    """One point: still while held (p = 1) with the motion drifting 2 cm, then let go (p = 0) as the motion moves
    at ``speed`` m/s."""
    x = np.zeros((T, 1, 3))
    x[:t_release, 0, 0] = np.linspace(0.0, 0.02, t_release)
    x[t_release:, 0, 0] = 0.02 + speed * np.arange(1, T - t_release + 1) / FPS
    p = np.zeros((T, 1))
    p[:t_release] = 1.0
    return x, p


def test_release_speed_ramps_with_the_bounded_acceleration():
    x, p = _held_then_moving()
    plain = blended_lock(x, p, FPS, 0.07)
    ramp = blended_lock(x, p, FPS, 0.07, accel=3.0)
    v_plain = np.linalg.norm(np.diff(plain[:, 0], axis=0), axis=-1) * FPS
    v_ramp = np.linalg.norm(np.diff(ramp[:, 0], axis=0), axis=-1) * FPS
    assert v_plain[19] > 0.9  # the plain release jumps to the motion's speed in one frame
    # below 0.3 m/s it never speeds up faster than 3 m/s² (then it follows the motion)
    assert np.all(np.diff(v_ramp)[v_ramp[:-1] < 0.3 - 1e-9] <= 3.0 / FPS + 1e-9)
    assert v_ramp[19] <= 0.1 + 1e-9 and v_ramp[20] <= 0.2 + 1e-9
    # the lag is released afterwards: the target is back on the motion by the end
    assert abs(ramp[-1, 0, 0] - x[-1, 0, 0]) < 1e-6


def test_a_free_point_and_a_still_point_are_untouched():
    T = 40
    x = np.zeros((T, 2, 3))
    x[:, 0, 0] = np.sin(np.arange(T) / 3.0)  # a swinging point never held: follows the motion at any acceleration
    p = np.zeros((T, 2))
    p[:, 1] = 1.0  # a still point held throughout
    out = ramped_lock(x, p, FPS, 0.07, None, 3.0)
    assert np.abs(out - x).max() < 1e-9


def test_hold_max_still_caps_the_correction():
    x, p = _held_then_moving(speed=2.0)
    out = blended_lock(x, p, FPS, 0.07, hold_max=0.05, accel=1.0)
    assert np.linalg.norm(out - x, axis=-1).max() <= 0.05 + 1e-9


def test_the_ramp_is_a_trial_not_a_public_field():
    """A rejected opt-in: the public config (and so every report) has no such field; the benchmarks' specs build a
    PostprocTrials, which reaches the lock."""
    from htd_refine.optim.postproc import PostprocConfig
    from htd_refine.optim.postproc_trials import PostprocTrials, with_changes

    assert not hasattr(PostprocConfig(), "release_accel") and "release_accel" not in PostprocConfig().as_dict()
    cfg = with_changes(PostprocConfig(), release_accel=3.0)
    assert isinstance(cfg, PostprocTrials) and cfg.release_accel == 3.0
    assert type(with_changes(PostprocConfig(), release_speed=0.05)) is PostprocConfig


def test_postprocess_reads_the_trial_field():
    """A foot that slides while its cue says planted, post-processed with the ramp, differs from the plain config's
    (the ramp reaches the lock); a PostprocTrials at None equals the plain config bit for bit."""
    import torch

    from htd_refine.optim.postproc import PostprocConfig, postprocess
    from htd_refine.optim.postproc_trials import PostprocTrials
    from tests.helpers.postproc import sliding_foot_case

    body, seq, cues = sliding_foot_case(100)  # planted on frames 20-80, then let go
    d = seq.torch()
    params = {k: d[k] for k in ("global_orient", "body_pose", "transl")}
    kw = dict(optimizer="gn", speed_source="cues", ground=None)
    run = [postprocess(body, params, None, seq.fps, d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), c)[0]
           for c in (PostprocConfig(**kw), PostprocTrials(**kw), PostprocTrials(release_accel=1.0, **kw))]
    assert all(torch.equal(run[0][k], run[1][k]) for k in params)
    assert any(not torch.equal(run[0][k], run[2][k]) for k in params)
