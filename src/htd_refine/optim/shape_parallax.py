"""Parallax evidence for the body-shape estimate: a planted foot seen from a metric camera that moves.

:func:`htd_refine.optim.shape.estimate_shape` measures bone lengths in the image against the body placed at the
init's depth, so an init placed k× too far makes the subject look k× too large. Without a ground
(:mod:`.shape_floor`) or a height, a given camera that *moves* still measures depth: a foot planted on the floor is
still in the world while the camera's centre travels a metric baseline, and the rays of its ankle keypoint from
those centres meet at the foot (triangulation). Its depth against the init's ankle depth at the same frames is the
init's depth error, independent of it and of the floor's height.

Only for a camera that is given (not recovered from the roots: such a camera moves with the init's own depth, so
it would find the init's depth by construction). A static camera has no baseline and gives nothing (the estimate
stays the 2D one). A stance is a run of frames where the ankle keypoint stays on the point its ray meets at the
init's depth, projected by a later frame's camera (:func:`.shape_floor._ankle_speed`'s ``"world"`` test, with the
init's depth instead of a floor; over ``gap`` frames), at least :data:`MIN_RUN` frames long. Each stance is
triangulated by least squares over its rays, each ray's error the keypoint's angular noise times its range; the
stance's depth variance follows from that geometry, so a short baseline weighs little.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..conventions import world_to_camera
from .shape_floor import ANKLES, _ankle_speed, _camera_rows, _rows

#: shortest stance (frames) triangulated
MIN_RUN = 6
#: the keypoints' angular noise assumed per ray (px at the focal length), at least this much whatever the stance's
#: own residual
MIN_PX = 2.0


@dataclass
class ParallaxDepth:
    """Outcome of :func:`parallax_depth_factor`: the init's depth / the triangulated one (log-precision weighted over
    stances), its standard error in log, and how many stances and frames gave it."""

    factor: float = 1.0
    sigma: float = float("inf")  # standard error of log(factor)
    stances: int = 0
    frames: int = 0
    reason: str = ""
    rows: tuple = ()  # the rows of ``idx`` the stances used


def _runs(mask: np.ndarray, min_run: int, breaks=()) -> list[np.ndarray]:
    """Index arrays of the runs of consecutive True in ``mask`` at least ``min_run`` long; a run also ends before each
    index of ``breaks`` (a gap in the frames)."""
    out, start, brk = [], None, set(int(b) for b in breaks)
    for i, m in enumerate(list(mask) + [False]):
        if i in brk and start is not None:
            if i - start >= min_run:
                out.append(np.arange(start, i))
            start = None
        if m and start is None:
            start = i
        elif not m and start is not None:
            if i - start >= min_run:
                out.append(np.arange(start, i))
            start = None
    return out


def _triangulate(c: np.ndarray, u: np.ndarray, r: np.ndarray):
    """(P (3,), A (3,3)): the point nearest the rays ``c + s u`` (unit ``u``), each weighted by 1 / ``r``², and the
    normal matrix A = Σ (I − u uᵀ) / r² (the point's covariance is σ_angle² A⁻¹)."""
    eye = np.eye(3)
    proj = eye[None] - u[:, :, None] * u[:, None, :]
    w = 1.0 / np.maximum(r, 1e-6) ** 2
    A = np.einsum("t,tij->ij", w, proj)
    b = np.einsum("t,tij,tj->i", w, proj, c)
    return np.linalg.solve(A, b), A


def parallax_depth_factor(seq, body, idx: np.ndarray, betas=None, min_conf: float = 0.5, speed: float = 0.25,
                          min_run: int = MIN_RUN, min_px: float = MIN_PX,
                          min_baseline_deg: float = 1.0, motion_m: float = 0.02, corr: float = 0.5, gap: int = 3,
                          max_run: int = 30, max_miss_px: float = 4.0, trim: bool = False,
                          detail: "list | None" = None) -> ParallaxDepth:
    """The init's depth error from triangulated stances (module docstring) over the frames ``idx`` (consecutive
    frames are needed: a stance is a run of them). ``betas``: the body posed with the init (the caller's 2D
    estimate). A stance counts where its rays span at least ``min_baseline_deg`` (the largest angle between two of
    them seen from the point). ``gap``: the planted test measures the keypoint's motion over this many frames (the
    keypoints' noise over one frame is 0.1-0.3 m/s at 3-6 m). A run longer than ``max_run`` frames is cut into
    pieces, each triangulated alone, and a piece whose rays miss their point by more than ``max_miss_px`` (rms, px)
    is a foot that moved and is dropped. ``detail``: a list that gets one dict per stance (``side``, ``rows`` of
    ``idx``, ``log_factor``, ``sigma``, ``span_deg``, ``miss_px``; benchmarks/shape_parallax.py)."""
    res = ParallaxDepth()
    T = seq.num_frames
    if seq.kp2d is None or T < 2:
        res.reason = "no 2D keypoints"
        return res
    idx = np.asarray(idx)
    n = len(idx)
    nxt = np.minimum(idx + gap, T - 1)
    out = _rows(seq, body, idx, betas)
    ankles = out.coco17[:, list(ANKLES)].double().cpu().numpy()
    R, t, K, c, kp, conf = _camera_rows(seq, idx)
    logs, sigs, spans, rngs, frames, used = [], [], [], [], 0, []
    for side in (0, 1):
        j = ANKLES[side]
        z_init = world_to_camera(ankles[:, side], R, t)[:, 2]
        uv, uv1 = kp[idx, j], kp[nxt, j]
        ok = (conf[idx, j] >= min_conf) & (conf[nxt, j] >= min_conf) & (nxt == idx + gap) & np.isfinite(uv).all(-1)
        ok &= np.isfinite(uv1).all(-1) & (z_init > 0.1)
        fin = np.isfinite(uv).all(-1)
        d_cam = np.einsum("tij,tj->ti", np.linalg.inv(K), np.concatenate((np.where(fin[:, None], uv, 0.0),
                                                                          np.ones((n, 1))), -1))  # z = 1
        d_w = np.einsum("tji,tj->ti", R, d_cam)  # world direction, scaled so its camera depth is 1
        p_init = c + np.where(ok, z_init, 0.0)[:, None] * d_w  # the ray's point at the init's depth
        v = _ankle_speed(seq, nxt, uv, uv1, (nxt - idx, z_init, K[:, 0, 0]), p_init, "world")
        ok &= v < speed
        seen = np.isfinite(uv).all(-1) & (conf[idx, j] >= min_conf)
        for g in range(1, min(gap, n - 1) + 1):  # a row's speed is measured to gap frames on: they are in its stance
            ok[g:] |= ok[:-g] & seen[g:] & (idx[g:] - idx[:-g] == g)
        runs = _runs(ok, min_run, np.flatnonzero(np.diff(idx) != 1) + 1)
        runs = [c for r in runs for c in np.array_split(r, int(np.ceil(len(r) / max_run)))]  # a foot that moves
        for run in runs:  # within a long run is caught by its piece's miss
            st = _stance(run, c, d_w, z_init, R, t, K, min_baseline_deg, max_miss_px, min_px, trim, min_run)
            if st is None:
                continue
            logs.append(st["log_factor"])
            sigs.append(st["sigma"])
            spans.append(st["span_deg"])
            rngs.append(st["range_m"])
            if detail is not None:
                detail.append({"side": side, "rows": st["rows"], "log_factor": st["log_factor"], "sigma": st["sigma"],
                               "span_deg": st["span_deg"], "miss_px": st["miss_px"]})
            frames += len(st["rows"])
            used.extend(int(r) for r in st["rows"])
    if not logs:
        res.reason = "no stance seen from a moving camera (a static camera has no baseline)"
        return res
    res.factor, res.sigma = _combined(logs, sigs, spans, rngs, motion_m, corr)
    res.stances, res.frames, res.rows = len(logs), frames, tuple(sorted(set(used)))
    return res


def _stance(run, c, d_w, z_init, R, t, K, min_baseline_deg: float, max_miss_px: float, min_px: float,
            trim: bool = False, min_run: int = MIN_RUN):
    """One stance's rows ``run`` triangulated: a dict of ``log_factor`` (log of the init's depth / the triangulated
    one, median over the rows), ``sigma`` (its standard error), ``span_deg`` (the rays' largest angle seen from the
    point), ``range_m``, ``miss_px`` (the rays' rms miss of the point) and ``rows`` (the rows used); None where the
    stance gives no evidence (a camera that does not move, parallel rays, a point behind the camera, too small a
    span, rays that do not meet). ``c`` (n,3) camera centres, ``d_w`` (n,3) ray directions scaled to camera depth 1,
    ``z_init`` (n,) the init's ankle depth (m), ``R``/``t``/``K`` the camera rows (:func:`.shape_floor._camera_rows`).
    ``trim``: where the rays miss by more than ``max_miss_px``, the end row (first or last) whose ray misses most is
    dropped and the rest triangulated again, down to ``min_run`` rows: a planted ankle moves at heel strike and toe
    off, the ends of its stance, and is still in between."""
    run = np.asarray(run)
    while True:
        fit = _fit(run, c, d_w, z_init, R, t, K)
        if fit is None:
            return None
        P, A, u, miss, zc = fit
        f_px = float(np.median(K[run, 0, 0]))
        rms = float(np.sqrt(np.mean(miss**2)))
        if rms * f_px <= max_miss_px:
            break
        if not trim or len(run) <= min_run:  # the rays do not meet: the foot moved
            return None
        run = run[1:] if miss[0] >= miss[-1] else run[:-1]
    to_c = c[run] - P
    to_c /= np.linalg.norm(to_c, axis=-1, keepdims=True)
    span = float(np.degrees(np.arccos(np.clip((to_c @ to_c.T).min(), -1.0, 1.0))))
    if span < min_baseline_deg:
        return None
    # the stance's angular noise: its rays' rms miss of P (px at the focal length), at least min_px
    s_ang = max(rms, min_px / f_px)
    ubar = u.mean(0) / np.linalg.norm(u.mean(0))
    var_range = float(ubar @ np.linalg.solve(A, ubar)) * s_ang**2
    rng = float(np.median(np.linalg.norm(P - c[run], axis=-1)))
    return {"log_factor": float(np.median(np.log(z_init[run] / zc))), "sigma": float(np.sqrt(var_range) / rng),
            "span_deg": span, "range_m": rng, "miss_px": rms * f_px, "rows": run}


def _fit(run, c, d_w, z_init, R, t, K):
    """``(P, A, u, miss, zc)``: the rows ``run``'s rays (unit ``u``) triangulated (:func:`_triangulate`), each ray's
    angular miss of P (rad) and P's depth in each row's camera (m); None for a camera that does not move, parallel
    rays or a point behind the camera."""
    if float(np.ptp(c[run], axis=0).max()) < 1e-3:  # a camera that does not move: no baseline (and rays that may
        return None                                 # all be one, a singular system)
    u = d_w[run] / np.linalg.norm(d_w[run], axis=-1, keepdims=True)
    try:
        P, A = _triangulate(c[run], u, z_init[run] * np.linalg.norm(d_w[run], axis=-1))
    except np.linalg.LinAlgError:  # parallel rays
        return None
    if not np.isfinite(P).all():
        return None
    zc = world_to_camera(np.broadcast_to(P, (len(run), 3)), R[run], t[run])[:, 2]
    if not (zc > 0.1).all():
        return None
    miss = np.linalg.norm(np.cross(P - c[run], u), axis=-1) / np.linalg.norm(P - c[run], axis=-1)
    return P, A, u, miss, zc


def _combined(logs: list, sigs: list, spans: list, rngs: list, motion_m: float, corr: float) -> tuple[float, float]:
    """(factor, sigma of its log): the stances' log factors combined by precision, their spread beyond their noise
    inflating the error."""
    lg, sg, sp = np.array(logs), np.array(sigs), np.array(spans)
    # a planted ankle still moves (heel strike, roll-off) by about motion_m: over a stance whose rays span a small
    # angle that is a depth error of motion_m / (range x span), and a following camera makes it one-signed across
    # stances, so part of it (corr) does not average out
    mot = motion_m / np.maximum(np.array(rngs) * np.radians(sp), 1e-6)
    w = 1.0 / (sg**2 + mot**2)
    m = float((w * lg).sum() / w.sum())
    chi2 = float((w * (lg - m) ** 2).sum())
    infl = max(1.0, np.sqrt(chi2 / (len(lg) - 1))) if len(lg) > 1 else 1.0  # stances that disagree beyond their noise
    return float(np.exp(m)), float(np.hypot(infl / np.sqrt(w.sum()), corr * float((w * mot).sum() / w.sum())))


@dataclass(frozen=True)
class ParallaxRule:
    """How much of the parallax factor the shape estimate applies: :class:`~.shape_floor.FloorRule`'s combination of
    the measure and the init's depth by their precisions, with the measure's standard error
    ``sqrt(sys_sigma² + sigma²)``."""

    init_sigma: float = 0.02
    sys_sigma: float = 0.01
    z: float = 0.5
    heavy: float = 0.5
    min_stances: int = 2
    speed: float = 0.25  # m/s: the planted test (parallax_depth_factor's)
    gap: int = 3  # frames the planted test's motion is measured over
    max_run: int = 30  # frames of one triangulated piece of a stance
    max_miss_px: float = 4.0  # rms miss of a piece's rays beyond which the foot moved
    min_run: int = MIN_RUN
    motion_m: float = 0.02  # a planted ankle's own motion over a stance (parallax_depth_factor's)
    corr: float = 0.5  # its share that does not average out over stances
    max_error: float = 0.1  # a factor beyond 1 ± this is no init's depth error: not used (the floor's bound)
    trim: bool = False  # a piece whose rays miss: its ends dropped until they meet (parallax_depth_factor's)
    transport: bool = False  # the factor carried to every frame by the 2D size factor (shape_depth._transported)

    def rays(self) -> dict:
        """:func:`parallax_depth_factor`'s options from this rule."""
        return {"speed": self.speed, "min_run": self.min_run, "motion_m": self.motion_m, "corr": self.corr,
                "gap": self.gap, "max_run": self.max_run, "max_miss_px": self.max_miss_px, "trim": self.trim}

    def applied(self, pd: ParallaxDepth) -> float:
        if pd.stances < self.min_stances or not np.isfinite(pd.sigma) or abs(pd.factor - 1.0) > self.max_error:
            return 1.0
        s = float(np.hypot(self.sys_sigma, pd.sigma))
        lk = float(np.log(pd.factor))
        lk = float(np.sign(lk)) * max(abs(lk) - self.z * s, 0.0)
        p = self.init_sigma**2 + self.heavy * lk**2
        return float(np.exp(lk * p / (p + s**2)))


__all__ = ["ParallaxDepth", "ParallaxRule", "parallax_depth_factor", "MIN_RUN"]
