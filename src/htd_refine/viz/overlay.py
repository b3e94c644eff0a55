"""The in-camera panel: each motion projected with its own video camera, drawn on the frame."""
from __future__ import annotations

from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from .draw import disc, legend_image, mix, shade, text_image, ui_size
from .scene import COCO_EDGES, COLOURS, OVERLAY_BONES, Motion

KP_MIN_CONF = 0.3  # keypoints below this confidence are not drawn (nor used much by the refinement)


class OverlayPanel:
    """Draws the projected bodies, 2D keypoints and locked contacts on video frames (or a neutral background).

    motions: drawn in order (later on top; put the refinement last).
    lookups: per motion, (F,) motion frame index of each rendered video frame, -1 if absent.
    size: (w, h) of the video / image, pixels.
    """

    def __init__(
        self,
        motions: Sequence[Motion],
        lookups: Sequence[np.ndarray],
        size: tuple[int, int],
        show_keypoints: bool = True,
    ):
        self.motions, self.lookups, self.size = list(motions), list(lookups), size
        w, h = size
        self.unit = max(min(w, h) / 240.0, 1.0)  # line width in px: 3 px at 720 px
        self.uv, self.z, self.cuv = [], [], []
        for m in self.motions:
            uv, z = m.project(m.joints)
            cuv, _ = m.project(m.contact_points)
            self.uv.append(uv)
            self.z.append(z)
            self.cuv.append(cuv)
        self.show_keypoints = show_keypoints
        self._hud_imgs = None
        # The keypoints the refinement used: each refined person's (else any motion's that has them).
        with_kp = [m for m in self.motions if m.kp2d is not None]
        self.kp_sources = [m for m in with_kp if m.kind == "refined"] or with_kp[-1:]

    def background(self) -> np.ndarray:
        """Neutral grey gradient at the input's resolution (no video given)."""
        w, h = self.size
        g = np.linspace(70, 40, h)[:, None, None]
        return np.broadcast_to(g, (h, w, 3)).astype(np.uint8).copy()

    def draw(self, img: Image.Image, f: int) -> None:
        """Draw frame ``f`` (index into the lookups) onto ``img`` in place."""
        d = ImageDraw.Draw(img)
        u = self.unit
        for k, m in enumerate(self.motions):
            t = self.lookups[k][f]
            if t < 0:
                continue
            refined = m.kind == "refined"
            lw = u * (1.0 if refined else 0.8)
            uv, z = self.uv[k][t], self.z[k][t]
            vis = z > 0.05
            order = sorted(OVERLAY_BONES, key=lambda e: -(z[e[0]] + z[e[1]]))  # far bones first
            dark = shade(m.colour, 0.35)
            for a, b in order:  # outline first so the colour reads on any video
                if vis[a] and vis[b]:
                    d.line((*uv[a], *uv[b]), fill=dark, width=int(round(lw * 2 + 2)))
            for a, b in order:
                if vis[a] and vis[b]:
                    d.line((*uv[a], *uv[b]), fill=m.colour, width=int(round(lw * 2)))
            if refined:  # locked contacts: rings under the joint dots, so the joints stay visible
                for p in np.nonzero(m.contact[t])[0]:
                    x, y = self.cuv[k][t, p]
                    disc(d, x, y, u * 4.2, outline=(0, 0, 0), width=max(int(u * 1.6), 2))
                    disc(d, x, y, u * 4.0, outline=COLOURS["contact"], width=max(int(u), 1))
            for j in np.argsort(-z):
                if vis[j]:
                    disc(d, uv[j, 0], uv[j, 1], max(lw * 1.5, 2.5), fill=m.colour, outline=dark)
        if self.show_keypoints:
            for m in self.kp_sources:
                self._keypoints(d, f, m)
        self._hud(img)

    def _keypoints(self, d: ImageDraw.ImageDraw, f: int, m: Motion) -> None:
        k = next(i for i, x in enumerate(self.motions) if x is m)
        t = self.lookups[k][f]
        if t < 0:
            return
        kp, conf = m.kp2d[t], (m.kp2d_conf[t] if m.kp2d_conf is not None else np.ones(17))
        col, u = COLOURS["keypoints"], self.unit
        for a, b in COCO_EDGES:
            if conf[a] >= KP_MIN_CONF and conf[b] >= KP_MIN_CONF:
                d.line((*kp[a], *kp[b]), fill=mix(col, (0, 0, 0), 0.3), width=max(int(u * 0.6), 1))
        for j in range(17):
            if conf[j] >= KP_MIN_CONF:
                x, y = kp[j]
                r = u * 1.1
                d.line((x - r * 1.6, y, x + r * 1.6, y), fill=(0, 0, 0), width=max(int(u * 0.9), 1) + 2)
                d.line((x, y - r * 1.6, x, y + r * 1.6), fill=(0, 0, 0), width=max(int(u * 0.9), 1) + 2)
                d.line((x - r * 1.6, y, x + r * 1.6, y), fill=col, width=max(int(u * 0.9), 1))
                d.line((x, y - r * 1.6, x, y + r * 1.6), fill=col, width=max(int(u * 0.9), 1))

    def legend_items(self):
        seen, items = set(), []
        for m in self.motions:
            if m.label not in seen:
                seen.add(m.label)
                items.append((m.label, m.colour))
        if self.show_keypoints and self.kp_sources:
            items.append(("2D keypoints", COLOURS["keypoints"]))
        items.append(("locked contact", COLOURS["contact"]))
        return items

    def _hud(self, img: Image.Image) -> None:
        s = ui_size(self.size[1])
        if self._hud_imgs is None:  # text is dear to rasterise: once, then pasted
            self._hud_imgs = (legend_image(self.legend_items(), s), text_image("camera view", s))
        leg, ttl = self._hud_imgs
        img.paste(leg, (int(s * 0.6), int(s * 0.6)), leg)
        img.paste(ttl, (int(self.size[0] - s * 0.6 - ttl.size[0]), int(s * 0.6)), ttl)
