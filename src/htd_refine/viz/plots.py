"""Speed and acceleration of chosen joints over time, for several versions of one motion."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence, Union

import numpy as np

from ..io.atomic import atomic_path

#: Line styles that keep GT, init and refined apart in greyscale print too.
_STYLE = {"gt": dict(color="k", lw=1.6), "init": dict(color="tab:red", lw=0.9, alpha=0.8),
          "refined": dict(color="tab:blue", lw=1.2)}


def speed_and_accel(joints: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint speed (T-1, J) in m/s and acceleration magnitude (T-2, J) in m/s² from positions (T, J, 3) in
    metres."""
    v = np.linalg.norm(np.diff(joints, axis=0), axis=-1) * fps
    a = np.linalg.norm(joints[2:] - 2 * joints[1:-1] + joints[:-2], axis=-1) * fps**2
    return v, a


def plot_dynamics(
    path: Union[str, Path],
    motions: Mapping[str, np.ndarray],
    fps: float,
    joint_indices: Sequence[int],
    joint_names: Sequence[str],
    title: str = "",
) -> Path:
    """Write a PNG with one row per joint: speed (left) and acceleration (right) over time.

    motions: label → joints (T, J, 3), metres, any frame (speed is frame-invariant up to
    camera motion; pass camera-space joints to compare with camera-space cues).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(joint_indices)
    fig, axes = plt.subplots(n, 2, figsize=(11, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for label, joints in motions.items():
        v, a = speed_and_accel(np.asarray(joints, np.float64), fps)
        tv, ta = np.arange(1, len(v) + 1) / fps, np.arange(1, len(a) + 1) / fps
        style = _STYLE.get(label.split()[0].lower(), {})
        for r, j in enumerate(joint_indices):
            axes[r, 0].plot(tv, v[:, j], label=label, **style)
            axes[r, 1].plot(ta, a[:, j], label=label, **style)
    for r, name in enumerate(joint_names):
        axes[r, 0].set_ylabel(f"{name}\nspeed (m/s)")
        axes[r, 1].set_ylabel("accel. (m/s²)")
    axes[-1, 0].set_xlabel("time (s)")
    axes[-1, 1].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)
