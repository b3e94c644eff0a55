"""benchmarks/stress_root_depth.py's candidates and headroom (issue 25, twelfth pass)."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import stress_root_depth as srd  # noqa: E402
import stress_root_depth_table as tab  # noqa: E402

from htd_refine.body.skeleton import SkeletonBody  # noqa: E402
from tests.helpers.walks import make_walk  # noqa: E402


def _root_cam(body, seq):
    return srd._cam(srd._joints(body, seq)[:, 0], seq.R_w2c, seq.t_w2c)


def test_along_ray_sets_the_root_depth_and_keeps_its_ray():
    body = SkeletonBody("smpl")
    seq = make_walk(T=20)
    c0 = _root_cam(body, seq)
    d0 = np.linalg.norm(c0, axis=-1)
    target = d0 * (1.0 + 0.1 * np.sin(np.arange(20) / 3.0))  # ±10 %, varying over time
    c1 = _root_cam(body, srd.along_ray(seq, body, target))
    np.testing.assert_allclose(np.linalg.norm(c1, axis=-1), target, rtol=1e-4)
    ray0, ray1 = c0 / d0[:, None], c1 / np.linalg.norm(c1, axis=-1)[:, None]
    assert np.abs(ray0 - ray1).max() < 1e-4  # the root's projection is kept
    assert np.abs(np.asarray(seq.transl) - np.asarray(srd.along_ray(seq, body, d0).transl)).max() < 1e-4


def test_depth_targets_follow_the_init_profile_within_the_trust_region():
    d_init = np.array([4.0, 4.2, 4.4, 4.6])
    d_ref = np.array([3.0, 3.3, 3.2, 3.8])  # the refined level is lower and its profile differs
    t = srd.depth_targets(d_init, d_ref)
    ratio = t["ray_init"] / d_init
    assert np.ptp(ratio) < 1e-12 and 0.7 < ratio[0] < 0.8  # the init's profile at the refined mean level
    for name, tau in (("ray_tau2", 0.02), ("ray_tau5", 0.05)):
        dev = np.log(t[name] / t["ray_init"])
        assert np.abs(dev).max() <= tau + 1e-12
        inside = np.abs(np.log(d_ref / t["ray_init"])) <= tau
        np.testing.assert_allclose(t[name][inside], d_ref[inside])  # untouched inside the region


def test_headroom_reads_each_check_against_its_limit():
    row = {"guard": {"reprojection_px_mean": (100.0, 10.0, 102.1), "velocity_residual_mps": (0.2, 0.3, 0.3),
                     "path_check": {"path_from_input_pct": 4.0}, "scale_check": {"path_disagreement_pct": 1.5},
                     "status": "ok"},
           "split": {"depth_ref_m": 3.0, "depth_init_m": 4.0, "logdepth_profile_change": 0.01,
                     "rte_err_along_axis_ref": 0.9},
           "start_move_m": 1.0, "start_misfit_rel": None}
    h = tab.headroom(row)
    assert abs(h["reprojection_px_mean"] - 10.0 / 102.1) < 1e-12 and h["velocity_residual_mps"] == 1.0
    assert h["path_check"] == 2.0 and h["two_run"] == 0.5  # over the 2 % and 3 % thresholds
    assert abs(h["depth_move_pct"] + 25.0) < 1e-9 and np.isnan(h["jitter"]) and np.isnan(h["start_misfit_rel"])
