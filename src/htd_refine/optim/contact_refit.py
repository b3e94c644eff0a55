"""The soft contact term's ground refitted to the *solved* feet (issue 21, round 5; ``ground_refit``).

Why: the term's ground (:func:`~.energy_contact.contact_probability`) is fitted to the init's planted feet, but the
refinement moves the whole body onto the keypoints, on real GVHMR demo 1 about 2 cm up (refined feet 13–40 mm above
the init's plane). Pulling the planted feet down to the init's plane then works against the keypoints (demo 1
reprojection +2.9 % from the ground term alone, docs/benchmark.md "Round 4"). The ground is a property of the scene
that the solved motion should agree on, not the init's.

How (two solves, :func:`~.refine_lm.solve_lm`): pass 1 solves with the term's velocity part only (no ground); the
ground is refitted (:func:`~.ground.resolve_ground`, the same robust fit and tilt limit) to pass 1's foot points at
the term's planted frames (its contact probability, computed once from the init, is kept); pass 2 starts from pass 1
with the whole term on the new plane; its below-the-floor tolerance is the tighter of the two fits' (2 × rms,
at least 2 mm: the solved feet of an exact init scatter more than the init's). A given ground (``--ground y=H``)
is not refitted. Without a usable refit (fewer planted points than the fit needs) the init's plane is kept.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Optional

import numpy as np
import torch


def wants_refit(term, cfg, ground_spec) -> bool:
    """True when the term has a fitted ground (``"auto"``) and ``cfg.ground_refit`` asks for a refit."""
    return bool(getattr(cfg, "ground_refit", False)) and term is not None and term.normal is not None \
        and bool(term.ground_weight) and isinstance(ground_spec, str) and ground_spec.lower() == "auto"


def without_ground(term):
    """The term with its ground part off (pass 1); p, weights and the rest shared."""
    return replace(term, ground_weight=0.0)


def refit_term(term, body, params: dict, betas, fps: float, max_tilt_deg: float,
               clamp_deg: Optional[float] = None) -> tuple[object, dict]:
    """(the term on the ground refitted to the feet of ``params`` (T-frame dict of tensors), info); ``clamp_deg``:
    the refit's tilt cut to it (:func:`~.ground.clamp_tilt`)."""
    from .ground import clamp_tilt, resolve_ground

    with torch.no_grad():
        dt = term.p.dtype
        o = body(params["global_orient"].to(dt), params["body_pose"].to(dt), params["transl"].to(dt),
                 None if betas is None else betas.to(dt))
    feet = o.feet.detach().cpu().double().numpy()
    pf = term.p_foot.detach().cpu().double().numpy()
    per_foot = np.stack((pf[:, 0], pf[:, 0], pf[:, 1], pf[:, 1]), 1)  # resolve_ground reads columns 0 and 2
    before = {"height_m": float(term.height), "normal": [float(v) for v in term.normal.cpu()]}
    ground, info = resolve_ground("auto", feet, per_foot, fps, max_tilt_deg)
    if not info["used"]:
        return term, {"refit": False, "before": before}
    if clamp_deg is not None:
        ground = clamp_tilt(ground, feet, np.stack((pf[:, 0] >= 0.5, pf[:, 1] >= 0.5), 1), clamp_deg)
    new = replace(term, normal=torch.as_tensor(ground.normal, dtype=term.normal.dtype, device=term.normal.device),
                  height=float(ground.height),
                  tol=min(term.tol, max(0.002, 2.0 * (ground.rms_m if np.isfinite(ground.rms_m) else 0.0))))
    out = {"refit": True, "before": before, "height_m": float(ground.height),
           "normal": [float(v) for v in ground.normal], "points": int(ground.points), "tilt_deg": ground.tilt_deg(),
           "rms_m": float(ground.rms_m)}
    new.info = {**(term.info or {}), "refit": out}
    return new, out


def shift_mm(info: Optional[dict]) -> Optional[float]:
    """How far (mm) the refit moved the plane's height, or None."""
    if not info or not info.get("refit"):
        return None
    return 1000.0 * (info["height_m"] - info["before"]["height_m"])


def pass2_term(term2, refit: dict, max_rms: Optional[float]):
    """(pass 2's term, whether its ground part was dropped): the refitted term, or without its ground part when the
    refit's inliers scatter by more than ``max_rms`` (m; None: never; ``ContactTrials.refit_max_rms``,
    :mod:`.contact_trials`)."""
    rms = refit.get("rms_m") if refit.get("refit") else None
    if max_rms is None or rms is None or not np.isfinite(rms) or rms <= max_rms:
        return term2, False
    return without_ground(term2), True
