"""The strip under the frames: one joint's speed and acceleration over time, with a moving cursor.

The curves are drawn once into a background image; each frame only copies it and draws
the cursor and the current values, so the strip costs next to nothing per frame.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw

from .draw import font, mix, text
from .plots import speed_and_accel
from .scene import Motion

BG, AXIS, LABEL = (22, 24, 30), (90, 95, 105), (200, 204, 212)


class TracePanel:
    """Speed (m/s, left) and acceleration magnitude (m/s², right) of ``joint`` for each motion, world frame."""

    def __init__(
        self,
        motions: Sequence[Motion],
        lookups: Sequence[np.ndarray],
        size: tuple[int, int],
        joint: int,
        joint_name: str,
    ):
        self.size, self.lookups, self.motions = size, list(lookups), list(motions)
        w, h = size
        F = len(lookups[0])
        self.F = F
        s = max(int(round(h / 12)), 9)
        self.s = s
        pad_l, pad_r, pad_t, pad_b = int(s * 4.2), int(s * 1.2), int(s * 2.0), int(s * 1.8)
        half = w // 2
        self.boxes = [(pad_l, pad_t, half - pad_r, h - pad_b), (half + pad_l, pad_t, w - pad_r, h - pad_b)]
        series = []  # per motion: (speed on the timeline (F,), accel (F,)), NaN where undefined
        for m, lk in zip(self.motions, self.lookups):
            v, a = speed_and_accel(m.joints[:, joint], m.fps)
            vt = np.full(m.num_frames, np.nan)
            at = np.full(m.num_frames, np.nan)
            vt[1:] = v  # conventions: velocity from frame 1, acceleration frames 1..T-2
            at[1:-1] = a
            ok = lk >= 0
            sv, sa = np.full(F, np.nan), np.full(F, np.nan)
            sv[ok], sa[ok] = vt[lk[ok]], at[lk[ok]]
            series.append((sv, sa))
        self.series = series
        self.ymax = []
        for i in range(2):
            vals = np.concatenate([s_[i][np.isfinite(s_[i])] for s_ in series] or [np.zeros(1)])
            top = float(np.percentile(vals, 99.5)) * 1.1 if vals.size else 1.0
            self.ymax.append(max(top, 0.05 if i == 0 else 0.5))
        self.bg = self._background(joint_name)

    def _xy(self, i: int, f: np.ndarray, y: np.ndarray):
        x0, y0, x1, y1 = self.boxes[i]
        x = x0 + (x1 - x0) * f / max(self.F - 1, 1)
        yy = y1 - (y1 - y0) * np.clip(y / self.ymax[i], 0, 1.02)
        return x, yy

    def _background(self, joint_name: str) -> Image.Image:
        img = Image.new("RGB", self.size, BG)
        d = ImageDraw.Draw(img)
        s = self.s
        fps = self.motions[0].fps
        names = (f"{joint_name.replace('_', ' ')} speed (m/s)", f"{joint_name.replace('_', ' ')} acceleration (m/s^2)")
        for i, (x0, y0, x1, y1) in enumerate(self.boxes):
            for q in (0.0, 0.5, 1.0):
                yy = y1 - (y1 - y0) * q
                d.line((x0, yy, x1, yy), fill=mix(AXIS, BG, 0.5) if q else AXIS, width=1)
                d.text((x0 - s * 0.4, yy), f"{self.ymax[i] * q:.2g}", font=font(s), fill=LABEL, anchor="rm")
            d.line((x0, y0, x0, y1), fill=AXIS, width=1)
            d.text((x0, y0 - s * 0.5), names[i], font=font(s), fill=LABEL, anchor="lb")
            dur = (self.F - 1) / fps
            step = _nice_step(dur)
            for tsec in np.arange(0, dur + 1e-9, step):
                x = x0 + (x1 - x0) * tsec / max(dur, 1e-9)
                d.line((x, y1, x, y1 + s * 0.3), fill=AXIS, width=1)
                d.text((x, y1 + s * 0.4), f"{tsec:g} s", font=font(s), fill=LABEL, anchor="mt")
            for m, ser in zip(self.motions, self.series):
                y = ser[i]
                f = np.arange(self.F)
                ok = np.isfinite(y)
                x, yy = self._xy(i, f, np.nan_to_num(y))
                lw = 2 if m.kind == "refined" else 1
                for run in _runs(ok):
                    if len(run) > 1:
                        d.line([(float(x[j]), float(yy[j])) for j in run], fill=m.colour, width=lw)
        return img

    def render(self, f: int) -> Image.Image:
        img = self.bg.copy()
        d = ImageDraw.Draw(img)
        for i, (x0, y0, x1, y1) in enumerate(self.boxes):
            x, _ = self._xy(i, np.array(f), np.array(0.0))
            d.line((float(x), y0, float(x), y1), fill=(240, 240, 240), width=1)
            for m, ser in zip(self.motions, self.series):
                v = ser[i][f]
                if np.isfinite(v):
                    _, yy = self._xy(i, np.array(f), np.array(v))
                    r = self.s * 0.3
                    d.ellipse(
                        (float(x) - r, float(yy) - r, float(x) + r, float(yy) + r), fill=m.colour, outline=(0, 0, 0)
                    )
        t = f / self.motions[0].fps
        text(d, (self.size[0] - self.s * 0.5, self.s * 0.4), f"t = {t:5.2f} s", self.s, fill=LABEL, anchor="ra")
        return img


def _nice_step(dur: float) -> float:
    for step in (0.5, 1, 2, 5, 10, 20, 30, 60, 120, 300):
        if dur / step <= 8:
            return float(step)
    return 600.0


def _runs(ok: np.ndarray):
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return []
    cuts = np.nonzero(np.diff(idx) > 1)[0] + 1
    return np.split(idx, cuts)
