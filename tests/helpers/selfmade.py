"""Small inputs the tests make themselves, standing in for ../shared's real files on a fresh clone."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


def gvhmr_folder(folder: Path, n: int = 40, seed: int = 0) -> Path:
    """A GVHMR output folder (hmr4d_results.pt, preprocess_vitpose.pt, preprocess_bbx.pt) of a small
    synthetic walk, 720x1280 portrait like the GVHMR demos, seen by a slowly turning, moving camera;
    written by htd-refine's own GVHMR writer (world and in-camera parameters consistent). Returns the .pt path."""
    from htd_refine.body import SkeletonBody, pose_sequence
    from htd_refine.conventions import project, world_to_camera
    from htd_refine.io.writers import write_gvhmr
    from htd_refine.sequence import MotionSequence

    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    go = np.stack([np.pi + 0.05 * np.sin(t), 0.3 * t, 0.02 * np.cos(t)], -1)
    bp = 0.1 * rng.standard_normal((n, 63))
    tr = np.stack([0.3 * t, 0.35 + 0.01 * t, 0.0 * t], -1)
    yaw = 0.1 * t
    R = np.stack([np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]) for a in yaw])
    R = np.einsum("ij,tjk->tik", np.diag([1.0, -1.0, -1.0]), R)  # OpenCV: y down, looking along -z of the world
    C = np.stack([0.2 * t, 1.2 + 0 * t, 4.0 + 0.1 * t], -1)
    tw = -np.einsum("tij,tj->ti", R, C)
    K = np.array([[1000.0, 0, 360], [0, 1000.0, 640], [0, 0, 1]])
    seq = MotionSequence(
        global_orient=go.astype(np.float32),
        body_pose=bp.astype(np.float32),
        transl=tr.astype(np.float32),
        R_w2c=R.astype(np.float32),
        t_w2c=tw.astype(np.float32),
        K=np.tile(K, (n, 1, 1)).astype(np.float32),
        fps=30.0,
        family="smplx",
        betas=np.zeros(10, np.float32),
        meta={"source": "self-made"},
    )
    folder.mkdir(parents=True, exist_ok=True)
    path = write_gvhmr(folder / "hmr4d_results.pt", seq)
    body = SkeletonBody("smplx", dtype=torch.float64)
    cw = pose_sequence(body, seq).coco17.double()
    uv = project(world_to_camera(cw, torch.as_tensor(R), torch.as_tensor(tw)), torch.as_tensor(K)).numpy()
    kp = np.concatenate([uv + rng.normal(0, 2.0, uv.shape), np.full((n, 17, 1), 0.9)], -1).astype(np.float32)
    torch.save(torch.from_numpy(kp), folder / "preprocess_vitpose.pt")
    lo, hi = uv.min(1), uv.max(1)
    c, side = 0.5 * (lo + hi), 1.2 * (hi - lo).max(-1)
    torch.save({"bbx_xyxy": torch.from_numpy(np.concatenate([lo, hi], -1).astype(np.float32)),
                "bbx_xys": torch.from_numpy(np.concatenate([c, side[:, None]], -1).astype(np.float32))},
               folder / "preprocess_bbx.pt")
    return Path(path)
