"""Find motion files under a folder and load them as clips."""

from __future__ import annotations

import os
from pathlib import Path

from .ase import is_ase_file, load_ase
from .asf_amc import load_asf_amc
from .bvh import load_bvh
from .clip import MocapClip
from .deepmimic import is_deepmimic_file, load_deepmimic
from .glitch import GlitchReport, clean_glitches
from .resample import resample_clip

__all__ = ["find_clips", "load_clip", "load_pool", "find_asf_for"]


def find_asf_for(amc: Path) -> Path | None:
    """The skeleton for ``amc``: a sibling ``.asf`` whose stem prefixes the
    AMC stem (CMU: ``131.asf`` for ``131_01.amc``), else the only one there."""
    cands = sorted(amc.parent.glob("*.asf"))
    best = [a for a in cands if amc.stem.startswith(a.stem)]
    if best:
        return max(best, key=lambda a: len(a.stem))
    return cands[0] if len(cands) == 1 else None


def find_clips(root: str | os.PathLike) -> list[Path]:
    """Recursively list loadable motion files under ``root`` (sorted).

    BVH (``*.bvh``), AMC with a sibling ASF, DeepMimic ``*.txt`` JSON with a
    ``"Frames"`` field, and ASE object ``*.npy``.
    """
    root = Path(root)
    if not root.exists():
        raise ValueError(f"{root}: folder does not exist")
    out = []
    for p in sorted(root.rglob("*")):
        if not p.is_file():
            continue
        suf = p.suffix.lower()
        if suf == ".bvh" or (suf == ".amc" and find_asf_for(p) is not None) \
                or (suf == ".txt" and is_deepmimic_file(p)) or (suf == ".npy" and is_ase_file(p)):
            out.append(p)
    return out


def load_clip(path: str | os.PathLike) -> MocapClip:
    """Load one motion file, dispatching on its format."""
    p = Path(path)
    suf = p.suffix.lower()
    if suf == ".bvh":
        return load_bvh(p)
    if suf == ".amc":
        asf = find_asf_for(p)
        if asf is None:
            raise ValueError(f"{p}: no sibling .asf skeleton found")
        return load_asf_amc(asf, p)
    if suf == ".txt":
        return load_deepmimic(p)
    if suf == ".npy":
        return load_ase(p)
    raise ValueError(f"{p}: unknown motion format '{suf}'")


def load_pool(root: str | os.PathLike, fps: float = 30.0, max_clips: int | None = None, *,
              max_speed: float = 12.0, min_segment_frames: int = 10,
              progress: bool = True,
              reports: list[GlitchReport] | None = None) -> list[MocapClip]:
    """Load every clip under ``root``, resampled to ``fps`` and glitch-cleaned.

    A clip may come back as several segments (split at long glitches).
    Pass a list as ``reports`` to collect the per-clip :class:`GlitchReport`.
    """
    paths = find_clips(root)
    if max_clips is not None:
        paths = paths[:max_clips]
    from ..core.progress import Progress

    bar = Progress(progress, len(paths), "mocap", unit="clip")
    pool: list[MocapClip] = []
    for p in paths:
        clip = resample_clip(load_clip(p), fps)
        cleaned, rep = clean_glitches(clip, max_speed=max_speed,
                                      min_segment_frames=min_segment_frames)
        if reports is not None:
            reports.append(rep)
        pool.extend(cleaned)
        bar.advance()
    bar.close()
    return pool
