"""The camera policy: ``camera_smoothing="auto"`` smooths only cameras recovered from roots."""

import numpy as np
import pytest
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import world_to_camera
from htd_refine.cues.cues import cues_from_joints_cam
from htd_refine.optim import CameraConfig, RefineConfig, SolverConfig, refine
from htd_refine.optim.camera import (
    FROM_ROOTS,
    GIVEN,
    STATIC,
    apply_camera_policy,
    camera_smoothing_sigma,
    camera_source,
    parse_camera_smoothing,
)
from tests.helpers.walks import coco, shaky_walk


@pytest.fixture(scope="module")
def scene():
    body = SkeletonBody("smpl")
    clean = shaky_walk()
    d = clean.torch()
    Jc = world_to_camera(torch.as_tensor(coco(body, clean)), d["R_w2c"].double(), d["t_w2c"].double())
    return body, clean, cues_from_joints_cam(Jc.numpy(), clean.K, clean.fps)


def test_parse_and_sigma_rules():
    seq = shaky_walk(T=8)
    assert parse_camera_smoothing("auto") == "auto" and parse_camera_smoothing("2.5") == 2.5
    for bad in ("-1", "x", float("nan")):
        with pytest.raises(ValueError):
            parse_camera_smoothing(bad)
    assert camera_source(seq) == GIVEN  # unknown origin counts as given: never altered by auto
    assert camera_smoothing_sigma("auto", seq) == 0.0
    assert camera_smoothing_sigma("auto", seq.replace(meta={"camera": FROM_ROOTS})) == 3.0
    assert camera_smoothing_sigma("auto", seq.replace(meta={"camera": STATIC})) == 0.0
    assert (
        camera_smoothing_sigma(1.5, seq) == 1.5
        and camera_smoothing_sigma(0, seq.replace(meta={"camera": FROM_ROOTS})) == 0.0
    )


def test_given_camera_is_bit_identical_under_auto(scene):
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.02, meta={"camera": GIVEN})
    out, info = apply_camera_policy(noisy, "auto")
    assert out is noisy and info["camera_smoothing_sigma_frames"] == 0.0 and info["camera_source"] == GIVEN
    res = refine(noisy, body, cues.replace(vel=None, acc=None), RefineConfig(solver=SolverConfig(iters=5),
                                                                             progress=False))
    assert np.array_equal(res.sequence.R_w2c, noisy.R_w2c) and np.array_equal(res.sequence.t_w2c, noisy.t_w2c)
    assert res.camera == {"camera_source": GIVEN, "camera_smoothing": "auto", "camera_smoothing_sigma_frames": 0.0,
                          "camera_refine": "auto", "camera_refined": False}
    assert res.report()["camera"]["camera_source"] == GIVEN


def test_recovered_camera_is_smoothed_under_auto(scene):
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.02, meta={"camera": FROM_ROOTS})
    res = refine(noisy, body, cues.replace(vel=None, acc=None), RefineConfig(solver=SolverConfig(iters=5),
                                                                             progress=False))
    assert res.camera["camera_smoothing_sigma_frames"] == 3.0 and res.camera["camera_source"] == FROM_ROOTS
    R0, R1 = noisy.R_w2c.astype(np.float64), res.sequence.R_w2c.astype(np.float64)
    assert not np.allclose(R0, R1, atol=1e-5)
    # smoother: the frame-to-frame rotation change (second difference) drops
    d2 = lambda R: np.abs(R[2:] - 2 * R[1:-1] + R[:-2]).mean()  # noqa: E731
    assert d2(R1) < 0.5 * d2(R0)


def test_exact_shaky_camera_metrics_not_worse_under_auto(scene):
    """On an exact hand-held camera, auto (untouched) is at least as good as forcing the low-pass."""
    body, clean, cues = scene
    noisy = shaky_walk(noise=0.03, meta={"camera": GIVEN})
    Jgt = coco(body, clean)
    errs = {}
    for setting in ("auto", 0.0, 3.0):
        res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(iters=200), progress=False, postproc=False,
                                                     camera=CameraConfig(smoothing=setting)))
        errs[setting] = np.linalg.norm(coco(body, res.sequence) - Jgt, axis=-1).mean()
    init = np.linalg.norm(coco(body, noisy) - Jgt, axis=-1).mean()
    assert errs["auto"] < init
    assert errs["auto"] <= errs[0.0] + 1e-9, errs  # the same run: a given camera is not touched under auto
    assert errs["auto"] < errs[3.0], errs  # measured 8.7 vs 19.0 mm
