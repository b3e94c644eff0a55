"""A stream window's refine() skips the result's energy evaluations (StreamingConfig.report_energies=False)."""
import numpy as np
import torch

from htd_refine.cues.cues import Cues
from htd_refine.optim import RefineConfig, SolverConfig, StreamingConfig, refine

from .test_streaming import _walk


def test_window_without_report_energies_gives_the_same_motion_and_no_energies():
    seq, cues, body, _ = _walk(T=40, seed=2)
    c = Cues(**{k: getattr(cues, k) for k in ("kp2d", "kp2d_conf", "vel", "acc")}, fps=cues.fps)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        res = {flag: refine(seq, body, c, RefineConfig(solver=SolverConfig(method="lm"), progress=False,
                                                      streaming=StreamingConfig(fixed_frames=6,
                                                                                report_energies=flag)))
               for flag in (True, False)}
    finally:
        torch.set_num_threads(n)
    for k in ("global_orient", "body_pose", "transl", "t_w2c"):
        assert np.array_equal(getattr(res[True].sequence, k), getattr(res[False].sequence, k)), k
    assert res[True].final and res[True].final_before_postproc  # the default reports them
    assert res[False].final == {} and res[False].final_before_postproc == {}
    assert res[False].initial == res[True].initial  # the initial terms still name the history's columns
    assert res[False].history.keys() == res[True].history.keys()
