"""The world panel: both motions as shaded capsule bodies on a ground grid, seen by a follow camera.

Also drawn: blob shadows, each motion's root trajectory (past solid, future faint), the video
camera's path and current frustum, and footprints where the refinement locked a foot.
Every primitive of the bodies is depth-sorted (painter's algorithm) so near limbs hide far ones.
"""
from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from .camera3d import clip_polygon, clip_segments, follow_camera
from .draw import capsule, legend_image, mix, shaded_capsule, shaded_sphere, text_image, ui_size
from .scene import BONES, COLOURS, HEAD_JOINT, HEAD_RADIUS, NECK_JOINT, Motion

SKY_TOP, SKY_BOTTOM = (32, 36, 46), (74, 80, 94)
GROUND = (58, 62, 70)
GRID = (120, 128, 140)
CAMERA = (225, 225, 230)
GRID_STEP, GRID_HALF, GRID_PIECE = 1.0, 8, 2  # m, lines each side, segments of 2 m (fog per piece)
#: root trajectories, the camera path and footprints are drawn this many seconds before and after the
#: current frame (a clip up to 2 minutes shows all of them; an hour costs the same per frame as 2 minutes)
TRAIL_S = 120.0
FOOT_CONTACTS = (4, 5, 6, 7)  # toes and heels in CONTACT_NAMES order


def contact_runs(locked: np.ndarray, points: np.ndarray, min_len: int = 2) -> list[tuple[int, int, int, np.ndarray]]:
    """Runs of consecutive locked frames per point: (point, first, last, mean position)."""
    runs = []
    for p in range(locked.shape[1]):
        on = np.concatenate(([False], locked[:, p], [False]))
        edges = np.nonzero(np.diff(on.astype(np.int8)))[0]
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a >= min_len:
                runs.append((p, int(a), int(b - 1), points[a:b, p].mean(0)))
    return runs


