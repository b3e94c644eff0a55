"""End to end on the ``slam`` camera source: refine() recovers a layout scaled by 0.8 / 1.25.

A synthetic walk, a hand-held camera, a TRAM-like init carrying the SLAM camera (the true one
with drift) whose whole layout is scaled by 0.8 or 1.25, simulated PVA-like cues: refine() with
scale calibration must find 1/s within 5 % and end with a lower WA-MPJPE than without it; on
the exact camera (s = 1) it must leave the scale at 1.
"""
import numpy as np
import pytest

from htd_refine.bench.simulate import apply_camera_source
from htd_refine.optim import RefineConfig, ScaleConfig, SolverConfig, refine
from tests.helpers.slam import _wa

T, ITERS = 150, 60


@pytest.mark.parametrize("layout_scale", [0.8, 1.25])
def test_slam_layout_scale_is_recovered_end_to_end(slam_setup, layout_scale):
    body, gt, scene, base, cues = slam_setup
    J0 = body.rest_pelvis().detach().double().numpy()
    init = apply_camera_source(base, scene, "slam", np.random.default_rng(40), J0, scale=layout_scale)
    assert init.meta["camera_scale"] == layout_scale
    on = refine(init, body, cues, RefineConfig(solver=SolverConfig(iters=ITERS), progress=False))
    off = refine(init, body, cues, RefineConfig(solver=SolverConfig(iters=ITERS), progress=False,
                                                scale=ScaleConfig(calibration=False)))
    assert on.scale * layout_scale == pytest.approx(1.0, abs=0.05), on.scale_info
    assert on.scale_info["method"] == "keypoint size"
    assert on.guard["scale_check"]["kept"], on.guard["scale_check"]  # the true scale lowers the solve's energy
    wa_on, wa_off = _wa(body, gt, scene, on.sequence), _wa(body, gt, scene, off.sequence)
    assert wa_on < wa_off, (wa_on, wa_off)  # measured 39-40 against 89-117 mm (100 iterations)


def test_exact_camera_keeps_scale_one(slam_setup):
    body, gt, scene, base, cues = slam_setup
    J0 = body.rest_pelvis().detach().double().numpy()
    init = apply_camera_source(base, scene, "exact", np.random.default_rng(40), J0)
    res = refine(init, body, cues, RefineConfig(solver=SolverConfig(iters=0), postproc=False, progress=False))
    assert res.scale == 1.0, res.scale_info
