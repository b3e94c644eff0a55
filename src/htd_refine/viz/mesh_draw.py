"""The skinned body in ``render``'s world panel: flat-shaded triangles of the posed mesh, painter-sorted with the
other primitives (back faces culled). The same surface and skinning as ``export`` (:mod:`htd_refine.body.mesh`)."""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from .draw import shade

#: Light direction in the follow camera's frame (x right, y down, z forward): from the upper left, behind the eye.
LIGHT = np.array([-0.4, -0.6, -0.7]) / np.linalg.norm([-0.4, -0.6, -0.7])


class PosedMeshes:
    """Per motion: its skinned mesh and joint transforms, posed on demand for one frame."""

    def __init__(self, motions: Sequence):
        from ..body import SkeletonBody, pose_sequence
        from ..body.mesh import skinned_mesh

        self.items: list = []
        for m in motions:
            seq = getattr(m, "sequence", None)
            if seq is None or seq.num_frames != m.num_frames:
                self.items.append(None)
                continue
            body = SkeletonBody(seq.family)
            out = pose_sequence(body, seq)
            mesh = skinned_mesh(body, seq.betas)
            R = out.rotmats.double().numpy()
            t = out.joints.double().numpy() - np.einsum("tjab,jb->tja", R, mesh.rest_joints)
            self.items.append((mesh, R.astype(np.float32), t.astype(np.float32)))

    def vertices(self, k: int, t: int) -> Optional[np.ndarray]:
        """World vertices (V,3) of motion ``k`` at its frame ``t``, or None (no parameters: capsules)."""
        it = self.items[k] if k < len(self.items) else None
        if it is None:
            return None
        mesh, R, tr = it
        out = np.zeros((mesh.num_vertices, 3))
        for c in range(mesh.joint_indices.shape[1]):
            j = mesh.joint_indices[:, c]
            out += mesh.joint_weights[:, c, None] * (np.einsum("vab,vb->va", R[t][j], mesh.vertices) + tr[t][j])
        return out

    def has(self, k: int) -> bool:
        """Whether motion ``k`` is drawn as a skinned body (it has parameters)."""
        return k < len(self.items) and self.items[k] is not None

    def faces(self, k: int) -> np.ndarray:
        return self.items[k][0].faces


def mesh_prims(cam_vertices: np.ndarray, faces: np.ndarray, colour, project) -> list:
    """Painter primitives ``(depth, 2, triangle pixels [x0, y0, x1, y1, x2, y2], None, None, colour)`` of the
    front faces; ``project`` maps camera-frame points (..., 3) to pixels (..., 2)."""
    tri = cam_vertices[faces]  # (F,3,3)
    z = tri[..., 2]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = (np.einsum("fi,fi->f", n, tri[:, 0]) < 0) & (z.min(1) > 0.1)
    tri, n, z = tri[front], n[front], z[front]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    lum = 0.45 + 0.75 * np.clip(-(n @ LIGHT), 0.0, 1.0)
    q = np.round(lum * 20) / 20  # a few shades: colours are cached below
    cache: dict = {}
    depth = z.mean(1).tolist()
    px = project(tri).reshape(len(tri), 6).tolist()
    for v in np.unique(q):
        cache[v] = shade(colour, float(v))
    cols = [cache[v] for v in q.tolist()]
    return [(depth[i], 2, px[i], None, None, cols[i]) for i in range(len(px))]


def _front_faces(cam_vertices: np.ndarray, faces: np.ndarray, colour):
    """Camera-frame triangles (F,3,3) of the front faces in front of the near plane, and their flat-shaded RGB (F,3)."""
    tri = cam_vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = (np.einsum("fi,fi->f", n, tri[:, 0]) < 0) & (tri[..., 2].min(1) > 0.1)
    tri, n = tri[front], n[front]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    q = np.round((0.45 + 0.75 * np.clip(-(n @ LIGHT), 0.0, 1.0)) * 20) / 20  # the painter path's shades
    levels, inv = np.unique(q, return_inverse=True)
    table = np.array([shade(colour, float(v)) for v in levels], np.uint8).reshape(-1, 3)
    return tri, table[inv.ravel()]


#: pixel samples evaluated at once by :func:`rasterise` (each costs ~50 bytes of temporaries)
MAX_SAMPLES = 1 << 21


