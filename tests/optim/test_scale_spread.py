"""optim/scale_spread: the keypoint-size scale's per-frame spread, and the rejected trial that declines within it."""
import numpy as np
import torch

from htd_refine.optim.scale import ScaleResult
from htd_refine.optim.scale_spread import decline_within_spread, keypoint_size_ratios, log_median_se


def test_the_median_s_standard_error_grows_with_scatter_and_with_correlated_frames():
    rng = np.random.default_rng(0)
    white = np.exp(0.05 * rng.standard_normal(400))
    st = log_median_se(white)
    assert st["n"] == 400 and abs(st["mad_sigma"] - 0.05) < 0.01 and abs(st["rho"]) < 0.15
    assert log_median_se(np.exp(0.10 * rng.standard_normal(400)))["se_log"] > 1.5 * st["se_log"]
    slow = np.exp(0.05 * np.repeat(rng.standard_normal(40), 10))  # ten frames share each error
    s2 = log_median_se(slow)
    assert s2["rho"] > 0.8 and s2["n_eff"] < 0.2 * 400 and s2["se_log"] > 2 * st["se_log"]
    assert log_median_se(np.ones(2)) == {"n": 2}


def _scene(T=45, k=1.2):
    """A body of 17 points 4 m in front of an identity camera and keypoints ``k`` times its projected size."""
    rng = np.random.default_rng(1)
    J = np.concatenate([rng.uniform(-0.3, 0.3, (T, 17, 2)), np.full((T, 17, 1), 4.0)], -1)
    R, t = np.broadcast_to(np.eye(3), (T, 3, 3)).copy(), np.zeros((T, 3))
    K = np.broadcast_to(np.array([[1000.0, 0, 500], [0, 1000.0, 500], [0, 0, 1]]), (T, 3, 3)).copy()
    uv = J[..., :2] / J[..., 2:] * 1000.0 + 500.0
    c = uv.mean(1, keepdims=True)
    kp = c + (uv - c) / k * np.exp(0.01 * rng.standard_normal((T, 1, 1)))
    return J, R, t, K, kp, np.ones((T, 17))


def test_ratios_read_the_size_mismatch_and_the_trial_declines_only_within_its_spread():
    J, R, t, K, kp, conf = _scene()
    r, n = keypoint_size_ratios(J, R, t, K, kp, conf)
    assert n == 45 and abs(np.median(r) - 1.2) < 0.01

    class _Cues:
        kp2d, kp2d_conf = kp, conf

    d = {"R_w2c": torch.as_tensor(R), "t_w2c": torch.as_tensor(t), "K": torch.as_tensor(K)}
    coco = torch.as_tensor(J)
    res = decline_within_spread(ScaleResult(scale=1.2, method="keypoint size"), coco, d, _Cues, 30.0, 5.0)
    assert res.scale == 1.2 and res.evidence["spread"]["z"] > 5 and "spread_declined" not in res.evidence
    far = decline_within_spread(ScaleResult(scale=1.2, method="keypoint size"), coco, d, _Cues, 30.0, 1e6)
    assert far.scale == 1.0 and far.evidence["spread_declined"] and far.reason.startswith("declined")
    kept = ScaleResult(scale=1.2, method="velocity")  # not a keypoint-size scale: left alone
    assert decline_within_spread(kept, coco, d, _Cues, 30.0, 1e6) is kept and kept.scale == 1.2
    long_clip = decline_within_spread(ScaleResult(scale=1.2, method="keypoint size"), coco, d, _Cues, 5.0, 1e6)
    assert long_clip.scale == 1.2  # 45 frames at 5 fps: 9 s, not a short clip
