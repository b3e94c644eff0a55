"""A streaming window's new frames start at their input plus the previous window's last correction."""
import numpy as np
import torch

from htd_refine.optim import RefineConfig, SolverConfig
from htd_refine.optim.stream_replay import replay
from htd_refine.optim.stream_warm import carry_correction

from .test_streaming import _walk


def test_carry_correction_moves_only_the_new_rows_by_the_last_correction():
    rng = np.random.default_rng(0)
    warm = {"transl": rng.normal(size=(10, 3)), "body_pose": rng.normal(size=(10, 63))}
    raw = {k: rng.normal(size=v.shape[1]) for k, v in warm.items()}
    sol = {k: v + rng.normal(0, 0.1, v.shape) for k, v in raw.items()}
    keep = {k: v.copy() for k, v in warm.items()}
    out = carry_correction(warm, raw, sol, 6)
    for k in warm:
        assert np.array_equal(warm[k], keep[k])  # the caller's arrays are not touched
        assert np.array_equal(out[k][:6], warm[k][:6])
        np.testing.assert_allclose(out[k][6:] - warm[k][6:], np.broadcast_to(sol[k] - raw[k], (4, len(raw[k]))),
                                   atol=1e-12)


def test_carried_start_begins_nearer_the_optimum_and_ends_at_the_same_motion(monkeypatch):
    # the clean walk offset by a steady 8 cm sideways and 0.1 rad of lean (an HMR method's bias, which the
    # keypoints see): a window's new frames starting at the bare input must remove it again; carried
    # forward, they start near their optimum
    import htd_refine.optim.streaming as streaming
    from htd_refine.body import pose_sequence

    seq, cues, body, gt = _walk(T=100, seed=1)
    seq = seq.replace(transl=(gt.transl + np.array([0.08, 0.0, 0.0])).astype(np.float32),
                      global_orient=(gt.global_orient + np.array([0.1, 0.0, 0.0])).astype(np.float32),
                      body_pose=np.asarray(gt.body_pose, np.float32))
    cfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    start: list = []
    solve = streaming.refine

    def recorded(*a, **k):
        res = solve(*a, **k)
        if res.solver:  # a window's LM (the scale probe runs none)
            start.append(res.solver["energy_initial"])
        return res

    monkeypatch.setattr(streaming, "refine", recorded)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    runs, starts = {}, {}
    try:
        for c in (False, True):
            start.clear()
            runs[c] = replay(seq, body, cues, cfg, latency_s=0.5, carry_correction=c)[0]
            starts[c] = list(start)
    finally:
        torch.set_num_threads(n)
    assert starts[True][0] == starts[False][0]  # the first window has nothing to carry
    assert sum(starts[True][1:]) < 0.2 * sum(starts[False][1:]), (starts[False], starts[True])
    j0 = pose_sequence(body, runs[False]).joints.double().numpy()
    j1 = pose_sequence(body, runs[True]).joints.double().numpy()
    assert np.abs(j1 - j0).max() < 5e-3  # the same optimum, reached from another start (m)
