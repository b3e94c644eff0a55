"""Moving root parameters between camera and world frames (paper Sec. 3.1, "Initialization").

SMPL-style ``transl`` moves the model origin, not the pelvis: the pelvis sits at
``J0 + transl`` in the frame of the parameters, with ``J0 = body.rest_pelvis(betas)``
(metres, rest frame). A rigid change of frame ``X' = R X + t`` therefore maps

* the root orientation as ``R_root' = R · R_root``;
* the pelvis as ``J0 + transl' = R (J0 + transl) + t``, i.e. ``transl' = t + R (transl + J0) − J0``,

which with the paper's camera-to-world ``{R_c, t_c}`` is its equation
``τ_w = t_c + R_c(τ_c + t_root) − t_root``. Local joint rotations and shape do not change.

All functions work on torch tensors (or, for readers and simulators, NumPy arrays: then
they compute in float64 and return float64 arrays) batched over T frames: orientations are axis-angle
(T,3) radians, translations (T,3) metres, rotations (T,3,3); ``J0`` is (3,) or (T,3).
Extrinsics in the rest of the project are world-to-camera (``X_cam = R_w2c X_world + t_w2c``,
see :mod:`htd_refine.conventions`).
"""
from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # torch is imported only where a tensor is handled (export runs without it)
    import torch

# torch (and .rotations, roma's two conversions without torch._dynamo) are imported inside the functions:
# io.validate re-exports these, and readers/writers that never call them must not pay torch's start-up.

__all__ = [
    "rigid_transform_root",
    "incam_to_world",
    "world_to_incam",
    "extrinsics_from_roots",
    "invert_rigid",
    "rotmat",
    "rotvec",
]


def _numpy_in_numpy_out(fn):
    """Let a tensor function take NumPy arrays: float64 inside, NumPy float64 out."""

    @functools.wraps(fn)
    def wrapper(*args):
        if not any(isinstance(a, np.ndarray) for a in args):
            return fn(*args)
        import torch

        out = fn(*(torch.from_numpy(np.array(a, np.float64)) for a in args))
        return tuple(o.numpy() for o in out)

    return wrapper


@_numpy_in_numpy_out
def invert_rigid(R: torch.Tensor, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Inverse of ``X' = R X + t``: returns ``(R^T, −R^T t)``; R (T,3,3), t (T,3)."""
    Rt = R.transpose(-1, -2)
    return Rt, -(Rt @ t[..., None])[..., 0]


@_numpy_in_numpy_out
def rigid_transform_root(
    global_orient: torch.Tensor, transl: torch.Tensor, R: torch.Tensor, t: torch.Tensor, J0: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Root parameters after the rigid change of frame ``X' = R X + t``.

    global_orient (T,3) axis-angle, transl (T,3) m, R (T,3,3), t (T,3) m, J0 (3,)|(T,3) m.
    Returns (global_orient', transl') in the new frame.
    """
    import torch

    from . import rotations as roma

    J0 = torch.as_tensor(J0, dtype=transl.dtype, device=transl.device).expand_as(transl)
    R_root = roma.rotvec_to_rotmat(global_orient)
    go_new = roma.rotmat_to_rotvec(R @ R_root)
    transl_new = t + (R @ (transl + J0)[..., None])[..., 0] - J0
    return go_new, transl_new


@_numpy_in_numpy_out
def incam_to_world(
    go_c: torch.Tensor, transl_c: torch.Tensor, R_c2w: torch.Tensor, t_c2w: torch.Tensor, J0: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Camera-space root {Γ_c, τ_c} → world-space {Γ_w, τ_w} with camera-to-world {R_c, t_c} (paper eqs. 1–2)."""
    return rigid_transform_root(go_c, transl_c, R_c2w, t_c2w, J0)


@_numpy_in_numpy_out
def world_to_incam(
    go_w: torch.Tensor, transl_w: torch.Tensor, R_w2c: torch.Tensor, t_w2c: torch.Tensor, J0: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World-space root → each frame's camera space, with world-to-camera extrinsics (our convention)."""
    return rigid_transform_root(go_w, transl_w, R_w2c, t_w2c, J0)


@_numpy_in_numpy_out
def extrinsics_from_roots(
    go_w: torch.Tensor, transl_w: torch.Tensor, go_c: torch.Tensor, transl_c: torch.Tensor, J0: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """World-to-camera extrinsics implied by the same body's world and in-camera roots.

    GVHMR saves no camera, but the pelvis frame is the same rigid body in both outputs, so
    ``R_w2c = R_camroot R_worldroot^T`` and, from ``J0 + τ_c = R_w2c (J0 + τ_w) + t_w2c``,
    ``t_w2c = (I − R_w2c) J0 + τ_c − R_w2c τ_w``. Returns R_w2c (T,3,3), t_w2c (T,3) m.
    """
    import torch

    from . import rotations as roma

    J0 = torch.as_tensor(J0, dtype=transl_w.dtype, device=transl_w.device).expand_as(transl_w)
    R_w = roma.rotvec_to_rotmat(go_w)
    R_c = roma.rotvec_to_rotmat(go_c)
    R_w2c = R_c @ R_w.transpose(-1, -2)
    t_w2c = J0 + transl_c - (R_w2c @ (J0 + transl_w)[..., None])[..., 0]
    return R_w2c, t_w2c


def rotmat(rotvec) -> np.ndarray:
    """(...,3) axis-angle (rad) → (...,3,3) float64 rotation matrices (scipy; NumPy in, NumPy out)."""
    from scipy.spatial.transform import Rotation  # lazy (start-up)

    rv = np.asarray(rotvec, np.float64)
    return Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(rv.shape[:-1] + (3, 3))


def rotvec(matrix) -> np.ndarray:
    """(...,3,3) rotation matrices → (...,3) float64 axis-angle (rad) (scipy; NumPy in, NumPy out)."""
    from scipy.spatial.transform import Rotation  # lazy (start-up)

    m = np.asarray(matrix, np.float64)
    return Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec().reshape(m.shape[:-2] + (3,))
