"""The contact IK on a stream window's head (postproc._ik_head, StreamingConfig.ik_frames): what a window emits
is what the whole window's IK gives, within a few micrometres; the frames after the head keep their values."""
import numpy as np
import torch

from htd_refine.optim.postproc import PostprocConfig, postprocess
from tests.helpers.postproc import sliding_foot_case

T, HEAD, MARGIN = 60, 40, 6  # the window, the frames its IK solves, the margin (streaming.IK_MARGIN)


def _run(ik_frames, fixed=0):
    body, seq, cues = sliding_foot_case(T)  # the left ankle slides from frame 20 on, its cue says planted
    d = seq.torch()
    params = {k: d[k] for k in ("global_orient", "body_pose", "transl")}
    cfg = PostprocConfig(optimizer="gn", speed_source="cues", ground=None, fixed_frames=fixed)
    new, st = postprocess(body, params, None, seq.fps, d["R_w2c"], d["t_w2c"], torch.as_tensor(cues.vel), cfg,
                          ik_frames=ik_frames)
    with torch.no_grad():
        o, o0 = body(new["global_orient"], new["body_pose"], new["transl"]), body(*(params[k] for k in params))
    return params, new, st, torch.cat((o.joints, o.coco17), 1).numpy(), torch.cat((o0.joints, o0.coco17), 1).numpy()


def test_ik_head_equals_the_whole_window_on_the_frames_it_owns():
    params, full, st_full, X_full, X_in = _run(None)
    _, head, st, X, _ = _run(HEAD)
    assert st["ik_frames"] == HEAD and "ik_frames" not in st_full
    for k in params:  # after the head: the refined values, exactly
        assert torch.equal(head[k][HEAD:], params[k][HEAD:])
    moved = np.linalg.norm(X_full[20:HEAD] - X[20:HEAD], axis=-1)
    own = np.linalg.norm(X_full[:HEAD - MARGIN] - X[:HEAD - MARGIN], axis=-1)
    corr = np.linalg.norm(X_full[20:HEAD - MARGIN] - X_in[20:HEAD - MARGIN], axis=-1)
    assert corr.max() > 5e-3  # the IK does move the sliding leg there (what the head must reproduce)
    assert own.max() < 2e-5, own.max()  # m (1.3 µm measured): the frames a window emits
    assert own.max() < moved.max()  # ... closer than the head's own last frames, which see no future


def test_ik_head_keeps_pinned_frames():
    params, head, _, _, _ = _run(HEAD, fixed=8)
    for k in params:
        assert torch.equal(head[k][:8], params[k][:8])
