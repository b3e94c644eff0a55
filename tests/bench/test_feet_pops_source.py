"""benchmarks/feet_pops_source.py's helpers (issue 21, round 10): the still-frame figures and the init swaps."""
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import feet_pops_source as fps  # noqa: E402

from htd_refine.bench.simulate import MODELS  # noqa: E402


def test_still_figures_count_a_pop_only_where_the_truth_is_still():
    T, fps_ = 30, 30.0
    gt = np.zeros((T, 4, 3))
    gt[15:, 1, 0] = 0.02 * np.arange(T - 15)  # point 1 of the truth moves (0.6 m/s) from frame 15
    pred = gt.copy()
    pred[5:8, 0, 0] += 0.01 * np.arange(3)  # point 0 slides 0.3 m/s for two frames while the truth is still
    pred[20:, 1, 0] += 0.01 * np.arange(T - 20)  # faster where the truth already moves: not a pop
    f = fps.still_figures(pred, gt, fps_)
    assert f["pops"] == 1000.0 * 3 / (T - 1)  # steps 6, 7 (sliding) and 8 (back in one step), per T − 1 steps
    assert 0 < f["err"] < 0.3 and 0 < f["fast"] < 0.1
    assert fps.still_figures(gt, gt, fps_) == {"pops": 0.0, "err": 0.0, "fast": 0.0}


def test_swap_angles_touches_only_the_named_joints():
    T = 12
    rng = np.random.default_rng(0)
    pose = rng.normal(0, 0.3, (T, 63)).astype(np.float32)
    gt = SimpleNamespace(body_pose=rng.normal(0, 0.3, (T, 63)))

    class Seq:
        body_pose = pose

        def replace(self, body_pose):
            return SimpleNamespace(body_pose=body_pose)

    out = fps._swap_angles(Seq(), gt, fps.JOINTS["feet_gt"], False).body_pose.reshape(T, 21, 3)
    ref, src = gt.body_pose.reshape(T, 21, 3), pose.reshape(T, 21, 3)
    feet = fps.JOINTS["feet_gt"]
    others = [j for j in range(21) if j not in feet]
    assert np.allclose(out[:, feet], ref[:, feet], atol=1e-6) and np.array_equal(out[:, others], src[:, others])
    low = fps._swap_angles(Seq(), gt, feet, True).body_pose.reshape(T, 21, 3)
    assert np.array_equal(low[:, others], src[:, others])
    assert np.abs(np.diff(low[:, feet], axis=0)).mean() < np.abs(np.diff(src[:, feet], axis=0)).mean()


def test_init_exact_zeroes_every_error_size_of_both_models():
    for init in ("tram", "gvhmr"):
        m = MODELS[init](**{k: 0.0 for k in fps._float_fields(MODELS[init]())})
        assert fps._float_fields(m) and all(getattr(m, k) == 0.0 for k in fps._float_fields(m))
        assert set(fps.WHITE[init]) <= set(fps._float_fields(m)) and set(fps.BIAS) <= set(fps._float_fields(m))
