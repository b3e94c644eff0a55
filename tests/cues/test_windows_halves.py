"""PVA-Net's windows two batches at a time (cues/windows.py, issue 22): from HALVES_MIN_FRAMES frames a lone batch is
cut in two, and the batches run in turn or in two threads with the same bits."""
import threading

import numpy as np
import pytest
import torch

import htd_refine.cues.windows as W
from htd_refine.core.halves import set_halves
from htd_refine.cues.predict import shipped_model_path


def test_window_batches_cut_a_lone_batch_only():
    sizes = {T: [len(g) for g, _ in W.window_batches(T, W.window_starts(T, 64, 32), 64, halves=True)]
             for T in (64, 150, 200, 1000, 1030, 2100)}
    assert sizes == {64: [1], 150: [2, 2], 200: [3, 3], 1000: [16, 15], 1030: [16, 16], 2100: [32, 32, 1]}
    assert [len(g) for g, _ in W.window_batches(1000, W.window_starts(1000, 64, 32), 64)] == [31]
    assert all(L == 64 for _, L in W.window_batches(1000, W.window_starts(1000, 64, 32), 64, halves=True))


@pytest.fixture(scope="module")
def inputs():
    from htd_refine.cues.pva.checkpoint import load_model

    model, _ = load_model(shipped_model_path(), map_location="cpu")
    rng = np.random.default_rng(1)
    T = 400  # 12 windows of 64: one batch, cut into 6 + 6
    kp_feat = rng.normal(size=(T, 17, 4)).astype(np.float32)
    kp_conf = rng.uniform(0.5, 1.0, size=(T, 17)).astype(np.float32)
    d = model.config.init_feat_dim
    init = rng.normal(size=(T, 17, d)).astype(np.float32) if d else None
    return model, kp_feat, kp_conf, init


@pytest.fixture
def restore_halves():
    yield
    set_halves(1)


def test_two_threads_equal_one_bit_for_bit(inputs, monkeypatch, restore_halves):
    model, kp_feat, kp_conf, init = inputs
    started = []
    real = threading.Thread.start
    monkeypatch.setattr(threading.Thread, "start", lambda self: started.append(self.name) or real(self))
    out = {}
    for n in (1, 2):
        set_halves(n)
        started.clear()
        out[n] = W.run_model(model, kp_feat, kp_conf, 64, init_feat=init, return_logstd=True)
        assert bool(started) == (n == 2)
    set_halves(2)
    torch.set_num_threads(2)  # --threads 2: torch's threads split the batches, no second Python thread
    try:
        started.clear()
        out["torch2"] = W.run_model(model, kp_feat, kp_conf, 64, init_feat=init, return_logstd=True)
        assert not started
    finally:
        torch.set_num_threads(1)
    for a, b in zip(out[1], out[2]):
        if a is None:
            assert b is None
            continue
        np.testing.assert_array_equal(a, b)
    assert all(x is None or np.isfinite(x).all() for x in out["torch2"])


def test_cut_batch_equals_one_batch(inputs, monkeypatch):
    model, kp_feat, kp_conf, init = inputs
    cut = W.run_model(model, kp_feat, kp_conf, 64, init_feat=init)
    monkeypatch.setattr(W, "HALVES_MIN_FRAMES", 10**9)  # one batch of 12 windows, as before
    one = W.run_model(model, kp_feat, kp_conf, 64, init_feat=init)
    for a, b in zip(cut, one):
        assert a.shape == b.shape and np.isfinite(a).all()
        assert np.abs(a - b).max() <= 1e-5 * max(1.0, np.abs(b).max())
