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


def test_carried_start_takes_fewer_steps_to_the_same_motion():
    # the walk's init is offset by a steady 8 cm (an HMR method's depth bias): a window's new frames
    # starting at the bare input must remove it again; carried forward, they start near their optimum
    seq, cues, body, _ = _walk(T=100, seed=1)
    seq = seq.replace(transl=(seq.transl + np.array([0.0, 0.0, 0.08], np.float32)))
    cfg = RefineConfig(solver=SolverConfig(method="lm"), progress=False)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        runs = {c: replay(seq, body, cues, cfg, latency_s=0.5, carry_correction=c) for c in (False, True)}
    finally:
        torch.set_num_threads(n)
    (bare, s0), (carried, s1) = runs[False], runs[True]
    assert s1.stats.lm_steps[0] == s0.stats.lm_steps[0]  # the first window has nothing to carry
    assert sum(s1.stats.lm_steps[1:]) < sum(s0.stats.lm_steps[1:]), (s0.stats.lm_steps, s1.stats.lm_steps)
    from htd_refine.body import pose_sequence

    j0 = pose_sequence(body, bare).joints.double().numpy()
    j1 = pose_sequence(body, carried).joints.double().numpy()
    assert np.abs(j1 - j0).max() < 5e-3  # the same optimum, reached from another start (m)
