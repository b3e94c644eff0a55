"""The common in-memory motion-capture clip used by every loader.

Conventions (project-wide): world frame y-up and gravity-aligned, metres,
seconds; ``positions`` are global joint positions with shape (T, J, 3).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["MocapClip", "SKELETON_TAGS"]

#: skeleton tags a loader may put in :attr:`MocapClip.skeleton`
SKELETON_TAGS = ("bandai", "cmu", "cmu_asf", "deepmimic", "ase", "bvh-generic")


@dataclass
class MocapClip:
    """One motion clip.

    Attributes:
        name: clip name (usually the file stem).
        joint_names: J names; ``parents[j] < j`` is not required but the root
            has parent -1.
        parents: (J,) int parent indices, -1 for the root.
        positions: (T, J, 3) float64 global joint positions, metres, world y-up.
        fps: nominal frame rate in Hz (for clips with per-frame ``times``,
            1 / median frame interval).
        source: the file the clip came from.
        skeleton: a tag from :data:`SKELETON_TAGS`.
        local_rotations: optional (T, J, 3, 3) joint rotations relative to the
            parent frame (root: relative to world y-up), if the format has them.
        offsets: optional (J, 3) rest offsets from the parent joint in the
            parent frame, metres.
        times: optional (T,) frame timestamps in seconds, for formats with a
            per-frame dt (uneven spacing); ``None`` means ``arange(T) / fps``.
        meta: free-form extra information (unit scale used, notes, ...).
    """

    name: str
    joint_names: list[str]
    parents: np.ndarray
    positions: np.ndarray
    fps: float
    source: str
    skeleton: str
    local_rotations: np.ndarray | None = None
    offsets: np.ndarray | None = None
    times: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.joint_names = list(self.joint_names)
        j = len(self.joint_names)
        where = f"{self.source}: clip '{self.name}'"
        if self.positions.ndim != 3 or self.positions.shape[1:] != (j, 3):
            raise ValueError(f"{where}: positions shape {self.positions.shape} != (T, {j}, 3)")
        if self.parents.shape != (j,):
            raise ValueError(f"{where}: parents shape {self.parents.shape} != ({j},)")
        if not (self.fps > 0 and np.isfinite(self.fps)):
            raise ValueError(f"{where}: fps must be positive, got {self.fps}")
        if self.times is not None:
            self.times = np.asarray(self.times, dtype=np.float64)
            if self.times.shape != (self.positions.shape[0],):
                raise ValueError(f"{where}: times shape {self.times.shape} != (T,)")
        if self.local_rotations is not None:
            self.local_rotations = np.asarray(self.local_rotations, dtype=np.float64)
            if self.local_rotations.shape != (self.positions.shape[0], j, 3, 3):
                raise ValueError(f"{where}: local_rotations shape {self.local_rotations.shape}")
        if self.offsets is not None:
            self.offsets = np.asarray(self.offsets, dtype=np.float64)

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def frame_times(self) -> np.ndarray:
        """(T,) timestamps in seconds (``times`` or ``arange(T) / fps``)."""
        if self.times is not None:
            return self.times
        return np.arange(self.num_frames, dtype=np.float64) / self.fps

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        t = self.frame_times()
        return float(t[-1] - t[0]) if len(t) else 0.0

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"{self.source}: no joint '{name}' in clip '{self.name}'") from None

    def replace(self, **changes: Any) -> "MocapClip":
        """A copy with some fields replaced (dataclasses.replace)."""
        return dataclasses.replace(self, **changes)

    def subclip(self, start: int, stop: int, name: str | None = None) -> "MocapClip":
        """Frames ``[start, stop)`` as a new clip (times rebased to 0)."""
        sl = slice(start, stop)
        times = None
        if self.times is not None:
            times = self.times[sl] - self.times[start]
        return self.replace(
            name=name or self.name,
            positions=self.positions[sl].copy(),
            local_rotations=None if self.local_rotations is None else self.local_rotations[sl].copy(),
            times=times,
            meta=dict(self.meta),
        )
