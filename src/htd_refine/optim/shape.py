"""The subject's body shape from the input itself, where the input's shape coefficients cannot be used.

GVHMR writes SMPL-X ``betas`` (10), TRAM and WHAM SMPL ``betas`` (10); the open body has its own
shape space (:class:`~htd_refine.body.skeleton.SkeletonBody`: ``stature`` then 5 principal
directions). Coefficients of another model mean nothing to it, and refining with the mean shape
refines a tall or short person with average proportions. :func:`estimate_shape` measures the
subject instead:

* the initialization is posed with the body's mean shape and projected by its own camera (the
  camera-space placement the HMR chose, i.e. its depth, which the HMR fitted to its own body);
* for each COCO-17 bone (upper arms, forearms, thighs, shins, shoulder and hip widths, torso
  sides), the ratio of the detected 2D length to the projected one, in every frame where both
  ends are confident and the projected bone is long enough not to be foreshortened to noise;
  the median over the sequence is the bone's length factor;
* the body's shape coefficients are fitted (a few Gauss–Newton steps, 6 unknowns) so that its
  rest-pose bone lengths are the mean shape's times those factors, with a ridge prior on the
  non-stature directions; the stature factor is bounded (``bounds``).

This is the measurement the keypoint-size scale calibration
(:func:`htd_refine.optim.scale.scale_from_keypoint_size`) makes for the whole body, done before
it: once the body has the subject's size, the calibration finds the projected and detected sizes
equal and keeps the layout scale at 1 unless the layout is wrong by more than the shape can
explain. From 2D keypoints alone a wrong metric layout (a body placed too far) and a small subject
look the same for a body scaled uniformly; the HMR's own depth decides, as it did when the HMR fitted its
body. Opt-in (``depth_prior`` > 0): a free depth factor under a prior, so that the shape space's
proportions (a subject ×1.1 the mean stature has shins ×1.15 and thighs ×1.08, which no depth error
does) decide part of the split.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import partial
from typing import Optional

import numpy as np
import torch

from ..body.betas import betas_apply
from ..conventions import project, world_to_camera
from .shape_bones import BONES, _bone_lengths, _bone_targets, _rest_coco
from .shape_depth import NO_FLOOR_FROM_ROOTS, floor_corrected, parallax_corrected
from .shape_floor import FloorRule
from .shape_parallax import ParallaxRule

#: round 5's dead band of the floor evidence with a known ground (``estimate_shape(floor_deadband=...)``; refine uses
#: :data:`FLOOR_RULE` since round 6): tuned on seeds 0-2 with the true floor and the exact camera (docs/results.md)
FLOOR_DEADBAND = 0.04
#: the floor evidence's rays (round 5, tuned on seeds 0-2 with the true floor and the exact camera, seeds 3-4 held
#: out; docs/results.md): every planted foot of a frame, not only the lower one, weighted by tan(ray angle below the
#: horizon), whose depth the camera's pitch and the floor's height mislead less
FLOOR_FEET, FLOOR_PITCH_WEIGHT = "both", 1.0
#: round 6: how much of the floor's depth factor ``refine --ground y=H`` applies, from the rays' count and spread
#: (:class:`~.shape_floor.FloorRule`; replaces the ±4 % dead band and the 24 planted frames there; tuned on seeds 0-2,
#: seeds 3-5 held out, docs/results.md "Body shape")
FLOOR_RULE = FloorRule()
#: **off**: carry the rays' depth factor from the frames where a foot is planted to every frame by the 2D size factor's
#: variation (an HMR's depth error drifts and the rays see only their frames: seed 5's worst task;
#: :func:`~.shape_floor.ray_depth_factor`'s ``frame_size``). Not the default: the 2D size factor also varies with the
#: init's pose error, which it carries as depth. Round 7 (the image's planted test): seed 0's mean 0.49 -> 0.57 %.
#: Round 9 (round 8's planted test): tuned seeds 0-2 worst 2.54/2.06/1.73 -> 2.54/1.99/1.52 %, but held out, fresh
#: seed 8 1.52 -> 2.55 % (14 tasks worse, 3 better) and seed 9 2.04 -> 2.04 % (8 worse, 5 better) (docs/results.md
#: "Body shape", round 9)
FLOOR_TRANSPORT = False
#: round 8: a foot is planted where its ray's floor point, projected by the next frame's camera, stays on its keypoint
#: ("world"), not where the keypoint stays still in the image ("image", rounds 4-7): a moving camera moved planted
#: feet in the image, so the rays saw only its slow frames and missed a depth error that drifts (seed 5's worst task).
#: The same rays with a static camera. Tuned on seeds 0-2, seeds 3-5 and 7 held out (docs/results.md "Body shape")
FLOOR_STILL = "world"
#: round 10: where no ground is given and the camera is given (not from the roots), stances of a planted foot
#: triangulated from the moving camera measure the init's depth (:mod:`.shape_parallax`); how much of it is applied
PARALLAX_RULE = ParallaxRule()
#: whether ``shape_for_input`` takes that evidence by default: yes since round 10, by the rule written before the
#: fresh seeds 10/11 were run (the check's no-ground row: worst 3.66 / 4.00 % either way, mean 1.65 / 1.68 ->
#: 1.45 / 1.61 %, no task worse by more than 0.11 points, WA-MPJPE 1.006x / 1.006x the true shape's; docs/results.md
#: "Body shape", round 10)
PARALLAX = True


@dataclass
class ShapeEstimate:
    """Outcome of :func:`estimate_shape`: ``betas`` (None = keep the mean shape) and why."""

    betas: Optional[np.ndarray] = None
    stature: float = 1.0  # mean bone-length factor of the fitted body against the mean shape
    bone_factors: dict = field(default_factory=dict)  # "i-j": median detected / projected length
    frames: int = 0
    reason: str = ""
    depth_factor: float = 1.0  # the init's depth error the floor evidence found (2D factors divided by it)
    floor: str = ""  # what the floor evidence did (htd_refine.optim.shape_floor)
    height_m: Optional[float] = None  # the standing height given by the user (htd_refine.optim.shape_height)
    parallax: str = ""  # what the parallax evidence did (htd_refine.optim.shape_parallax)

    def as_dict(self) -> dict:
        d = asdict(self)
        if not self.parallax:  # not asked for: the record as before it existed
            d.pop("parallax")
        if not self.floor:  # the floor evidence was not asked for: the record as before it existed
            d.pop("floor")
            if self.height_m is None:
                d.pop("depth_factor")
        if self.height_m is None:
            d.pop("height_m")
        d["betas"] = None if self.betas is None else [float(v) for v in np.asarray(self.betas).reshape(-1)]
        return d


def betas_usable(body, betas) -> bool:
    """The rule of :func:`htd_refine.body.pose_sequence` (:func:`~htd_refine.body.betas.betas_apply`)."""
    return betas_apply(body, None if betas is None else np.asarray(betas))


def _incam_rows(seq, idx: np.ndarray) -> Optional[dict]:
    """``global_orient``/``transl`` of the HMR's camera-frame root (``meta['incam']``) at ``idx``, where the camera
    is given (not recovered from the roots) and the record covers every frame; else None.

    A given camera's world can be scaled against the subject (a monocular SLAM's metric scale, the benchmark's
    ``--camera-source slam``: the whole layout ×0.7–1.3): the body placed through that world and camera is then
    that much too far or near, which the bone factors would take for the subject's size. The camera-frame root
    is the HMR's own depth. A camera recovered from the roots reproduces that root by construction (GVHMR):
    the world path is kept there (unchanged results)."""
    from .camera import FROM_ROOTS, camera_source

    inc = seq.meta.get("incam")
    if not isinstance(inc, dict) or camera_source(seq) == FROM_ROOTS:
        return None
    go, tr = inc.get("global_orient"), inc.get("transl")
    T = seq.num_frames
    if go is None or tr is None or np.shape(go) != (T, 3) or np.shape(tr) != (T, 3):
        return None
    go, tr = np.asarray(go, np.float32)[idx], np.asarray(tr, np.float32)[idx]
    if not (np.isfinite(go).all() and np.isfinite(tr).all()):
        return None
    n = len(idx)
    return {"global_orient": go, "transl": tr, "R_w2c": np.tile(np.eye(3, dtype=np.float32), (n, 1, 1)),
            "t_w2c": np.zeros((n, 3), np.float32)}


def _bone_factors(seq, body, res: ShapeEstimate, min_conf: float, min_px: float, min_frames: int,
                  max_frames: int) -> tuple[dict, list, np.ndarray]:
    """Per bone, the median detected/projected length factor of the mean-shape body (bones seen in
    ≥ ``min_frames`` frames, factor in (0.25, 4)), the indices of those bones in :data:`BONES`, and each used
    frame's 2D size factor (:func:`_frame_size`); sets ``res.frames``."""
    from ..body import pose_sequence

    T = seq.num_frames
    idx = np.unique(np.linspace(0, T - 1, min(T, max_frames)).round().astype(int))
    sub = seq.replace(**{k: np.asarray(getattr(seq, k))[idx] for k in ("global_orient", "body_pose", "transl", "R_w2c",
                                                                      "t_w2c", "kp2d", "kp2d_conf")},
                      K=np.asarray(seq.K)[idx] if np.ndim(seq.K) == 3 else seq.K, betas=None)
    inc = _incam_rows(seq, idx)
    if inc is not None:  # the HMR's own camera-frame placement: a given camera's world scale does not enter
        Jc = pose_sequence(body, sub.replace(**inc)).coco17.detach().cpu().double().numpy()
    else:
        cw = pose_sequence(body, sub).coco17.detach().cpu().double().numpy()
        Jc = world_to_camera(cw, np.asarray(sub.R_w2c, np.float64), np.asarray(sub.t_w2c, np.float64))
    K = np.asarray(sub.K, np.float64)
    K = np.broadcast_to(K, (len(idx), 3, 3)) if K.ndim == 2 else K
    z = Jc[..., 2]
    uv = project(Jc, K, 0.1, near="unit", full_k=True)
    kp = np.asarray(sub.kp2d, np.float64)
    conf = np.ones(kp.shape[:2]) if sub.kp2d_conf is None else np.asarray(sub.kp2d_conf, np.float64)
    ok = np.isfinite(kp).all(-1) & np.isfinite(conf) & (conf >= min_conf) & (z > 0.1)
    factors, used, per = {}, [], []
    for bi, (i, j) in enumerate(BONES):
        lp = np.linalg.norm(uv[:, i] - uv[:, j], axis=-1)
        ld = np.linalg.norm(np.where(ok[:, i, None], kp[:, i], 0) - np.where(ok[:, j, None], kp[:, j], 0), axis=-1)
        m = ok[:, i] & ok[:, j] & (lp > min_px)
        f = float(np.median(ld[m] / lp[m])) if m.any() else float("nan")
        if m.sum() >= min_frames and 0.25 < f < 4.0:  # a factor outside is not this body's bone (degenerate keypoints)
            factors[f"{i}-{j}"] = f
            used.append(bi)
            per.append(np.where(m, ld / np.maximum(lp, 1e-9) / f, np.nan))
        res.frames = max(res.frames, int(m.sum()))
    return factors, used, (np.stack(per, 1) if per else np.full((len(idx), 0), np.nan))


