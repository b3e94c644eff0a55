"""A tiny synthetic video and a fake keypoint detector (detect tests)."""
from pathlib import Path

import numpy as np


def write_video(path, n=8, size=(64, 48), fps=30):
    from htd_refine.io.video import VideoWriter

    with VideoWriter(path, fps=fps, size=size) as w:
        for i in range(n):
            img = np.zeros((size[1], size[0], 3), np.uint8)
            img[:, : 4 + 4 * i] = 200  # content changes so frames differ
            w.write(img)
    return Path(path)


class FakeDetector:
    """Returns landmarks on a line through the box centre; counts calls."""

    calls = 0

    def __init__(self, tracking):
        self.tracking = tracking

    def __call__(self, image, box=None):
        FakeDetector.calls += 1
        if box is None:
            return None  # "no person found"
        L = np.zeros((33, 4), np.float32)
        L[:, 0] = box[0] + np.linspace(-5, 5, 33)
        L[:, 1] = box[1] + np.linspace(-10, 10, 33)
        L[:, 2:] = 0.9
        return L

    def close(self):
        pass
