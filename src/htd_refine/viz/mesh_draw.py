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
