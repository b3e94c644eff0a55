"""Retarget a motion-capture pool once and cache the ground truth per clip file.

Retargeting (:func:`htd_refine.bench.retarget.retarget_clip`, IK over every frame) costs a few
seconds per clip on a CPU; PVA-Net training and the benchmark both need the whole pool, many
times. So each source file's :class:`~htd_refine.bench.retarget.GroundTruth` segments are
written once as one npz under::

    $HTD_REFINE_CACHE/gt/<hash>/<subset>/<stem>-<key>.npz     (default ~/.cache/htd-refine)

``<hash>`` covers everything that changes the result: the retarget config, the loader
settings (fps, glitch cleaning), the body class, family and rest joints (the body asset).
``<key>`` covers the source file: absolute path, size and modification time, so an edited
clip is retargeted again. Cache files hold plain arrays only (``allow_pickle=False``).

A *subset* is the top-level folder under ``root`` (``bandai_namco_1``, ``cmu_131_bvh``, ...);
files directly in ``root`` belong to subset ``""``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..io.atomic import save_npz
from .retarget import GroundTruth, RetargetConfig, retarget_clip

CACHE_VERSION = 1
#: Loader settings (as in :func:`htd_refine.mocap.load_pool`) that are part of the cache hash.
LOAD_SETTINGS = {"fps": 30.0, "max_speed": 12.0, "min_segment_frames": 10}
_ARRAYS = ("global_orient", "body_pose", "transl", "joints", "coco17", "feet")
_SCALARS = ("fps", "scale", "fit_error_mm_mean", "fit_error_mm_max", "seconds")
_STRINGS = ("name", "family", "source", "skeleton")


def default_cache_root() -> Path:
    """``$HTD_REFINE_CACHE`` or ``~/.cache/htd-refine``."""
    env = os.environ.get("HTD_REFINE_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "htd-refine"


def config_hash(cfg: RetargetConfig, body) -> str:
    """Short hash of the retarget config, loader settings and body asset."""
    rest = body.rest_joints().detach().cpu().double().numpy()
    h = hashlib.sha1()
    h.update(json.dumps({"v": CACHE_VERSION, "cfg": dataclasses.asdict(cfg), "load": LOAD_SETTINGS,
                         "body": type(body).__name__, "family": body.family}, sort_keys=True).encode())
    h.update(np.round(rest, 6).tobytes())
    return h.hexdigest()[:12]


def _file_key(path: Path) -> str:
    """Cache key of a source file: its name and its bytes.

    Not its path or mtime: a dataset copied again (a new checkout of ``../shared``, another
    machine, a restored backup) keeps its cache, and a file edited in place gets a new key.
    Hashing a mocap file (≤ a few MB) costs milliseconds against seconds of retargeting.
    """
    h = hashlib.sha1(path.name.encode() + b"\0")
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:12]


def subset_of(path: Path, root: Path) -> str:
    rel = path.relative_to(root).parts
    return rel[0] if len(rel) > 1 else ""


def list_sources(root: str | os.PathLike, subsets: Optional[Sequence[str]] = None,
                 max_clips: Optional[int] = None) -> list[tuple[str, Path]]:
    """(subset, file) pairs under ``root``, sorted; ``max_clips`` caps each subset, spread evenly over it.

    Even spreading matters: files are sorted by name and Bandai's names start with the motion
    ("bow_", "dash_", ...), so the first N would all be one motion.
    """
    from ..mocap import find_clips

    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: mocap folder does not exist")
    by_subset: dict[str, list[Path]] = {}
    for p in find_clips(root):
        by_subset.setdefault(subset_of(p, root), []).append(p)
    if subsets is not None:
        unknown = [s for s in subsets if s not in by_subset]
        if unknown:
            raise FileNotFoundError(f"{root}: no motion files in subset(s) {unknown}; found {sorted(by_subset)}")
        names = list(subsets)
    else:
        names = sorted(by_subset)
    out = []
    for s in names:
        files = by_subset[s]
        if max_clips is not None and len(files) > max_clips:
            idx = np.unique(np.linspace(0, len(files) - 1, max_clips).round().astype(int))
            files = [files[i] for i in idx]
        out += [(s, f) for f in files]
    return out


def _gt_to_arrays(gts: Sequence[GroundTruth]) -> dict:
    d = {"n_segments": np.int64(len(gts)), "version": np.int64(CACHE_VERSION)}
    for i, g in enumerate(gts):
        for k in _ARRAYS:
            d[f"s{i}_{k}"] = np.asarray(getattr(g, k), np.float32)
        for k in _SCALARS:
            d[f"s{i}_{k}"] = np.float64(getattr(g, k))
        for k in _STRINGS:
            d[f"s{i}_{k}"] = np.array(str(getattr(g, k)))
        d[f"s{i}_per_joint"] = np.array(json.dumps(g.fit_error_mm_per_joint))
    return d


def _arrays_to_gt(data, subset: str) -> list[GroundTruth]:
    out = []
    for i in range(int(data["n_segments"])):
        kw = {k: data[f"s{i}_{k}"].astype(np.float64) for k in _ARRAYS}
        kw.update({k: float(data[f"s{i}_{k}"]) for k in _SCALARS})
        kw.update({k: str(data[f"s{i}_{k}"]) for k in _STRINGS})
        kw["fit_error_mm_per_joint"] = json.loads(str(data[f"s{i}_per_joint"]))
        g = GroundTruth(**kw)
        g.subset = subset  # type: ignore[attr-defined]  # provenance for filtering / reports
        out.append(g)
    return out


def retarget_file(path: Path, body, cfg: RetargetConfig) -> list[GroundTruth]:
    """Load, resample, glitch-clean and retarget one file (one GT per clean segment)."""
    from ..mocap import clean_glitches, load_clip, resample_clip

    clip = resample_clip(load_clip(path), LOAD_SETTINGS["fps"])
    segs, _ = clean_glitches(clip, max_speed=LOAD_SETTINGS["max_speed"],
                             min_segment_frames=LOAD_SETTINGS["min_segment_frames"])
    out = []
    for k, seg in enumerate(segs):
        try:
            g = retarget_clip(seg, body, cfg)
        except ValueError as e:  # too short, or no correspondence for this skeleton
            print(f"gt-cache: skipping {path} segment {k}: {e}", file=sys.stderr)
            continue
        if len(segs) > 1:
            g.name = f"{g.name}#{k}"
        out.append(g)
    return out


def load_gt_pool(root: str | os.PathLike, subsets: Optional[Sequence[str]] = None, max_clips: Optional[int] = None,
                 body=None, cache_dir: Optional[str | os.PathLike] = None, cfg: Optional[RetargetConfig] = None,
                 progress: bool = True, cached_only: bool = False) -> list[GroundTruth]:
    """Ground truth of every clip under ``root`` (retargeted on first use, then read from the cache).

    Args:
        root: mocap folder (e.g. ``../shared/data/mocap``).
        subsets: top-level folder names to keep (e.g. ``["bandai_namco_1", "cmu_131_bvh"]``); None = all.
        max_clips: at most this many files **per subset**, spread evenly over its sorted list.
        body: body model (default ``SkeletonBody(family=cfg.family)``).
        cache_dir: the cache root (default :func:`default_cache_root`); ``gt/<hash>/`` is appended.
        cfg: retarget settings (default :class:`RetargetConfig`()).
        cached_only: skip files that are not cached yet instead of retargeting them (e.g. a
            training run that picks up clips while another process fills the cache).
    Returns:
        GroundTruth segments in file order; each carries ``.subset``.
    """
    cfg = cfg or RetargetConfig()
    if body is None:
        from ..body.skeleton import SkeletonBody

        body = SkeletonBody(family=cfg.family)
    base = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_root()
    cdir = base / "gt" / config_hash(cfg, body)
    sources = list_sources(root, subsets, max_clips)
    from ..core.progress import Progress

    bar = Progress(progress, len(sources), "ground truth", unit="file")
    pool: list[GroundTruth] = []
    for subset, path in sources:
        f = cdir / (subset or "_root") / f"{path.stem}-{_file_key(path)}.npz"
        gts = None
        if f.exists():
            try:
                with np.load(f, allow_pickle=False) as data:
                    gts = _arrays_to_gt(data, subset)
            except Exception as e:  # a torn or foreign file: rebuild it
                print(f"gt-cache: rebuilding {f} ({e.__class__.__name__}: {e})", file=sys.stderr)
        if gts is None and cached_only:
            continue
        if gts is None:
            gts = retarget_file(path, body, cfg)
            save_npz(f, **_gt_to_arrays(gts))
            for g in gts:
                g.subset = subset  # type: ignore[attr-defined]
        pool.extend(gts)
        bar.advance()
    bar.close()
    return pool


def fit_error_lines(pool: Sequence[GroundTruth], per_clip: bool = False) -> list[str]:
    """Retargeting (IK) fit error, mm: one line per subset (mean / max of the clips' means), or per clip."""
    if per_clip:
        return [f"  {getattr(g, 'subset', '')}/{g.name}: IK fit error {g.fit_error_mm_mean:.1f} mm mean, "
                f"{g.fit_error_mm_max:.0f} mm max" for g in pool]
    by: dict[str, list[float]] = {}
    for g in pool:
        by.setdefault(getattr(g, "subset", ""), []).append(g.fit_error_mm_mean)
    return [f"  {s}: {len(v)} clips, IK fit error per clip {np.mean(v):.1f} mm mean (worst clip {np.max(v):.1f} mm)"
            for s, v in by.items()]


__all__ = [
    "load_gt_pool", "fit_error_lines", "list_sources", "config_hash", "default_cache_root", "retarget_file",
    "CACHE_VERSION",
]
