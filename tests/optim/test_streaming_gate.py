"""Issue 27: ``refine --stream`` weights PVA-Net's cues with the same gates as offline (``--cue-gate``)."""
import numpy as np
import pytest
import torch

from htd_refine.optim import RefineConfig, SolverConfig
from htd_refine.optim.stream_replay import sequence_frames
from htd_refine.optim.streaming import StreamingRefiner
from tests.optim.test_streaming import FPS, _walk


def _shaken(T=48):
    """The synthetic walk filmed by a hand-held camera (1.5° of rotation shake at a few Hz), keypoints projected."""
    from scipy.ndimage import gaussian_filter1d
    from scipy.spatial.transform import Rotation

    from htd_refine.conventions import project, world_to_camera

    seq, _, body, gt = _walk(T)
    rng = np.random.default_rng(3)
    s = gaussian_filter1d(rng.normal(size=(T, 3)), 1.5, axis=0)
    dR = Rotation.from_rotvec(np.deg2rad(1.5) * s / s.std()).as_matrix()
    R = np.einsum("tij,tjk->tik", dR, seq.R_w2c).astype(np.float32)
    t = np.einsum("tij,tj->ti", dR, seq.t_w2c).astype(np.float32)
    cam = world_to_camera(torch.as_tensor(gt.coco17, dtype=torch.float64), torch.as_tensor(R, dtype=torch.float64),
                          torch.as_tensor(t, dtype=torch.float64))
    kp = project(cam, torch.as_tensor(seq.K, dtype=torch.float64)).numpy().astype(np.float32)
    return seq.replace(R_w2c=R, t_w2c=t, kp2d=kp), body


@pytest.mark.parametrize("gate", ["camera", "full-share"])
def test_streamed_window_gets_the_offline_gated_confidences(gate):
    """A window covering the whole (short) sequence: the streamed cues carry the offline gate's acc_conf, below 1."""
    from htd_refine.cues.predict import predict_cues

    torch.set_num_threads(1)
    seq, body = _shaken()
    T = seq.num_frames
    offline = predict_cues(seq, body=body, gate=gate)
    assert offline.acc_conf is not None and float(offline.acc_conf.max()) < 1.0  # the gate fired
    cfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False, postproc=False)
    cfg.camera.smoothing = 0.0  # the given camera as it is, offline and streamed
    sr = StreamingRefiner(body, FPS, latency_s=0.5, config=cfg, cues="pva", betas=seq.betas, family=seq.family,
                          cue_gate=gate)
    for f in sequence_frames(seq):
        sr.push(dict(f))
    sr._sigma = 0.0
    got = sr._window_cues(0, T - 1)
    np.testing.assert_allclose(got.acc_conf, offline.acc_conf, atol=2e-3)
    np.testing.assert_allclose(got.acc, offline.acc, atol=2e-3)
    ungated = StreamingRefiner(body, FPS, latency_s=0.5, config=cfg, cues="pva", betas=seq.betas, family=seq.family,
                               cue_gate="off")
    for f in sequence_frames(seq):
        ungated.push(dict(f))
    ungated._sigma = 0.0
    assert ungated._window_cues(0, T - 1).acc_conf is None  # off: PVA-Net's own weights, untouched


def test_stream_default_gate_is_the_offline_default():
    """``refine --stream`` and the library's StreamingRefiner default to the offline default gate ("calibrated")."""
    import inspect

    from htd_refine.pipeline.options import CueOptions

    assert inspect.signature(StreamingRefiner).parameters["cue_gate"].default == CueOptions().gate == "calibrated"
