"""A virtual pinhole camera for the world view: look-at, a follow path, projection, clipping.

The virtual camera uses the project's camera convention (OpenCV: x right, y down, z
forward) so the same projection code serves the video camera and the world view.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UP = np.array([0.0, 1.0, 0.0])  # world y up (htd_refine.conventions)


def look_at(eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-to-camera ``R (…,3,3)``, ``t (…,3)`` of cameras at ``eye`` looking at ``target`` with world y up."""
    z = target - eye
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(z, UP)
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-9)
    y = np.cross(z, x)
    R = np.stack((x, y, z), axis=-2)
    t = -np.einsum("...ij,...j->...i", R, eye)
    return R, t


def gaussian_smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    """Smooth along axis 0 (frames) with a Gaussian of ``sigma`` frames, edges reflected."""
    if sigma <= 0 or len(x) < 2:
        return x.copy()
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(x, sigma, axis=0, mode="nearest")


@dataclass
class FollowCamera:
    """Per-frame virtual cameras following a target (T,3); intrinsics for an image of ``size`` (w, h)."""

    R: np.ndarray  # (T,3,3)
    t: np.ndarray  # (T,3)
    f: float  # focal length, px
    size: tuple[int, int]

    @property
    def centre(self) -> tuple[float, float]:
        return self.size[0] / 2.0, self.size[1] / 2.0

    def to_camera(self, t: int, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) → camera frame of frame ``t``."""
        return points @ self.R[t].T + self.t[t]

    def project_cam(self, cam: np.ndarray) -> np.ndarray:
        """Camera-frame points (..., 3) with z > 0 → pixels (..., 2)."""
        z = np.maximum(cam[..., 2:3], 1e-6)
        cx, cy = self.centre
        return np.concatenate((cam[..., :1] / z * self.f + cx, cam[..., 1:2] / z * self.f + cy), -1)


def follow_camera(target: np.ndarray, size: tuple[int, int], view_dir: np.ndarray, distance: float = 4.2,
                  elevation_deg: float = 18.0, azimuth_deg: float = 35.0, fov_deg: float = 45.0,
                  smooth_frames: float = 20.0) -> FollowCamera:
    """Cameras that follow ``target`` (T,3) from a fixed world direction.

    view_dir: the horizontal direction the camera looks along (e.g. the video camera's mean
    forward direction), turned by ``azimuth_deg`` about the vertical so the world view shows
    the scene from another side than the video. The target is low-passed over
    ``smooth_frames`` so the view glides instead of shaking with the body.
    fov_deg: vertical field of view.
    """
    tgt = gaussian_smooth(np.asarray(target, np.float64), smooth_frames)
    d = np.asarray(view_dir, np.float64).copy()
    d[1] = 0.0
    if np.linalg.norm(d) < 1e-6:
        d = np.array([0.0, 0.0, 1.0])
    d /= np.linalg.norm(d)
    a = np.deg2rad(azimuth_deg)
    c, s = np.cos(a), np.sin(a)
    d = np.array([c * d[0] + s * d[2], 0.0, -s * d[0] + c * d[2]])
    e = np.deg2rad(elevation_deg)
    back = -d * np.cos(e) + UP * np.sin(e)
    eye = tgt + distance * back
    R, t = look_at(eye, tgt)
    f = size[1] / 2.0 / np.tan(np.deg2rad(fov_deg) / 2.0)
    return FollowCamera(R=R, t=t, f=float(f), size=size)


def clip_segments(a: np.ndarray, b: np.ndarray, near: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clip camera-frame segments (N,3)-(N,3) to ``z >= near``; returns clipped a, b and a keep mask."""
    za, zb = a[:, 2], b[:, 2]
    keep = (za >= near) | (zb >= near)
    a, b = a.copy(), b.copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (near - za) / (zb - za)
    fa = za < near
    a[fa] = a[fa] + s[fa, None] * (b[fa] - a[fa])
    fb = zb < near
    b[fb] = a[fb] + ((near - a[fb, 2]) / (b[fb, 2] - a[fb, 2]))[:, None] * (b[fb] - a[fb])
    return a, b, keep


def clip_polygon(poly: np.ndarray, near: float = 0.05) -> np.ndarray:
    """Clip a camera-frame polygon (N,3) to ``z >= near`` (Sutherland–Hodgman with one plane)."""
    out = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        pin, qin = p[2] >= near, q[2] >= near
        if pin:
            out.append(p)
        if pin != qin:
            s = (near - p[2]) / (q[2] - p[2])
            out.append(p + s * (q - p))
    return np.array(out).reshape(-1, 3)
