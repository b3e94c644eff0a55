"""Sliding-window PVA-Net inference over a whole sequence (the network's own windows, overlapping by half,
blended with triangular weights; see :mod:`htd_refine.cues.predict` for why).

Arrays are numpy in, numpy out: keypoint features ``(T,17,F)``, confidences ``(T,17)``; velocities in m/s and
accelerations in m/s² in the model's ``dyn_frame``.
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import torch


def window_starts(T: int, window: int, stride: int) -> list[int]:
    """Start frames of overlapping windows covering 0..T-1 (the last one ends at T)."""
    if T <= window:
        return [0]
    starts = list(range(0, T - window + 1, stride))
    if starts[-1] != T - window:
        starts.append(T - window)
    return starts


def _blend_weights(n: int) -> np.ndarray:
    return np.minimum(np.arange(1, n + 1), np.arange(n, 0, -1)).astype(np.float64)


#: windows of equal length run through the network together, this many at a time (one forward per window
#: cost 0.32 s of CPU at 1,000 frames, batches of them 0.14 s; the batch bounds the activations' memory)
WINDOW_BATCH = 32

#: from this many frames on (CPU), the batches run two at a time through :func:`htd_refine.core.halves.in_two` (in
#: two threads where the solver's halves run at once, else in turn: the same bits), and a sequence that fits one
#: batch is cut into two (issue 22: ≈ 0.05 s of the main thread at 1,000 frames); as the solver's halves
#: (``optim/blocktri_split.MIN_FRAMES``), shorter clips and stream windows keep one batch
HALVES_MIN_FRAMES = 200


def window_batches(T: int, starts, window: int, halves: bool = False) -> list[tuple[list[int], int]]:
    """(starts, length) of each batch: consecutive windows of equal length, ``WINDOW_BATCH`` at most. With
    ``halves`` a lone batch of 4 or more windows is cut into two (the first the larger): a batch of one window
    rounds differently from the same window in a batch (measured: 3.4e-5 on the 1,000-frame walk's velocities),
    batches of 2 or more, as far as measured, do not (tests/cues/test_windows_halves.py)."""
    starts = list(starts)
    length = [min(T, s + window) - s for s in starts]
    out, i = [], 0
    while i < len(starts):
        k = i + 1
        while k < len(starts) and k - i < WINDOW_BATCH and length[k] == length[i]:
            k += 1
        out.append((starts[i:k], length[i]))
        i = k
    if halves and len(out) == 1 and len(out[0][0]) >= 4:
        (group, L), = out
        h = (len(group) + 1) // 2
        out = [(group[:h], L), (group[h:], L)]
    return out


def _forward(model, feats: dict, group: list, L: int, device: str):
    """The network's denormalised output for one batch of windows (no autograd graph, in whichever thread)."""
    with torch.no_grad():
        b = {k: torch.from_numpy(np.stack([v[s:s + L] for s in group])).float().to(device)
             for k, v in feats.items() if v is not None}
        return model.denormalize(model(b))


def _batched_windows(model, feats: dict, T: int, starts, window: int, device: str):
    """(s, e, one window's denormalised output) for every start in order; full-length windows in batches, two
    batches at a time from ``HALVES_MIN_FRAMES`` frames on (CPU)."""
    from ..core.halves import in_two

    two = T >= HALVES_MIN_FRAMES and torch.device(device).type == "cpu"
    batches = window_batches(T, starts, window, halves=two)
    step = 2 if two else 1
    # torch's own threads (``--threads N`` ≥ 2) split each batch already: a second Python thread on top of them
    # oversubscribed the cores (slower in 3 of 4 pairs at load 1.5–1.9); in turn is the same bits
    pair_run = in_two if torch.get_num_threads() == 1 else (lambda top, bottom: (top(), bottom()))
    for i in range(0, len(batches), step):
        pair = batches[i:i + step]
        if len(pair) == 2:
            (a, La), (b, Lb) = pair
            outs = pair_run(lambda: _forward(model, feats, a, La, device),
                            lambda: _forward(model, feats, b, Lb, device))
        else:
            outs = (_forward(model, feats, *pair[0], device),)
        for (group, L), out in zip(pair, outs):
            for j, s in enumerate(group):
                yield s, s + L, _one(out, j)


def _one(out, j: int):
    """Item j of a batched network output, as a batch of one (every tensor field sliced, None kept)."""
    import dataclasses

    return dataclasses.replace(out, **{f.name: getattr(out, f.name)[j:j + 1] for f in dataclasses.fields(out)
                                       if isinstance(getattr(out, f.name), torch.Tensor)})


@torch.no_grad()
def run_model(model, kp_feat: np.ndarray, kp_conf: np.ndarray, window: int, stride: Optional[int] = None,
              device: str = "cpu", init_feat: Optional[np.ndarray] = None, cam_feat: Optional[np.ndarray] = None,
              return_logstd: bool = False):
    """Sliding-window inference. kp_feat (T,17,F), kp_conf (T,17) [, init_feat (T,17,F2), cam_feat (T,F3)] ->
    kp2d_norm (T,17,2), vel, acc (T,17,3) physical [, vel_logstd, acc_logstd (T,17) normalized units, or
    None without uncertainty heads]. Velocity / acceleration are in the model's ``dyn_frame``."""
    T = kp_feat.shape[0]
    stride = stride or max(1, window // 2)
    acc_kp = np.zeros((T, 17, 2))
    acc_v = np.zeros((T, 17, 3))
    acc_a = np.zeros((T, 17, 3))
    acc_lv = np.zeros((T, 17))
    acc_la = np.zeros((T, 17))
    has_unc = False
    wsum = np.zeros((3, T))  # blend weights of kp / vel / acc
    model.eval()
    feats = {"kp_feat": kp_feat, "kp_conf": kp_conf, "init_feat": init_feat, "cam_feat": cam_feat}
    for s, e, out in _batched_windows(model, feats, T, window_starts(T, window, stride), window, device):
        w = _blend_weights(e - s)
        # A window's first frame has no velocity, its first/last no acceleration: let a
        # neighbouring window that covers those frames decide them.
        wv, wa = w.copy(), w.copy()
        if s > 0:
            wv[0] = wa[0] = 1e-6
        if e < T:
            wa[-1] = 1e-6
        acc_kp[s:e] += out.kp2d[0].double().cpu().numpy() * w[:, None, None]
        acc_v[s:e] += out.vel[0].double().cpu().numpy() * wv[:, None, None]
        acc_a[s:e] += out.acc[0].double().cpu().numpy() * wa[:, None, None]
        if out.vel_logstd is not None and out.acc_logstd is not None:
            has_unc = True
            acc_lv[s:e] += out.vel_logstd[0].double().cpu().numpy() * wv[:, None]
            acc_la[s:e] += out.acc_logstd[0].double().cpu().numpy() * wa[:, None]
        wsum[:, s:e] += np.stack((w, wv, wa))
    res = ((acc_kp / wsum[0, :, None, None]).astype(np.float32), (acc_v / wsum[1, :, None, None]).astype(np.float32),
           (acc_a / wsum[2, :, None, None]).astype(np.float32))
    if not return_logstd:
        return res
    if not has_unc:
        return res + (None, None)
    return res + ((acc_lv / wsum[1, :, None]).astype(np.float32), (acc_la / wsum[2, :, None]).astype(np.float32))
