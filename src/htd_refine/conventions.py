"""The one place where htd-refine states its conventions.

Every module imports frames, units, joint orders and camera maths from here, so that a
reader can check a convention once.

Frames
------
* **World**: right-handed, **y up** and gravity-aligned (the ground is a plane of constant
  y), as GVHMR, WHAM and TRAM (after its gravity alignment) write it. Metres.
* **Camera**: OpenCV, x right, y down, z forward (into the scene). Metres.
* **Image**: pixels, origin at the top-left corner of the full (uncropped) image, x right,
  y down. Intrinsics ``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``.
* **Body rest frame** (SMPL convention): T-pose facing +z, y up, +x is the subject's left.

Extrinsics are always stored **world-to-camera**: ``X_cam = R_w2c @ X_world + t_w2c``
with ``R_w2c (T,3,3)`` and ``t_w2c (T,3)``. The paper's camera-to-world ``{R_c, t_c}``
is ``R_c = R_w2c^T`` and ``t_c = -R_w2c^T t_w2c``.

Units and time
--------------
Metres, seconds, radians. Rotations are axis-angle (rotation vectors, radians) in
parameters and 3x3 matrices inside. Every sequence carries its frame rate ``fps``
(frames per second); finite differences are scaled by it so that velocities are m/s and
accelerations m/s².

* velocity ``V^t = (J^t - J^{t-1}) * fps`` is defined from the second frame (index 1);
  arrays keep length T with frame 0 invalid.
* acceleration ``A^t = (J^{t+1} - 2 J^t + J^{t-1}) * fps**2`` is defined from the second to
  the second-to-last frame (indices 1..T-2); frames 0 and T-1 are invalid.
"""
from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Sequence

import numpy as np

if TYPE_CHECKING:  # torch is imported only where a tensor is handled (export runs without it)
    import torch

# torch is imported inside the functions that need it: readers, writers and `export --to glb|bvh` use
# these constants without paying torch's start-up (seconds).


def _is_tensor(x) -> bool:
    """Whether ``x`` is a torch tensor, without importing torch (no tensor exists before torch is imported)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)

DEFAULT_FPS = 30.0

#: SMPL's 24 joints, in SMPL's order.
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck",
    "left_collar", "right_collar", "head", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hand", "right_hand",
)
#: Parent of each SMPL joint (-1 for the root). SMPL-H and SMPL-X share joints 0..21.
SMPL_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21,
)
NUM_BODY_JOINTS = 22  # pelvis + 21 posed body joints, common to SMPL, SMPL-H, SMPL-X

#: COCO-17 keypoints, in COCO's order (what ViTPose and most 2D detectors output).
COCO17_NAMES: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)
COCO17_LEFT_RIGHT_HIPS = (11, 12)

#: The four foot points that foot sliding (FS) uses, in this order.
FOOT_POINT_NAMES: tuple[str, ...] = ("left_toe", "left_heel", "right_toe", "right_heel")
#: The SMPL vertex ids of those points (GVHMR/WHAM evaluation code).
SMPL_FOOT_VERTEX_IDS: tuple[int, ...] = (3216, 3387, 6617, 6787)

#: Rest pelvis position relative to the model origin (metres, body rest frame), for the
#: neutral body of each family. SMPL-family ``transl`` moves the model origin, not the
#: pelvis, so a body that stands in for a family must put its pelvis here to land where
#: the HMR method meant it. Measured on real GVHMR output: with the SMPL-X value the
#: projected joints land on ViTPose keypoints at about 19 px; with the pelvis at the
#: origin they miss by 700+ px.
FAMILY_REST_PELVIS: dict[str, tuple[float, float, float]] = {
    "smpl": (0.0, -0.22, 0.03),
    "smplh": (0.0, -0.22, 0.03),
    "smplx": (0.0, -0.35, 0.01),
    "none": (0.0, 0.0, 0.0),
}
FAMILIES = tuple(FAMILY_REST_PELVIS)


def check_family(family: str) -> str:
    family = family.lower().replace("-", "")
    if family not in FAMILY_REST_PELVIS:
        raise ValueError(f"unknown body family {family!r}; expected one of {FAMILIES}")
    return family


def tree_levels(parents: Sequence[int]) -> list[list[int]]:
    """Group joints by depth in the kinematic tree (root level first).

    Forward kinematics then runs one batched matrix product per level instead of one
    per joint, which matters on GPUs and for autograd overhead on CPUs.
    """
    depth = []
    for j, p in enumerate(parents):
        if p >= j and p != -1:
            raise ValueError("parents must precede their children")
        depth.append(0 if p < 0 else depth[p] + 1)
    levels: list[list[int]] = [[] for _ in range(max(depth) + 1)]
    for j, d in enumerate(depth):
        levels[d].append(j)
    return levels


# ---------------------------------------------------------------------------------------
# Camera maths, used by the optimizer, metrics, benchmarks and I/O alike.
# ---------------------------------------------------------------------------------------
def world_to_camera(points_world, R_w2c, t_w2c):
    """World points to each frame's camera frame, ``X_cam = R_w2c X_world + t_w2c`` (metres).

    ``points_world`` (T, N, 3), or one point per frame (T, 3); ``R_w2c (T,3,3)``, ``t_w2c (T,3)``.
    Torch tensors give a tensor, NumPy arrays an array (dtype as NumPy's promotion gives it: cast
    to float64 before the call for float64 maths). Each path is one ``einsum`` (``tij,tnj->tni``;
    ``tij,tj->ti`` for (T, 3)), so every caller rounds the same way.
    """
    if _is_tensor(points_world):
        import torch

        if points_world.dim() == 2:
            return torch.einsum("tij,tj->ti", R_w2c, points_world) + t_w2c
        return torch.einsum("tij,tnj->tni", R_w2c, points_world) + t_w2c[:, None, :]
    if np.ndim(points_world) == 2:
        return np.einsum("tij,tj->ti", R_w2c, points_world) + t_w2c
    return np.einsum("tij,tnj->tni", R_w2c, points_world) + t_w2c[:, None]


def camera_to_world(points_cam: torch.Tensor, R_w2c: torch.Tensor, t_w2c: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`world_to_camera` (torch, (T, N, 3))."""
    import torch

    return torch.einsum("tji,tnj->tni", R_w2c, points_cam - t_w2c[:, None, :])


