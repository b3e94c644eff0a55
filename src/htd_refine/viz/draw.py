"""Pillow drawing primitives shared by the panels (C-speed rasterisation, no OpenGL needed)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import ImageDraw, ImageFont

Colour = tuple[int, int, int]

#: Screen direction the light comes from (up-left), for the fake cylinder shading.
LIGHT_2D = np.array([-0.55, -0.83])


def shade(c: Colour, k: float) -> Colour:
    """Darken (k < 1) or lighten towards white (k > 1) a colour."""
    if k <= 1:
        return tuple(int(v * k) for v in c)
    w = min(k - 1.0, 1.0)
    return tuple(int(v + (255 - v) * w) for v in c)


def mix(a: Colour, b: Colour, w: float) -> Colour:
    """``(1 - w) a + w b``."""
    return tuple(int(round(x + (y - x) * w)) for x, y in zip(a, b))


def ui_size(height: int) -> int:
    """Text size (px) for a panel of ``height`` px: legible on a phone screen, never huge."""
    return max(int(round(height / 58)), 10)


@lru_cache(maxsize=32)
def font(size: int):
    """Pillow's bundled scalable font at ``size`` px (FreeType); bitmap default font without it."""
    try:
        return ImageFont.load_default(size=max(int(size), 6))
    except (TypeError, OSError, ImportError):  # Pillow < 10.1 or no FreeType
        return ImageFont.load_default()


def disc(d: ImageDraw.ImageDraw, x: float, y: float, r: float, fill=None, outline=None, width: int = 1) -> None:
    d.ellipse((x - r, y - r, x + r, y + r), fill=fill, outline=outline, width=width)


def capsule(d: ImageDraw.ImageDraw, p: np.ndarray, q: np.ndarray, r: float, fill: Colour) -> None:
    """A flat capsule (thick line with round caps) from p to q, radius r px."""
    w = max(int(round(2 * r)), 1)
    d.line((float(p[0]), float(p[1]), float(q[0]), float(q[1])), fill=fill, width=w)
    if r >= 1.0:
        disc(d, p[0], p[1], r - 0.5, fill=fill)
        disc(d, q[0], q[1], r - 0.5, fill=fill)


def shaded_capsule(d: ImageDraw.ImageDraw, p: np.ndarray, q: np.ndarray, r: float, base: Colour) -> None:
    """A capsule that reads as a cylinder: dark rim, base body, highlight shifted towards the light."""
    if r < 1.5:
        capsule(d, p, q, max(r, 0.8), base)
        return
    capsule(d, p, q, r, shade(base, 0.5))
    off = LIGHT_2D * r * 0.22
    capsule(d, p + off, q + off, r * 0.72, base)
    off2 = LIGHT_2D * r * 0.42
    capsule(d, p + off2, q + off2, r * 0.3, shade(base, 1.45))


def shaded_sphere(d: ImageDraw.ImageDraw, c: np.ndarray, r: float, base: Colour) -> None:
    disc(d, c[0], c[1], r, fill=shade(base, 0.5))
    o = LIGHT_2D * r * 0.2
    disc(d, c[0] + o[0], c[1] + o[1], r * 0.74, fill=base)
    o = LIGHT_2D * r * 0.42
    disc(d, c[0] + o[0], c[1] + o[1], r * 0.3, fill=shade(base, 1.45))


def text(d: ImageDraw.ImageDraw, xy, s: str, size: int, fill=(255, 255, 255), shadow=(0, 0, 0), anchor="la") -> None:
    """Text with a one-pixel shadow so it reads on video."""
    f = font(size)
    if shadow is not None:
        o = max(1, size // 14)
        d.text((xy[0] + o, xy[1] + o), s, font=f, fill=shadow, anchor=anchor)
    d.text(xy, s, font=f, fill=fill, anchor=anchor)


def legend(d: ImageDraw.ImageDraw, x: float, y: float, items, size: int, box=True) -> None:
    """Coloured swatches with labels, one per line, on a translucent-looking dark box."""
    f = font(size)
    pad = size * 0.5
    widths = [d.textlength(label, font=f) for label, _ in items]
    w = max(widths, default=0) + size * 1.9 + 2 * pad
    h = len(items) * size * 1.35 + 2 * pad - size * 0.35
    if box:
        d.rounded_rectangle((x, y, x + w, y + h), radius=size * 0.4, fill=(18, 20, 26))
    yy = y + pad
    for label, colour in items:
        d.rounded_rectangle(
            (x + pad, yy + size * 0.1, x + pad + size * 1.1, yy + size * 0.9), radius=size * 0.2, fill=colour
        )
        d.text((x + pad + size * 1.5, yy), label, font=f, fill=(235, 235, 235))
        yy += size * 1.35


def legend_image(items, size: int, title: str = ""):
    """The legend (and an optional title line above nothing) pre-drawn once as an RGBA image.

    Text rasterisation is the dearest Pillow call per frame; panels paste this instead.
    """
    from PIL import Image

    f = font(size)
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    pad = size * 0.5
    w = max([probe.textlength(label, font=f) for label, _ in items] or [0]) + size * 1.9 + 2 * pad
    h = len(items) * size * 1.35 + 2 * pad - size * 0.35
    img = Image.new("RGBA", (int(w) + 2, int(h) + 2), (0, 0, 0, 0))
    legend(ImageDraw.Draw(img), 0, 0, items, size)
    return img


def text_image(s: str, size: int, fill=(255, 255, 255)):
    """One line of shadowed text pre-drawn as an RGBA image."""
    from PIL import Image

    f = font(size)
    probe = ImageDraw.Draw(Image.new("RGBA", (1, 1)))
    x0, y0, x1, y1 = probe.textbbox((0, 0), s, font=f)
    img = Image.new("RGBA", (int(x1) + 4, int(y1) + 4), (0, 0, 0, 0))
    text(ImageDraw.Draw(img), (0, 0), s, size, fill=fill)
    return img
