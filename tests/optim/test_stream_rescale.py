"""The stream's second scale calibration (optim/stream_rescale.py): a layout scaled ×0.7 is corrected from the frame
the calibration reaches on, the body's world path continuous there; an exact camera's stream is unchanged."""
import numpy as np
import pytest
import torch

from htd_refine.optim import RefineConfig, SolverConfig
from htd_refine.optim.scale import apply_scale
from htd_refine.optim.stream_replay import replay
from htd_refine.optim.stream_rescale import LayoutRamp, recalibration_frames
from tests.optim.test_streaming import FPS, _walk

T = 150  # 5 s: the second calibration runs at 4 s (120 frames)
CFG = RefineConfig(solver=SolverConfig(method="lm"), progress=False, postproc=False)


@pytest.fixture(scope="module")
def walk150():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _walk(T=T, seed=1)
    finally:
        torch.set_num_threads(n)


def _replay(seq, body, cues, **kw):
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return replay(seq, body, cues, CFG, latency_s=0.5, **kw)
    finally:
        torch.set_num_threads(n)


def _depth(seq, body):
    """Camera-to-pelvis distance per frame (m)."""
    J0 = body.rest_pelvis(None).double().numpy()
    R, t = np.asarray(seq.R_w2c, np.float64), np.asarray(seq.t_w2c, np.float64)
    C = -np.einsum("tji,tj->ti", R, t)
    return np.linalg.norm(np.asarray(seq.transl, np.float64) + J0 - C, axis=-1)


def test_layout_scaled_by_0p7_is_corrected_after_the_switch_with_a_continuous_path(walk150):
    seq, cues, body, gt = walk150
    J0 = body.rest_pelvis(None).double().numpy()
    bad = apply_scale(seq, J0, 0.7)  # the layout (camera centres, pelvis) 0.7x too small about the first camera
    out, sr = _replay(bad, body, cues)
    st = sr.stats
    assert st.scale_first_window == 1.0  # 0.5 s: too short for the offline rules
    r = st.rescale
    assert r is not None and r["calibrated_on_frames"] == recalibration_frames(FPS) == 120
    assert abs(r["scale"] * 0.7 - 1.0) < 0.06, r  # the offline rules on 4 s find the 1/0.7
    assert r["frame"] == 120 - 1 - sr.latency_frames  # the frame due at the push of frame 119
    D = sr.latency_frames
    assert st.emitted_after[:T - D] == list(range(D + 1, T + 1))  # the latency stays exact through the switch
    ref, _ = _replay(bad, body, cues, recalibrate=False)
    early = slice(0, r["frame"])
    for k in ("global_orient", "body_pose", "transl", "t_w2c"):  # frames emitted before the switch: as they were
        assert np.array_equal(getattr(out, k)[early], getattr(ref, k)[early]), k
    end = r["frame"] + r["ramp_frames"]
    d_true = _depth(seq, body)[end:]
    got, kept = np.median(_depth(out, body)[end:] / d_true), np.median(_depth(ref, body)[end:] / d_true)
    assert abs(got - 1.0) < 0.02 and abs(got - 1.0) < 0.5 * abs(kept - 1.0), (got, kept)  # the depth corrected
    # the body's world path is continuous across the switch and the ramp: no pelvis step larger than elsewhere
    pel = np.asarray(out.transl, np.float64)
    step = np.linalg.norm(np.diff(pel, axis=0), axis=1)  # step[i]: frames i -> i+1
    around = step[r["frame"] - 2:end]
    assert around.max() <= 1.5 * np.percentile(step, 95), (around.max(), np.percentile(step, 95))


def test_exact_camera_stream_is_unchanged_by_the_second_calibration(walk150):
    seq, cues, body, _ = walk150
    a, sa = _replay(seq, body, cues)
    b, sb = _replay(seq, body, cues, recalibrate=False)
    assert sa.stats.rescale is not None and sa.stats.rescale["scale"] == 1.0, sa.stats.rescale  # it ran, declined
    assert sb.stats.rescale is None
    for k in ("global_orient", "body_pose", "transl", "t_w2c"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_layout_ramp_starts_on_the_emitted_frame_and_is_one_similarity_after_it():
    rng = np.random.default_rng(0)
    J0 = np.array([0.0, 0.9, 0.0])
    frames = [{"transl": rng.normal(0, 1, 3), "R_w2c": np.eye(3), "t_w2c": rng.normal(0, 1, 3)} for _ in range(12)]
    emitted = {"transl": frames[0]["transl"] + rng.normal(0, 0.1, 3), "R_w2c": np.eye(3),
               "t_w2c": frames[0]["t_w2c"] + rng.normal(0, 0.05, 3)}
    ramp = LayoutRamp.at_switch(1, 4, 0.5, frames[0], emitted, J0)
    # at the last emitted frame (ratio0, weight 0) the map gives what was emitted: pelvis q and camera centre
    p, q = frames[0]["transl"] + J0, emitted["transl"] + J0
    C, Ce = -frames[0]["t_w2c"], -emitted["t_w2c"]  # R = I
    assert np.allclose(ramp.prev[1], q)
    assert np.allclose(q + ramp.ratio0 * (C - p) - ramp.cam_offset, Ce)
    assert np.isclose(ramp.ratio0, 1.0, atol=0.2) and np.linalg.norm(ramp.cam_offset) < 0.3
    assert ramp.ratio_at(4) == 0.5 and ramp.weight(0) == 0.0
    maps = [ramp.map_frame(f, J0) for f in frames[1:]]
    # from the ramp's end on (frame 4), every frame is the same similarity of its input: x -> A + 0.5 (x - B)
    d_in = frames[11]["transl"] - frames[5]["transl"]
    assert np.allclose(maps[10]["transl"] - maps[4]["transl"], 0.5 * d_in)
    c = lambda f: -f["t_w2c"]  # noqa: E731  (R = I)
    assert np.allclose(c(maps[10]) - c(maps[4]), 0.5 * (c(frames[11]) - c(frames[5])))
