"""Every supported mocap format, on a real file from ../shared, goes through retargeting.

Loading alone is not enough (issue #10: CMU's native ASF/AMC loaded but no correspondence
matched its bone names, so every clip was skipped). Each case loads one real clip with the
format's loader, resamples it to 30 fps, fits the body through the automatically chosen
correspondence table and checks the fit error. Skipped when ../shared/data is absent.
"""
from __future__ import annotations

import pytest

from htd_refine.bench.retarget import CORRESPONDENCE, RetargetConfig, retarget_clip
from htd_refine.data import data_dir
from htd_refine.mocap import load_clip, resample_clip

DATA = data_dir()

# (format, glob under mocap/, expected table, max mean fit error mm on 60 frames / 200 iterations).
# Measured (2-core CPU, torch 2.13 CPU): Bandai 32.1, CMU BVH 33.3, CMU ASF 27.5, DeepMimic 24.3, ASE 24.3.
CASES = [
    ("bvh-bandai", "bandai_namco_1/data/*.bvh", "bandai", 45.0),
    ("bvh-cmu", "cmu_131_bvh/*.bvh", "cmu", 45.0),
    ("asf-amc-cmu", "cmu_asfamc/subjects/01/01_01.amc", "cmu_asf", 30.0),
    ("deepmimic", "deepmimic/motions/*walk*.txt", "deepmimic", 40.0),
    ("ase", "ase/motions/*walk*.npy", "ase", 40.0),
]


def test_real_files_retarget():
    """Each format's first real clip (every one found under mocap/) fits through its table, closely."""
    bad, seen = [], []
    for fmt, pattern, table, max_mm in CASES:
        hits = sorted((DATA / "mocap").glob(pattern))
        if not hits:
            continue
        seen.append(fmt)
        clip = resample_clip(load_clip(hits[0]), 30.0)
        clip = clip.subclip(0, min(60, clip.num_frames))
        gt = retarget_clip(clip, cfg=RetargetConfig(iters=200))
        print(f"{fmt} {hits[0].name}: mean fit error {gt.fit_error_mm_mean:.1f} mm (60 frames, 200 iterations)")
        # every joint of the table was fitted, and the fit is close
        ok = (gt.skeleton == table and len(gt.fit_error_mm_per_joint) == len(CORRESPONDENCE[table])
              and 0.8 < gt.scale < 1.25 and gt.fit_error_mm_mean <= max_mm)
        if not ok:
            bad.append((fmt, gt.skeleton, gt.scale, gt.fit_error_mm_mean, gt.fit_error_mm_per_joint))
    if not seen:
        pytest.skip(f"needs real mocap under {DATA}/mocap ({', '.join(c[1] for c in CASES)}; docs/data.md, "
                    "set HTD_REFINE_DATA)")
    assert not bad, bad


def test_asf_bone_names_pick_the_asf_table():
    # A clip tagged "cmu" (as older code tagged ASF clips) but carrying ASF bone names is fitted
    # with the ASF table, not refused for lacking the BVH names.
    import numpy as np

    from htd_refine.mocap import MocapClip

    names = sorted({n for n, _ in CORRESPONDENCE["cmu_asf"].values()})
    rng = np.random.default_rng(0)
    clip = MocapClip("x", names, np.full(len(names), -1), rng.normal(size=(5, len(names), 3)), 30.0, "mem", "cmu")
    gt = retarget_clip(clip, cfg=RetargetConfig(iters=1, root_iters=1))
    assert gt.skeleton == "cmu_asf"