#: the legs (thighs, shins: a standing subject's are near vertical, so an init's pose error foreshortens them least)
LEG_BONES = ((11, 13), (13, 15), (12, 14), (14, 16))


def _frame_size(per: np.ndarray, used: list, which=True, min_bones: int = 3) -> np.ndarray:
    """(n,) each frame's 2D size factor: the median over the bones measured in it (at least ``min_bones``; of the
    ``used`` bones, the :data:`LEG_BONES` only for ``which="legs"``, then at least 2) of their detected / projected
    length over that bone's own median (``per``, (n, len(used)), from :func:`_bone_factors`); NaN elsewhere. The
    subject's size is constant, so its variation is the init's depth's (:func:`~.shape_floor.ray_depth_factor`'s
    ``frame_size``)."""
    if which == "legs":
        keep = [k for k, b in enumerate(used) if BONES[b] in LEG_BONES]
        per, min_bones = per[:, keep], 2
    n = per.shape[0]
    if per.shape[1] == 0:
        return np.full(n, np.nan)
    r = per
    ok = np.isfinite(r).sum(1) >= min_bones
    out = np.full(n, np.nan)
    out[ok] = np.nanmedian(r[ok], 1)
    return out


def _fit_betas(body, factors: dict, used: list, prior: float, robust: float = 0.0,
               reweights: int = 3, depth_prior: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Shape coefficients (S,) float64 whose rest bone lengths are the mean shape's (``L0``, returned too)
    times ``factors``, with a ridge ``prior`` on the non-stature coefficients (LBFGS).

    robust > 0: iteratively reweighted with the Cauchy weight 1 / (1 + (e / robust)²) of each bone's
    relative residual e, so one bone the init's pose cannot measure (a shoulder width under a lagging
    yaw: 0.82 against 0.94–1.06 for the other bones of one GVHMR-like clip) does not pull the stature.

    depth_prior > 0: the fitted lengths are multiplied by a free factor exp(u), one per sequence, with the
    prior ``depth_prior · u²``: the init's depth error along its rays (an HMR's few per cent) scales every
    bone factor alike, so a uniform part of the factors is shared between the subject's size and that
    error, and the shape space's proportions (shins grow faster than thighs with stature) decide the split.
    """
    f64 = torch.float64
    target, L0 = _bone_targets(body, factors, used)
    S = int(body.num_betas)
    reg = torch.full((S,), float(prior), dtype=f64)
    reg[0] = 0.0
    w = torch.ones(len(used), dtype=f64)
    beta0 = torch.zeros(S, dtype=f64)
    u0 = torch.zeros(1, dtype=f64)
    for _ in range(1 + (reweights if robust > 0 else 0)):
        beta = beta0.clone().requires_grad_(True)
        u = u0.clone().requires_grad_(depth_prior > 0)
        opt = torch.optim.LBFGS([beta, u] if depth_prior > 0 else [beta], lr=1.0, max_iter=100,
                                tolerance_grad=1e-10, tolerance_change=1e-12, line_search_fn="strong_wolfe")

        def closure():
            opt.zero_grad()
            L = _bone_lengths(_rest_coco(body, beta.to(body.dtype))).to(f64)[used]
            if depth_prior > 0:
                L = L * torch.exp(u)
            loss = (w * (L / target - 1.0) ** 2).sum() / w.sum() + (reg * beta**2).sum()
            if depth_prior > 0:
                loss = loss + depth_prior * u.square().sum()
            loss.backward()
            return loss

        opt.step(closure)
        beta0, u0 = beta.detach(), u.detach()
        if robust > 0:
            with torch.no_grad():
                e = _bone_lengths(_rest_coco(body, beta0.to(body.dtype))).to(f64)[used] * torch.exp(u0) / target - 1.0
            w = 1.0 / (1.0 + (e / robust) ** 2)
    return beta0, L0


def _unmeasurable(seq, body, height: Optional[float]) -> str:
    """Why the subject cannot be measured at all ("" where it can): no shape space, or no keypoints and no height."""
    if not getattr(body, "num_betas", 0):
        return "the body has no shape space"
    if seq.kp2d is None and height is None:
        return "no 2D keypoints to measure the subject from"
    return ""


def _refit(body, factors: dict, used: list, prior: float, robust: float, depth_prior: float, k: float) -> torch.Tensor:
    """The shape fitted to the 2D bone factors divided by ``k``, a measured depth error of the init (the floor's or
    the parallax's, :mod:`.shape_depth`)."""
    return _fit_betas(body, {key: v / k for key, v in factors.items()}, used, prior, robust, depth_prior=depth_prior)[0]


def _bounded(body, b: torch.Tensor, L0: torch.Tensor, bounds: tuple[float, float], res: ShapeEstimate):
    """``(b, stature)``: the coefficients scaled back so the stature factor is within ``bounds`` (the space is
    linear in them; ``res.reason`` says so), or as they are."""
    f64 = torch.float64
    with torch.no_grad():
        def stature(bb):
            return float((_bone_lengths(_rest_coco(body, bb.to(body.dtype))).to(f64) / L0).mean())

        st = stature(b)
        lo, hi = bounds
        if not (lo <= st <= hi):
            goal = min(max(st, lo), hi)
            a, c = 0.0, 1.0
            for _ in range(40):
                mid = 0.5 * (a + c)
                (a, c) = (mid, c) if (stature(b * mid) - goal) * (st - goal) < 0 else (a, mid)
            b, st = b * a, stature(b * a)
            res.reason = f"stature factor bounded to {bounds}"
    return b, st


def estimate_shape(seq, body, *, min_conf: float = 0.5, min_px: float = 25.0, min_frames: int = 10,
                   min_bones: int = 6, bounds: tuple[float, float] = (0.8, 1.2), prior: float = 0.05,
                   max_frames: int = 600, deadband: float = 0.04, robust: float = 0.03,
                   depth_prior: float = 0.0, floor: bool = False, max_depth_error: float = 0.1,
                   floor_weight: float = 1.0, floor_y: float = 0.0, floor_deadband: float = 0.0,
                   floor_feet: str = FLOOR_FEET, floor_pitch_weight: float = FLOOR_PITCH_WEIGHT,
                   floor_rule=None, floor_transport=False, floor_still: str = "image",
                   height: Optional[float] = None, parallax=None) -> ShapeEstimate:
    """Shape coefficients of ``body`` for the subject of ``seq`` from its 2D keypoints (module docstring).

    seq: a :class:`~htd_refine.sequence.MotionSequence` with ``kp2d (T,17,2)`` px and ``kp2d_conf``; its world
    parameters and camera give the projected mean-shape body. min_conf: keypoint confidence for a bone end; min_px:
    shortest projected bone used (px); min_frames: frames a bone needs; min_bones: bones needed; bounds: of the
    stature factor; prior: ridge weight on the non-stature coefficients; max_frames: frames used (evenly spaced);
    deadband: a fitted body whose mean bone-length factor is within ±deadband of 1 keeps the mean shape (``betas``
    None): on the dev pool, subjects of the mean stature were estimated at 0.966–1.020
    (benchmarks/shape_estimate.py), and on real GVHMR demo 1 an estimate of 1.034 refined slightly worse. robust:
    Cauchy scale of the bones' relative residuals in the shape fit (:func:`_fit_betas`; 0 = plain least squares, as
    before): tuned on the dev pool's seed 0, where it cut the mean bone error of ×0.9 / ×1.1 subjects from 1.34 to
    1.21 %; on the held-out seed 1 from 1.27 to 0.70 % and the worst task's from 4.6 to 2.1 %. depth_prior: weight
    of the prior on the log depth factor of the init (:func:`_fit_betas`; 0 = the init's depth is exact: the
    default). **Opt-in.** 0.1, tuned on the dev pool's seed 0 (0.01–1 tried; 0.05–0.1 best), cut the worst task's
    mean bone error of ×0.9 / ×1.0 / ×1.1 subjects from 3.82 to 2.69 %; held out, seed 1 2.14 → 2.47 %, seed 2 5.13
    → 3.81 % (benchmarks/shape_estimate.py --depth-prior 0.1). It is not the default because the benchmark's
    subjects follow the shape space's stature direction exactly, so their proportions are informative by
    construction; a subject whose keypoints are uniformly 1.12× the mean body's (tests/test_cli_paths_matrix.py) was
    estimated ×1.063 with it (×1.12 without): a uniform size is taken half for a depth error. floor: **opt-in**
    floor evidence (:mod:`.shape_floor`, :func:`.shape_depth.floor_corrected`): where the camera is not recovered
    from the roots, planted-foot rays meeting the floor y = 0 measure the init's depth error and the 2D factors are
    divided by it (within ±``max_depth_error``; beyond, the 2D estimate is kept and ``floor`` says so);
    ``floor_weight``: the share of that depth error applied (in log). Not the default: it is only as good as the
    camera's pitch and the world's y = 0 being the floor the feet stand on, and with the camera recovered from the
    roots (GVHMR, the benchmark's default) it has no independent evidence (docs/results.md, "Body shape").
    ``floor_y``: the floor's height (m, world y; the benchmark's y = 0 is its clip's lowest foot point, up to 12 cm
    below where its feet stand). ``floor_deadband``: a depth error the floor finds within ±it is not applied (round
    5's :data:`FLOOR_DEADBAND`). ``floor_rule``: a :class:`~.shape_floor.FloorRule` (the share from the rays' count
    and spread, :func:`shape_for_input`'s since round 6; replaces ``floor_weight`` and the dead band).
    ``floor_feet``, ``floor_pitch_weight``: which planted feet's rays and how they are weighted
    (:func:`~htd_refine.optim.shape_floor.ray_depth_factor`; "lower", 0 = round 4's rule; ``floor_transport``: its
    ``frame_size``, :data:`FLOOR_TRANSPORT`; ``floor_still``: its planted test ``still``, :data:`FLOOR_STILL`).
    height: the subject's standing height (m), given by the user: the stature is fixed to it, the other shape
    directions fitted to the keypoints (:mod:`.shape_height`); the floor, bounds and dead band do not apply.
    parallax: a :class:`~.shape_parallax.ParallaxRule` (None: not asked for): where the floor is not used and the
    camera is given, stances of a planted foot triangulated from the camera's motion correct the init's depth by the
    share the rule applies (:func:`.shape_depth.parallax_corrected`; ``parallax`` says what it did).
    """
    res = ShapeEstimate(reason=_unmeasurable(seq, body, height))
    if res.reason:
        return res
    factors, used, per = ({}, [], None) if seq.kp2d is None else _bone_factors(seq, body, res, min_conf, min_px,
                                                                               min_frames, max_frames)
    res.bone_factors = factors
    if height is not None:  # the user's standing height fixes the size (htd_refine.optim.shape_height)
        from .shape_height import estimate_with_height

        return estimate_with_height(seq, body, res, height, factors, used, prior, robust, min_bones)
    if len(used) < min_bones:
        res.reason = (f"only {len(used)} of {len(BONES)} bones seen confidently in ≥ {min_frames} frames "
                      f"(need {min_bones})")
        return res
    b, L0 = _fit_betas(body, factors, used, prior, robust, depth_prior=depth_prior)
    refit = partial(_refit, body, factors, used, prior, robust, depth_prior)
    if floor and bool(torch.isfinite(b).all()):
        b = floor_corrected(seq, body, res, b, refit, max_frames, max_depth_error, floor_weight, ground_y=floor_y,
                            deadband=floor_deadband, rule=floor_rule,
                            rays={"feet": floor_feet, "pitch_weight": floor_pitch_weight, "still": floor_still,
                                  "frame_size": _frame_size(per, used, floor_transport) if floor_transport else None})
    if parallax is not None and not floor and bool(torch.isfinite(b).all()):
        b = parallax_corrected(seq, body, res, b, refit, max_frames, parallax,
                               frame_size=_frame_size(per, used) if getattr(parallax, "transport", False) else None)
    b, st = _bounded(body, b, L0, bounds, res) if bool(torch.isfinite(b).all()) else (b, float("nan"))
    if not np.isfinite(st):
        res.reason = "the shape fit did not converge"
        return res
    res.stature = st
    if abs(st - 1.0) < deadband:
        res.reason = f"x{st:.3f} is within the ±{deadband:.0%} dead band of the estimate"
        return res
    res.betas = b.numpy().astype(np.float32)
    return res


def shape_for_input(seq, body, height: Optional[float] = None, ground: Optional[float] = None,
                    parallax: Optional[bool] = None):
    """``(seq, message)``: ``seq`` with the body's own shape where the input's ``betas`` cannot be used, or
    with its stature fixed to a given standing ``height`` (m; :mod:`.shape_height`).

    ``ground``: a floor height (m, world y) the user gave (``refine --ground y=H`` passes it: a user who gives
    the ground knows it). With it and a camera that is given (not recovered from the roots), the estimate takes
    the floor evidence (:func:`estimate_shape` ``floor=True``, its share from :data:`FLOOR_RULE`): planted-foot
    rays meeting that floor correct the init's depth by as much as their count and spread make them worth. A camera
    recovered from the roots moves with the init's depth: no floor evidence there. With a SLAM camera (1° of
    rotation drift) the dev pool's floor evidence made more tasks worse than better (docs/results.md, *Body
    shape*): the floor is only as good as the camera's pitch.

    ``parallax`` (None: :data:`PARALLAX`): without a ground or a height and with a given camera, stances of a
    planted foot triangulated from the camera's own motion correct the init's depth (:mod:`.shape_parallax`, its
    share from :data:`PARALLAX_RULE`); a static camera gives nothing.

    Inputs whose coefficients fit the body (or that carry none) are returned unchanged, with
    message None, unless a height is given. Otherwise the shape is estimated (:func:`estimate_shape`) and
    ``seq.betas`` replaced; the message says so in one line, or that the mean shape is used and why.
    ``seq.meta['shape']`` records the estimate (the report and the output npz carry it).
    """
    if height is None and (seq.betas is None or betas_usable(body, seq.betas)):
        return seq, None
    n = 0 if seq.betas is None else np.asarray(seq.betas).size
    src = "" if height is not None else (f"the input's {n} {seq.family.upper()} shape coefficients do not fit the "
                                         f"open body ({body.num_betas})")
    floor = {}
    if height is None and ground is not None and np.isfinite(ground):
        from .camera import FROM_ROOTS, camera_source

        if camera_source(seq) != FROM_ROOTS:
            floor = {"floor": True, "floor_y": float(ground), "floor_rule": FLOOR_RULE,
                     "floor_transport": FLOOR_TRANSPORT, "floor_still": FLOOR_STILL}
    par = PARALLAX if parallax is None else parallax
    if par and height is None and not floor and (ground is None or not np.isfinite(ground)):
        from .camera import FROM_ROOTS, camera_source

        if camera_source(seq) != FROM_ROOTS:
            floor = {"parallax": PARALLAX_RULE}
    est = estimate_shape(seq, body, height=height, **floor)
    if height is None and ground is not None and np.isfinite(ground) and "floor" not in floor:  # the record says why
        est.floor = NO_FLOOR_FROM_ROOTS
    how = "estimated from 2D keypoints" if height is None else f"stature from the given height {height:.3f} m"
    info = {"from": how if est.betas is not None else "mean shape", "input_betas": n, **est.as_dict()}
    alone = _size_unmeasured(seq, height, est)
    if alone:
        info["size"] = alone
    meta = {**seq.meta, "shape": info}
    if seq.betas is not None:
        meta["source_betas"] = np.asarray(seq.betas, np.float32).reshape(-1)
    seq = seq.replace(betas=est.betas, meta=meta)
    if est.betas is None:
        return seq, f"shape: {src}; the body's mean shape ({est.reason})" + (f"; {alone}" if alone else "")
    if height is not None:
        return seq, f"shape: {est.reason}: bone lengths x{est.stature:.3f} the mean"
    return seq, (f"shape: {src}; estimated from the 2D keypoints ({len(est.bone_factors)} bones over "
                 f"{est.frames} frames): bone lengths x{est.stature:.3f} the mean"
                 + (f", {est.reason}" if est.reason else "")
                 + (f"; {est.floor}, corrected" if est.floor and est.depth_factor != 1.0 else "")
                 + (f"; {est.parallax}, corrected" if est.parallax and est.depth_factor != 1.0 else "")
                 + (f"; {alone}" if alone else ""))


def _size_unmeasured(seq, height: Optional[float], est) -> str:
    """One clause where nothing but the HMR's own depth measured the subject's size ("" where a height, a floor or
    the parallax of a moving given camera did): with no ground and no height, a camera recovered from the roots
    moves with that depth and a static camera has no baseline (docs/results.md, "Body shape")."""
    if height is not None or est.depth_factor != 1.0 or not est.bone_factors:
        return ""
    from .camera import FROM_ROOTS, camera_source

    if camera_source(seq) == FROM_ROOTS:
        why = "the camera is recovered from the roots"
    elif est.floor:
        why = "the floor's rays did not correct it"
    elif est.parallax.startswith("no parallax evidence"):
        why = "no ground, and the camera gives no baseline"
    else:
        why = "no ground, and the moving camera's stances were within their noise"
    return f"size from the HMR's depth alone ({why}; --height M measures it)"


def shape_fields(seq) -> dict:
    """Extra output-npz fields of a sequence whose shape :func:`shape_for_input` replaced: ``shape_source``
    (how), ``height_m`` (a given standing height, m) and ``source_betas`` (the input's own coefficients, which the
    GVHMR / WHAM / AMASS writers hand back to tools of that model); empty when the shape was not replaced."""
    info = seq.meta.get("shape")
    if not info:
        return {}
    out = {"shape_source": np.str_(info["from"])}
    if info.get("height_m") is not None:  # the standing height the user gave (m): refine --height
        out["height_m"] = np.float64(info["height_m"])
    if seq.meta.get("source_betas") is not None:
        out["source_betas"] = np.asarray(seq.meta["source_betas"], np.float32)
    return out


__all__ = ["ShapeEstimate", "estimate_shape", "shape_for_input", "shape_fields", "betas_usable", "BONES"]
