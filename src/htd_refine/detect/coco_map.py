"""BlazePose's 33 landmarks → COCO-17 keypoints placed as ViTPose places them.

BlazePose names 17 of its landmarks like COCO's keypoints, but puts some elsewhere than
COCO annotators (and ViTPose, trained on them) do: its hips sit lower and wider, its ears
and shoulders differ by several pixels. The map, per COCO joint ``j`` with a *base*
landmark ``b(j)`` (the same-named one) and a few neighbouring landmarks ``N(j)``::

    kp_j = L_b + Σ_{k ∈ N(j)} w_jk (L_k − L_b) + s · o_j

* the weighted sum moves the point along the body (e.g. a hip towards the other hip and the
  shoulder): an affine combination of landmarks, so it turns, scales and moves with the
  person (equivariant to image similarity transforms);
* ``o_j`` (2,) is a fixed offset in units of ``s`` = the larger side of the bounding box of
  the 33 landmarks of that frame (px), image axes;
* weights and offsets are fitted by robust least squares against ViTPose-H keypoints of the
  shared GVHMR demo videos (``scripts/fit_coco_map.py``); the numbers ship in
  ``coco_map.json`` beside this module (derived coefficients, no data).

Confidence of ``kp_j`` = BlazePose's visibility of the base landmark (MediaPipe's legacy Pose
solution leaves ``presence`` at 0, so it is not used); frames without a
detection get 0 everywhere (and coordinates 0: nothing is invented).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np

from ..conventions import COCO17_NAMES
from .blazepose import LANDMARK_NAMES

#: Same-named BlazePose landmark of each COCO-17 keypoint (COCO order).
BASE = tuple(LANDMARK_NAMES.index(n) for n in COCO17_NAMES)
_L = LANDMARK_NAMES.index
#: Landmarks each COCO keypoint may borrow from (besides its base), COCO order.
NEIGHBOURS: tuple[tuple[int, ...], ...] = (
    (_L("left_eye_inner"), _L("right_eye_inner"), _L("mouth_left"), _L("mouth_right")),  # nose
    (_L("left_eye_inner"), _L("left_eye_outer"), _L("nose")),  # left_eye
    (_L("right_eye_inner"), _L("right_eye_outer"), _L("nose")),  # right_eye
    (_L("left_eye_outer"), _L("nose"), _L("left_shoulder")),  # left_ear
    (_L("right_eye_outer"), _L("nose"), _L("right_shoulder")),  # right_ear
    (_L("right_shoulder"), _L("left_hip"), _L("left_elbow"), _L("left_ear")),  # left_shoulder
    (_L("left_shoulder"), _L("right_hip"), _L("right_elbow"), _L("right_ear")),  # right_shoulder
    (_L("left_shoulder"), _L("left_wrist")),  # left_elbow
    (_L("right_shoulder"), _L("right_wrist")),  # right_elbow
    (_L("left_elbow"), _L("left_pinky"), _L("left_index"), _L("left_thumb")),  # left_wrist
    (_L("right_elbow"), _L("right_pinky"), _L("right_index"), _L("right_thumb")),  # right_wrist
    (_L("right_hip"), _L("left_shoulder"), _L("left_knee")),  # left_hip
    (_L("left_hip"), _L("right_shoulder"), _L("right_knee")),  # right_hip
    (_L("left_hip"), _L("left_ankle")),  # left_knee
    (_L("right_hip"), _L("right_ankle")),  # right_knee
    (_L("left_knee"), _L("left_heel"), _L("left_foot_index")),  # left_ankle
    (_L("right_knee"), _L("right_heel"), _L("right_foot_index")),  # right_ankle
)
MAP_FILE = "coco_map.json"


def landmark_scale(landmarks: np.ndarray) -> np.ndarray:
    """``s`` (…,) px: the larger side of the bounding box of the 33 landmarks (…,33,≥2)."""
    xy = np.asarray(landmarks, np.float64)[..., :2]
    ext = xy.max(-2) - xy.min(-2)
    return ext.max(-1)


@dataclass
class CocoMap:
    """Per-joint weights (on ``NEIGHBOURS[j]``) and offsets (units of :func:`landmark_scale`)."""

    weights: list = field(default_factory=lambda: [np.zeros(len(n)) for n in NEIGHBOURS])
    offsets: np.ndarray = field(default_factory=lambda: np.zeros((17, 2)))
    version: str = "identity"
    info: dict = field(default_factory=dict)

    @classmethod
    def identity(cls) -> "CocoMap":
        """The plain same-name map (no calibration)."""
        return cls()

    def apply(self, landmarks: np.ndarray, detected: Optional[np.ndarray] = None) -> tuple[np.ndarray, np.ndarray]:
        """COCO-17 (…,17,2) px and confidences (…,17) from landmarks (…,33,4) [x, y, visibility, presence]."""
        L = np.asarray(landmarks, np.float64)
        xy = L[..., :2]
        s = landmark_scale(L)[..., None]
        out = np.empty(L.shape[:-2] + (17, 2))
        for j, (b, nb) in enumerate(zip(BASE, NEIGHBOURS)):
            base = xy[..., b, :]
            d = xy[..., list(nb), :] - base[..., None, :]
            out[..., j, :] = (
                base + np.einsum("...kc,k->...c", d, np.asarray(self.weights[j], np.float64)) + s * self.offsets[j]
            )
        conf = L[..., list(BASE), 2]
        if detected is not None:
            det = np.asarray(detected, bool)
            out = np.where(det[..., None, None], out, 0.0)
            conf = np.where(det[..., None], conf, 0.0)
        return out.astype(np.float32), np.clip(conf, 0, 1).astype(np.float32)

    def to_json(self) -> dict:
        return {
            "version": self.version,
            "info": self.info,
            "scale": "larger side of the bounding box of the 33 landmarks, px",
            "joints": [
                {
                    "name": COCO17_NAMES[j],
                    "base": LANDMARK_NAMES[BASE[j]],
                    "neighbours": [LANDMARK_NAMES[k] for k in NEIGHBOURS[j]],
                    "weights": [round(float(w), 6) for w in self.weights[j]],
                    "offset": [round(float(v), 6) for v in self.offsets[j]],
                }
                for j in range(17)
            ],
        }

    @classmethod
    def from_json(cls, d: dict) -> "CocoMap":
        joints = d["joints"]
        if [j["name"] for j in joints] != list(COCO17_NAMES):
            raise ValueError("coco map: joints are not COCO-17 in order")
        w, o = [], np.zeros((17, 2))
        for j, jd in enumerate(joints):
            if [LANDMARK_NAMES.index(n) for n in jd["neighbours"]] != list(NEIGHBOURS[j]) or jd[
                "base"
            ] != LANDMARK_NAMES[BASE[j]]:
                raise ValueError(f"coco map: joint {jd['name']} uses other landmarks than this code")
            w.append(np.asarray(jd["weights"], np.float64))
            o[j] = jd["offset"]
        return cls(weights=w, offsets=o, version=str(d.get("version", "?")), info=d.get("info", {}))

    def save(self, path) -> Path:
        from ..io.atomic import save_text

        return save_text(path, json.dumps(self.to_json(), indent=1) + "\n")


def load_coco_map(path=None) -> CocoMap:
    """The shipped calibrated map (``coco_map.json``), or one from ``path``; identity if none is shipped."""
    if path is None:
        res = resources.files("htd_refine.detect").joinpath(MAP_FILE)
        if not res.is_file():
            return CocoMap.identity()
        return CocoMap.from_json(json.loads(res.read_text()))
    return CocoMap.from_json(json.loads(Path(path).read_text()))


def fit_coco_map(
    landmarks: np.ndarray,
    target: np.ndarray,
    weight: np.ndarray,
    ridge: float = 1.0,
    huber_px: float = 8.0,
    iters: int = 5,
    version: str = "fitted",
) -> CocoMap:
    """Fit the map: landmarks (N,33,≥2) px, ViTPose targets (N,17,2) px, weight (N,17) ≥ 0 (0 = unused).

    Per joint, least squares on x and y with shared weights (IRLS with a Huber loss of
    ``huber_px``, so the few frames where either detector is badly off do not pull the fit);
    ``ridge`` shrinks weights and offsets towards the plain same-name map, relative to the
    data's scale. 1.0 was chosen by held-out PCK@10 on the two GVHMR demos (fit on one,
    test on the other): 1e-3 → 83.3/70.2 %, 0.1 → 87.2/75.7 %, 1 → 86.8/79.2 %, 3 → 85.7/80.1 %,
    10 → 79.5/68.5 %; two videos cannot support more free weights than that.
    """
    L = np.asarray(landmarks, np.float64)[..., :2]
    Y = np.asarray(target, np.float64)
    W0 = np.asarray(weight, np.float64)
    s = landmark_scale(L)
    weights, offsets = [], np.zeros((17, 2))
    for j, (b, nb) in enumerate(zip(BASE, NEIGHBOURS)):
        ok = W0[:, j] > 0
        base = L[ok, b]
        D = L[ok][:, list(nb)] - base[:, None]  # (n,k,2)
        r = Y[ok, j] - base  # (n,2)
        n, k = D.shape[:2]
        if n < k + 2:
            weights.append(np.zeros(k))
            continue
        # rows: x then y; columns: k weights, offset x, offset y
        A = np.zeros((2 * n, k + 2))
        A[:n, :k], A[n:, :k] = D[..., 0], D[..., 1]
        A[:n, k], A[n:, k + 1] = s[ok], s[ok]
        y = np.concatenate((r[:, 0], r[:, 1]))
        w = np.tile(W0[ok, j], 2)
        lam = ridge * float((A**2).sum(0).mean())
        irls = np.ones(2 * n)
        for _ in range(iters):
            ww = w * irls
            x = np.linalg.solve(A.T @ (A * ww[:, None]) + lam * np.eye(k + 2), A.T @ (ww * y))
            e = np.hypot(*(A @ x - y).reshape(2, n))
            irls = np.tile(np.where(e <= huber_px, 1.0, huber_px / np.maximum(e, 1e-9)), 2)
        weights.append(x[:k])
        offsets[j] = x[k:]
    return CocoMap(weights=weights, offsets=offsets, version=version)
