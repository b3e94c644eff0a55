"""Retargeting: a clip produced by the body itself is recovered; correspondence tables are sane."""

import numpy as np
import pytest

from htd_refine.bench.retarget import (
    CORRESPONDENCE,
    RetargetConfig,
    gt_from_params,
    retarget_clip,
    synthetic_walk_params,
)
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import SMPL_JOINT_NAMES
from htd_refine.data import data_dir
from htd_refine.mocap.clip import MocapClip

DATA = data_dir()


def _self_clip(T=60, scale=0.9, seed=0):
    body = SkeletonBody(family="smplx")
    rng = np.random.default_rng(seed)
    go, pose, tr = synthetic_walk_params(T, 30.0, rng)
    gt = gt_from_params(body, go, pose, tr, 30.0)
    names = [f"jnt{k}" for k in range(24)]
    clip = MocapClip(name="self", joint_names=names, parents=np.array(body.parents), positions=gt.joints * scale,
                     fps=30.0, source="synthetic", skeleton="bvh-generic")
    corr = {k: (f"jnt{k}", 1.0) for k in range(22)}
    return body, gt, clip, corr


def test_retarget_recovers_self_generated_clip():
    body, gt, clip, corr = _self_clip()
    fit = retarget_clip(clip, body, RetargetConfig(), correspondence=corr)
    assert fit.scale == pytest.approx(1 / 0.9, rel=0.01)
    # GT is shifted to the ground; compare up to that single constant offset.
    off = (fit.joints - gt.joints).reshape(-1, 3).mean(0)
    err = np.linalg.norm(fit.joints[:, :22] - gt.joints[:, :22] - off, axis=-1)
    assert err.mean() < 0.005 and err.max() < 0.01, (err.mean(), err.max())
    assert fit.fit_error_mm_mean < 5.0
    assert fit.feet[..., 1].min() == pytest.approx(0.0, abs=1e-5)
    assert fit.body_pose.shape == (60, 63) and fit.family == "smplx"


def test_missing_joint_is_a_clear_error():
    body, gt, clip, corr = _self_clip(T=10)
    corr = dict(corr)
    corr[0] = ("nope", 1.0)
    with pytest.raises(ValueError, match="nope"):
        retarget_clip(clip, body, correspondence=corr)


def test_tables_use_valid_smpl_indices():
    for tag, table in CORRESPONDENCE.items():
        assert all(0 <= j < 22 for j in table), tag
        assert {1, 2, 4, 5, 7, 8, 16, 17, 18, 19, 20, 21} <= set(table), tag  # legs and arms
        assert len({n for n, _ in table.values()}) == len(table), tag


def _first(pattern):
    hits = sorted(DATA.glob(pattern))
    if not hits:
        pytest.skip(f"needs real mocap {DATA}/{pattern} (docs/data.md; set HTD_REFINE_DATA)")
    return hits[0]


def test_real_bvh_headers_have_the_table_joints_and_a_bandai_clip_fits():
    for pattern, tag in (("mocap/bandai_namco_1/data/*.bvh", "bandai"), ("mocap/cmu_131_bvh/*.bvh", "cmu")):
        path = _first(pattern)
        names = set()
        for line in path.read_text(errors="replace").splitlines():
            tok = line.split()
            if tok and tok[0] in ("ROOT", "JOINT"):
                names.add(tok[1])
            if tok and tok[0] == "MOTION":
                break
        need = {n for n, _ in CORRESPONDENCE[tag].values()}
        assert need <= names, (tag, need - names)
    path = _first("mocap/bandai_namco_1/data/dataset-1_bow_normal_001.bvh")
    from htd_refine.mocap.bvh import load_bvh

    clip = load_bvh(path)
    clip = clip.subclip(0, min(60, clip.num_frames))
    fit = retarget_clip(clip, cfg=RetargetConfig(iters=200))
    assert 0.8 < fit.scale < 1.25
    assert fit.fit_error_mm_mean < 60.0
    assert set(fit.fit_error_mm_per_joint) <= set(SMPL_JOINT_NAMES)
