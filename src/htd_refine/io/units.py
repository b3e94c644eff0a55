"""The one centimetre rule every reader (and ``eval``) uses: translations in cm rather than m."""
from __future__ import annotations

import numpy as np

from .validate import MAX_TRANSL_M, warn_note


def looks_like_centimetres(transl_world=None, transl_cam=None, fps: float = 30.0) -> bool:
    """Whether translations are in centimetres rather than metres.

    SMPL-family parameters carry length only in ``transl`` (rotations are unitless and the
    rest skeleton is the body model's, in metres), so the evidence is there:

    * camera-frame depth: a visible person stands 0.3–30 m from the camera; a median
      ``|z|`` above 30 is centimetres (a body in metres that far would be a few pixels);
    * world trajectory: a median distance from the world origin above 50 together with a
      median root speed above 15 "m/s", or a median distance above 300 (a body 300 m from
      the first camera or the first frame is not in the video).

    Values that would still be implausible in centimetres (any ``|τ| ≥ 100 · MAX_TRANSL_M``,
    e.g. 1e30) are garbage, not centimetres: False, and the range check then refuses them.
    This is the one rule every reader (and ``eval``) uses.
    """
    for t in (transl_cam, transl_world):
        if t is not None and np.size(t) and float(np.max(np.abs(np.asarray(t, np.float64)))) >= 100.0 * MAX_TRANSL_M:
            return False
    if transl_cam is not None and len(transl_cam):
        if float(np.median(np.abs(np.asarray(transl_cam)[:, 2]))) > 30.0:
            return True
    if transl_world is not None and len(transl_world):
        tw = np.asarray(transl_world, np.float64)
        dist = float(np.median(np.linalg.norm(tw, axis=-1)))
        speed = float(np.median(np.linalg.norm(np.diff(tw, axis=0), axis=-1))) * fps if len(tw) > 1 else 0.0
        if dist > 300.0 or (dist > 50.0 and speed > 15.0):
            return True
    return False


def centimetre_scale(path, notes: list, transl_world=None, transl_cam=None, fps: float = 30.0) -> float:
    """0.01 (with a warning and a note) when :func:`looks_like_centimetres`, else 1.0.

    Readers multiply every translation by it *before* mixing translations with the body's
    rest pelvis (metres), so that the conversions stay exact.
    """
    if looks_like_centimetres(transl_world, transl_cam, fps):
        warn_note(notes, f"{path}: translations look like centimetres (body far beyond any plausible distance "
                         f"in metres); divided all translations by 100")
        return 0.01
    return 1.0