class WorldPanel:
    """Renders the world view for each rendered frame ``f`` of the timeline."""

    def __init__(self, motions: Sequence[Motion], lookups: Sequence[np.ndarray], size: tuple[int, int],
                 ground_y: float, distance: float = 5.0, elevation_deg: float = 20.0, azimuth_deg: float = 40.0,
                 fov_deg: float = 46.0, camera_weight: float = 0.3, meshes=None):
        self.motions, self.lookups, self.size = list(motions), list(lookups), size
        self.meshes = meshes  # viz.mesh_draw.PosedMeshes: skinned bodies instead of capsules (None: capsules)
        self.ground_y = ground_y
        F = len(lookups[0])
        lead = self.motions[-1]  # the refinement, drawn last, leads the camera
        # Target per rendered frame: mean pelvis of the motions present there (held at the ends).
        stack = []
        for m, lk in zip(self.motions, self.lookups):
            stack.append(np.where((lk >= 0)[:, None], m.joints[np.maximum(lk, 0), 0], np.nan))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            tgt = np.nanmean(np.stack(stack), axis=0)
        valid = ~np.isnan(tgt[:, 0])
        if not valid.any():
            tgt[:] = 0
        else:
            idx = np.arange(F)
            for c in range(3):
                tgt[:, c] = np.interp(idx, idx[valid], tgt[valid, c])
        tgt[:, 1] = ground_y + 0.75  # look at hip height above the ground, not bobbing with the pelvis
        cams = lead.camera_centres()
        cam_f = cams[np.clip(np.where(self.lookups[-1] >= 0, self.lookups[-1], 0), 0, len(cams) - 1)]
        fwd = np.einsum("tji,j->ti", lead.R_w2c, [0.0, 0.0, 1.0]).mean(0)  # video camera forward (world)
        # Aim between the person and the video camera so the camera and its frustum stay in view.
        look = tgt + camera_weight * (cam_f - tgt) * np.array([1.0, 0.0, 1.0])
        self.cam = follow_camera(
            look, size, fwd, distance=distance, elevation_deg=elevation_deg, azimuth_deg=azimuth_deg, fov_deg=fov_deg
        )
        self.target = tgt
        w, h = size
        g = np.linspace(0, 1, h)[:, None, None]
        sky = (np.array(SKY_TOP) * (1 - g) + np.array(SKY_BOTTOM) * g).astype(np.uint8)
        self.sky = Image.fromarray(np.ascontiguousarray(np.broadcast_to(sky, (h, w, 3))))
        self.unit = max(h / 400.0, 1.0)
        # Grid segments (1 m pieces) around the origin; shifted to the snapped target each frame.
        r = np.arange(-GRID_HALF, GRID_HALF + 1) * GRID_STEP
        a, b = [], []
        for x in r:
            for z0 in r[:-1:GRID_PIECE]:
                z1 = z0 + GRID_STEP * GRID_PIECE
                a.append((x, 0, z0))
                b.append((x, 0, z1))  # noqa: E702
                a.append((z0, 0, x))
                b.append((z1, 0, x))  # noqa: E702
        self.grid_a, self.grid_b = np.array(a, float), np.array(b, float)
        runs = [
            contact_runs(m.contact[:, list(FOOT_CONTACTS)], m.contact_points[:, list(FOOT_CONTACTS)])
            if m.kind == "refined"
            else []
            for m in self.motions
        ]
        # (first, last, mean position) arrays of the runs, in drawing order
        self.runs = [
            (
                np.array([r[1] for r in rs], np.int64),
                np.array([r[2] for r in rs], np.int64),
                np.array([r[3] for r in rs], float).reshape(-1, 3),
            )
            for rs in runs
        ]
        self.trail = [max(2, int(round(TRAIL_S * m.fps))) for m in self.motions]
        self.cam_path = lead.camera_centres()
        self._hud = None  # legend and title, drawn once
        ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        self._ring = np.stack((np.cos(ang), np.zeros_like(ang), np.sin(ang)), -1)  # unit circle on the ground

    # -- helpers ---------------------------------------------------------------------------
    def _segments(self, f: int, a: np.ndarray, b: np.ndarray):
        """World segments → pixel segments (N,2),(N,2), mean depth (N,), keep mask."""
        ca, cb = self.cam.to_camera(f, a), self.cam.to_camera(f, b)
        ca, cb, keep = clip_segments(ca, cb)
        return self.cam.project_cam(ca), self.cam.project_cam(cb), 0.5 * (ca[:, 2] + cb[:, 2]), keep

    def _polyline(self, d, f, pts, fill, width):
        if len(pts) < 2:
            return
        pa, pb, _, keep = self._segments(f, pts[:-1], pts[1:])
        # one call per run of segments in front of the camera (a clipped end starts a new run)
        clipped = np.any(np.abs(pa - np.roll(pb, 1, axis=0)) > 1e-6, axis=1)
        start = keep & (np.concatenate(([True], ~keep[:-1])) | clipped)
        for a in np.nonzero(start)[0]:
            b = a + 1
            while b < len(keep) and keep[b] and not start[b]:
                b += 1
            # flat [x0, y0, x1, y1, ...]; no joint="curve" (Pillow draws a pie slice per vertex for it)
            d.line(np.vstack((pa[a : a + 1], pb[a:b])).ravel().tolist(), fill=fill, width=width)

    # -- the frame ---------------------------------------------------------------------------
    def render(self, f: int, title: str = "world view") -> Image.Image:
        img = self.sky.copy()
        d = ImageDraw.Draw(img)
        self._draw_ground(d, f)
        self._draw_footprints(d, f)
        self._draw_trails(d, f)
        self._draw_shadows(d, f)
        self._draw_video_camera(d, f)
        self._draw_bodies(img, d, f)
        self._draw_hud(img, title)
        return img

    def _draw_ground(self, d, f: int) -> None:
        gy = self.ground_y
        centre = np.round(self.target[f] / GRID_STEP) * GRID_STEP
        # ground plane and grid, fading with distance
        quad = np.array([[-40, 0, -40], [40, 0, -40], [40, 0, 40], [-40, 0, 40]], float) + [centre[0], gy, centre[2]]
        poly = clip_polygon(self.cam.to_camera(f, quad))
        if len(poly) >= 3:
            d.polygon([tuple(p) for p in self.cam.project_cam(poly)], fill=GROUND)
        off = np.array([centre[0], gy, centre[2]])
        pa, pb, _, keep = self._segments(f, self.grid_a + off, self.grid_b + off)
        mid = 0.5 * (self.grid_a + self.grid_b)
        fade = np.clip(
            np.hypot(mid[:, 0] + off[0] - self.target[f, 0], mid[:, 2] + off[2] - self.target[f, 2])
            / (GRID_HALF * GRID_STEP),
            0,
            1,
        )
        cols = np.round(np.array(GRID) + (np.array(GROUND) - np.array(GRID)) * fade[:, None] ** 0.7).astype(int)
        # ~400 segments a frame: Pillow's own two calls per segment (what ImageDraw.line makes of an RGB fill),
        # without its Python layer (≈ 60 µs a call, a fifth of the world view), the same pixels
        if d.palette:  # (a palette image: Pillow maps the colours first)
            for i in np.nonzero(keep)[0]:
                d.line((*pa[i], *pb[i]), fill=tuple(cols[i]), width=1)
            return
        ink, lines = d.draw.draw_ink, d.draw.draw_lines
        for i in np.nonzero(keep)[0].tolist():
            lines((*pa[i], *pb[i]), ink(tuple(cols[i].tolist())), 1)

    def _draw_footprints(self, d, f: int) -> None:
        gy = self.ground_y
        # footprints of locked feet (refinement): past ones faint, current ones bright
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            if t < 0:
                continue
            A, B, P = self.runs[k]
            sel = (A <= t) & (B >= t - self.trail[k])
            if not sel.any():
                continue
            # all footprints in one transform: rings (R,12,3) on the ground; a ring that crosses
            # the near plane is skipped (footprints lie around the person, in front of the camera)
            now = B[sel] >= t
            pos = P[sel]
            rad = np.where(now, 0.05, 0.035)
            rings = pos[:, None] + rad[:, None, None] * self._ring
            rings[..., 1] = gy + 0.003
            cam = self.cam.to_camera(f, rings)
            ok = (cam[..., 2] > 0.05).all(-1)
            px = self.cam.project_cam(cam)
            past, bright = mix(COLOURS["contact"], GROUND, 0.55), COLOURS["contact"]
            for i in np.nonzero(ok)[0]:
                d.polygon(px[i].ravel().tolist(), fill=bright if now[i] else past)

    def _draw_trails(self, d, f: int) -> None:
        u = self.unit
        gy = self.ground_y
        # root trajectories on the ground: past solid, future faint
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            tt, n = max(t, 0), self.trail[k]
            lo = max(0, t - n) if t > 0 else 0
            root = m.joints[lo : tt + n + 1, 0].copy()  # the trail around the current frame only
            root[:, 1] = gy + 0.002
            self._polyline(d, f, root[tt - lo :], mix(m.colour, GROUND, 0.55), max(int(u), 1))
            if t > 0:
                self._polyline(d, f, root[: t + 1 - lo], m.colour, max(int(u * 2), 2))

    def _draw_shadows(self, d, f: int) -> None:
        gy = self.ground_y
        # blob shadows of the bodies
        shadow = mix(GROUND, (0, 0, 0), 0.45)
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            if t < 0:
                continue
            J = m.joints[t].copy()
            J[:, 1] = gy + 0.004
            ja = np.array([J[a] for a, b, r in BONES])
            jb = np.array([J[b] for a, b, r in BONES])
            pa, pb, z, keep = self._segments(f, ja, jb)
            for i in np.nonzero(keep)[0]:
                capsule(d, pa[i], pb[i], self.cam.f * BONES[i][2] / max(z[i], 0.05), shadow)

    def _draw_video_camera(self, d, f: int) -> None:
        u = self.unit
        # the video camera: its path and its frustum now
        lk = self.lookups[-1]
        tc = lk[f] if lk[f] >= 0 else int(np.clip(f, 0, len(self.cam_path) - 1))
        n = self.trail[-1]
        self._polyline(d, f, self.cam_path[max(0, tc - n) : tc + n + 1], mix(CAMERA, GROUND, 0.5), max(int(u), 1))
        self._frustum(d, f, self.motions[-1], tc)

    def _draw_bodies(self, img: Image.Image, d, f: int) -> None:
        # bodies: every capsule of every motion in one depth order; skinned bodies in one z-buffer when every
        # body drawn is one (else their triangles join the capsules' painter order)
        prims, bodies = [], []
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            if t < 0:
                continue
            verts = self.meshes.vertices(k, t) if self.meshes is not None else None
            if verts is not None:
                bodies.append((self.cam.to_camera(f, verts), self.meshes.faces(k), m.colour))
        mixed = len(bodies) != sum(self.lookups[k][f] >= 0 for k in range(len(self.motions)))
        if bodies and mixed:
            from .mesh_draw import mesh_prims

            for v, faces, colour in bodies:
                prims += mesh_prims(v, faces, colour, self.cam.project_cam)
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            if t < 0 or (self.meshes is not None and self.meshes.has(k)):
                continue
            J = m.joints[t]
            cam = self.cam.to_camera(f, J)
            for a, b, r in BONES:
                za, zb = cam[a, 2], cam[b, 2]
                if za > 0.1 and zb > 0.1:
                    prims.append((max(za, zb) - 0.02, 0, cam[a], cam[b], r, m.colour))
            head = J[HEAD_JOINT] + 0.55 * HEAD_RADIUS * _unit(J[HEAD_JOINT] - J[NECK_JOINT])
            ch = self.cam.to_camera(f, head)
            if ch[2] > 0.1:
                prims.append((ch[2], 1, ch, ch, HEAD_RADIUS, m.colour))
        prims.sort(key=lambda p: -p[0])
        for _, kind, ca, cb, r, colour in prims:
            if kind == 2:  # a triangle of a skinned body
                d.polygon(ca, fill=colour)
                continue
            pa, pb = self.cam.project_cam(ca), self.cam.project_cam(cb)
            if kind == 1:
                shaded_sphere(d, pa, self.cam.f * r / ca[2], colour)
            else:
                rad = self.cam.f * r / (0.5 * (ca[2] + cb[2]))
                shaded_capsule(d, pa, pb, rad, colour)
        if bodies and not mixed:
            from .mesh_draw import draw_meshes

            draw_meshes(img, bodies, self.cam.project_cam)

    def _draw_hud(self, img: Image.Image, title: str) -> None:
        s = ui_size(self.size[1])
        if self._hud is None or self._hud[0] != title:
            items = [(m.label, m.colour) for m in _unique_labels(self.motions)]
            items += [
                ("root trajectory", mix(CAMERA, GROUND, 0.2)),
                ("foot contact", COLOURS["contact"]),
                ("video camera", CAMERA),
            ]
            self._hud = (title, legend_image(items, s), text_image(title, s))
        _, leg, ttl = self._hud
        img.paste(leg, (int(s * 0.6), int(s * 0.6)), leg)
        img.paste(ttl, (int(self.size[0] - s * 0.6 - ttl.size[0]), int(s * 0.6)), ttl)

    def _frustum(self, d, f, m: Motion, t: int, depth: float = 0.45) -> None:
        R, tr, K = m.R_w2c[t], m.t_w2c[t], m.K[t]
        w, h = m.image_size
        C = -R.T @ tr
        corners_px = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
        rays = np.stack(
            ((corners_px[:, 0] - K[0, 2]) / K[0, 0], (corners_px[:, 1] - K[1, 2]) / K[1, 1], np.ones(4)), -1
        )
        corners = C + (rays * depth) @ R  # camera → world: R^T x, written as x @ R
        a = np.vstack((np.repeat(C[None], 4, 0), corners))
        b = np.vstack((corners, np.roll(corners, -1, 0)))
        pa, pb, _, keep = self._segments(f, a, b)
        for i in np.nonzero(keep)[0]:
            d.line((*pa[i], *pb[i]), fill=CAMERA, width=max(int(self.unit * 1.2), 1))
        top = corners[:2].mean(0)  # a tick above the top edge shows which way is up in the video
        tick = top + (top - corners[2:].mean(0)) * 0.25
        pa, pb, _, keep = self._segments(f, top[None], tick[None])
        if keep[0]:
            d.line((*pa[0], *pb[0]), fill=CAMERA, width=max(int(self.unit * 1.2), 1))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.array([0.0, 1.0, 0.0])


def _unique_labels(motions):
    seen, out = set(), []
    for m in motions:
        if m.label not in seen:
            seen.add(m.label)
            out.append(m)
    return out
