"""The contact IK's default stopping tolerance (postproc.IK_FTOL, 1e-5 since issue 22 round 6): it stops where a
tightly converged IK would be within a fraction of a millimetre, after no more Gauss–Newton systems."""
import numpy as np
import torch

from htd_refine.optim.contacts import contact_points
from htd_refine.optim.postproc import IK_FTOL, PostprocConfig, contact_ik, postprocess
from tests.helpers.postproc import sliding_foot_case


def _ik(ftol):
    body, seq, cues = sliding_foot_case(60)  # the left ankle slides from frame 20 on, its cue says planted
    d = seq.torch()
    params = {k: d[k] for k in ("global_orient", "body_pose", "transl")}
    cfg = PostprocConfig(optimizer="gn", speed_source="cues", ground=None)
    new, st = postprocess(body, params, None, seq.fps, d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), cfg,
                          ik_ftol=ftol)
    with torch.no_grad():
        o, o0 = body(new["global_orient"], new["body_pose"], new["transl"]), body(*(params[k] for k in params))
    return st, torch.cat((o.joints, o.coco17), 1).numpy(), torch.cat((o0.joints, o0.coco17), 1).numpy()


def test_default_ik_tolerance_is_within_a_fraction_of_a_millimetre_of_a_converged_ik():
    st, X, X_in = _ik(None)  # the default
    st_tight, X_tight, _ = _ik(1e-10)
    assert np.linalg.norm(X_tight - X_in, axis=-1).max() > 5e-3  # the IK moves the sliding leg (m)
    assert np.linalg.norm(X - X_tight, axis=-1).max() < 2e-4  # m (0.024 mm measured)
    assert st["ik_full_iters"] <= st_tight["ik_full_iters"]
    assert st["ik_stop"] == "ftol"


def test_contact_ik_default_tolerance_is_ik_ftol():
    body, seq, _ = sliding_foot_case(30)
    d = seq.torch()
    params = {k: d[k] for k in ("global_orient", "body_pose", "transl")}
    with torch.no_grad():
        o = body(params["global_orient"], params["body_pose"], params["transl"])
    targets = contact_points(o).detach().clone()
    targets[10:, 0] += torch.tensor([0.0, 0.0, 0.02], dtype=targets.dtype)  # pull one point 2 cm
    p = torch.zeros(30, 8, dtype=targets.dtype)
    p[10:, 0] = 1.0
    cfg = PostprocConfig(optimizer="gn")
    a, sa = contact_ik(body, params, None, targets, p, cfg)
    b, sb = contact_ik(body, params, None, targets, p, cfg, ftol=IK_FTOL)
    for k in a:
        assert torch.equal(a[k], b[k])
    assert sa == sb