def rasterise(size: tuple[int, int], tris_px: np.ndarray, tris_z: np.ndarray, colours: np.ndarray):
    """Z-buffered flat triangles on a (W,H) image: ``(rgb (h,w,3) uint8, mask (h,w) bool, (x0, y0))``, the colours and
    covered pixels of the box ``x0 <= x < x0 + w, y0 <= y < y0 + h`` around them (None where nothing is covered).

    tris_px (F,3,2) pixel coordinates (pixel centres at integers, as Pillow's), tris_z (F,3) camera depths (m,
    > 0), colours (F,3) uint8. A pixel centre on a shared edge belongs to both triangles (no cracks in a closed
    mesh); the nearest surface wins by inverse depth interpolated in screen space (exact for planar triangles).
    All in NumPy, batched by the triangles' bounding-box size: ~10x faster than one Pillow polygon per triangle.
    """
    if len(tris_px) == 0:
        return None
    tris_px = np.asarray(tris_px, np.float64)
    lo = np.maximum(np.ceil(tris_px.min(1)).astype(np.int64), 0)
    hi = np.minimum(np.floor(tris_px.max(1)).astype(np.int64), [size[0] - 1, size[1] - 1])
    a, b, c = tris_px[:, 0], tris_px[:, 1], tris_px[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    ok = (hi >= lo).all(1) & (np.abs(area) > 1e-12)
    if not ok.any():
        return None
    x0, y0 = lo[ok].min(0)
    W, H = hi[ok].max(0) - (x0, y0) + 1  # the buffers cover the triangles' box only
    lo, hi = lo - (x0, y0), hi - (x0, y0)
    tris_px = tris_px - (x0, y0)
    a, b, c = tris_px[:, 0], tris_px[:, 1], tris_px[:, 2]
    # batches of triangles whose box fits a (2^i x 2^j) grid of pixel centres: slivers stay cheap
    ext = np.maximum(hi - lo + 1, 1)
    key = np.ceil(np.log2(ext)).astype(np.int64)
    key = key[:, 0] * 64 + key[:, 1]
    iz = 1.0 / np.asarray(tris_z, np.float64)
    samples_idx, samples_inv, samples_tri = [], [], []
    batches = []
    for kk in np.unique(key[ok]):
        sel = np.flatnonzero(ok & (key == kk))
        sx, sy = 1 << int(kk // 64), 1 << int(kk % 64)
        step = max(1, MAX_SAMPLES // (sx * sy))  # bounded memory for big triangles (a body close to the camera)
        batches += [(sel[i:i + step], sx, sy) for i in range(0, len(sel), step)]
    for sel, sx, sy in batches:
        ox, oy = np.meshgrid(np.arange(sx), np.arange(sy))
        X = lo[sel, 0, None] + ox.ravel()[None]
        Y = lo[sel, 1, None] + oy.ravel()[None]
        inb = (X <= hi[sel, 0, None]) & (Y <= hi[sel, 1, None])
        A, B, C = a[sel, None], b[sel, None], c[sel, None]
        inv_area = (1.0 / area[sel])[:, None]
        la = ((C[..., 0] - B[..., 0]) * (Y - B[..., 1]) - (C[..., 1] - B[..., 1]) * (X - B[..., 0])) * inv_area
        lb = ((A[..., 0] - C[..., 0]) * (Y - C[..., 1]) - (A[..., 1] - C[..., 1]) * (X - C[..., 0])) * inv_area
        lc = 1.0 - la - lb
        r, k = np.nonzero(inb & (la >= -1e-9) & (lb >= -1e-9) & (lc >= -1e-9))
        if len(r) == 0:
            continue
        t = sel[r]
        samples_idx.append(Y[r, k] * W + X[r, k])
        samples_inv.append((la[r, k] * iz[t, 0] + lb[r, k] * iz[t, 1] + lc[r, k] * iz[t, 2]).astype(np.float32))
        samples_tri.append(t)
    if not samples_idx:
        return None
    idx, inv, tri = np.concatenate(samples_idx), np.concatenate(samples_inv), np.concatenate(samples_tri)
    inv_best = np.zeros(H * W, np.float32)
    owner = np.full(H * W, -1, np.int64)
    np.maximum.at(inv_best, idx, inv)
    win = inv >= inv_best[idx]
    owner[idx[win]] = tri[win]
    mask = owner >= 0
    rgb = np.zeros((H * W, 3), np.uint8)
    rgb[mask] = colours[owner[mask]]
    return rgb.reshape(H, W, 3), mask.reshape(H, W), (int(x0), int(y0))


def draw_meshes(img, bodies, project) -> None:
    """Draw skinned bodies onto the PIL image ``img`` with one z-buffer: ``bodies`` = [(camera-frame vertices (V,3),
    faces (F,3), colour)]; ``project`` maps camera-frame points (..., 3) to pixels (..., 2)."""
    from PIL import Image

    parts = [_front_faces(v, f, c) for v, f, c in bodies]
    tris = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 3, 3))
    cols = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 3), np.uint8)
    out = rasterise(img.size, project(tris), tris[..., 2], cols)
    if out is not None:
        rgb, mask, xy = out
        img.paste(Image.fromarray(rgb), xy, Image.fromarray(mask))