def camera_centres(R_w2c, t_w2c):
    """World positions (..., 3) m of the camera centres, ``C = −R_w2cᵀ t_w2c``, from ``R_w2c (...,3,3)``
    and ``t_w2c (...,3)``: a torch tensor for torch inputs, else a numpy array (dtype kept)."""
    if _is_tensor(R_w2c):
        return -(R_w2c.transpose(-1, -2) @ t_w2c[..., None])[..., 0]
    return -np.einsum("...ji,...j->...i", R_w2c, t_w2c)


#: what :func:`project` does with a depth at or below ``min_depth``
NEAR_MODES = ("clamp", "unit")


def project(points_cam, K, min_depth: float = 1e-3, *, near: str = "clamp", full_k: bool = False):
    """Perspective projection of camera-frame points (T, N, 3) m with intrinsics (T,3,3) or (3,3) → pixels (T, N, 2).

    Torch tensors give a tensor, NumPy arrays an array. The one depth rule: a depth ``z`` at or below
    ``min_depth`` metres is not divided by as it is:

    * ``near="clamp"`` (default): ``z`` becomes ``min_depth`` (torch ``clamp``, NumPy ``maximum``), so that
      a point behind the camera cannot produce an infinite gradient during optimization (``min_depth``
      1e-3 m there; the benchmark's in-view test uses 1e-6 m);
    * ``near="unit"``: ``z`` becomes 1.0 when not above ``min_depth`` (the measurements of the scale, the
      body shape and the robust start use ``min_depth=0.1`` and mask those points out themselves: their
      pixels only need to stay finite). A NaN depth becomes 1.0 here, and stays NaN with "clamp".

    The pixel formula: by default ``u = (x/z)·fx + cx``, ``v = (y/z)·fy + cy`` (K's skew is not read);
    ``full_k=True`` applies the whole matrix, ``K·(X/z)`` as one ``einsum`` (skew included), as the NumPy
    measurements and the benchmark's simulated detections do. The two round differently in the last
    bit, which is why the choice is explicit.
    """
    if near not in NEAR_MODES:
        raise ValueError(f"near must be one of {NEAR_MODES}, got {near!r}")
    if _is_tensor(points_cam):
        import torch

        if K.dim() == 2:
            K = K.expand(points_cam.shape[0], 3, 3)
        z = points_cam[..., 2:3]
        z = z.clamp(min=min_depth) if near == "clamp" else torch.where(z > min_depth, z, torch.ones_like(z))
        if full_k:
            return torch.einsum("tij,tnj->tni", K, points_cam / z)[..., :2]
        xy = points_cam[..., :2] / z
        fx, fy = K[:, 0, 0, None], K[:, 1, 1, None]
        cx, cy = K[:, 0, 2, None], K[:, 1, 2, None]
        return torch.stack((xy[..., 0] * fx + cx, xy[..., 1] * fy + cy), dim=-1)
    K = np.broadcast_to(K, (points_cam.shape[0], 3, 3)) if np.ndim(K) == 2 else K
    z = points_cam[..., 2]
    z = np.maximum(z, min_depth) if near == "clamp" else np.where(z > min_depth, z, 1.0)
    if full_k:
        return np.einsum("tij,tnj->tni", K, points_cam / z[..., None])[..., :2]
    u = points_cam[..., 0] / z * K[:, None, 0, 0] + K[:, None, 0, 2]
    v = points_cam[..., 1] / z * K[:, None, 1, 1] + K[:, None, 1, 2]
    return np.stack((u, v), -1)


def velocity(points: torch.Tensor, fps: float) -> torch.Tensor:
    """Backward difference ``(P^t - P^{t-1}) * fps`` along dim 0 → (T-1, ...), frames 1..T-1 (m/s)."""
    return (points[1:] - points[:-1]) * fps


def acceleration(points: torch.Tensor, fps: float) -> torch.Tensor:
    """Central second difference ``(P^{t+1} - 2P^t + P^{t-1}) * fps²`` → (T-2, ...), frames 1..T-2 (m/s²)."""
    return (points[2:] - 2 * points[1:-1] + points[:-2]) * fps**2


# Where a sequence's camera came from (``MotionSequence.meta['camera']``; readers set it, ``inspect``
# reports it, the camera policy of :mod:`htd_refine.optim.camera` acts on it). Defined here, in the
# lowest layer, so that readers need not import the optimizer.
#: the camera was recovered in closed form from world vs in-camera roots (GVHMR, WHAM)
CAMERA_FROM_ROOTS = "from roots"
#: the method (or a file) gave the camera trajectory explicitly (TRAM, Human3R, npz, --camera)
CAMERA_GIVEN = "given"
#: a placeholder static camera (no camera in the input)
CAMERA_STATIC = "static"
