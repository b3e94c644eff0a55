"""Small generic-npz walks and refine's defaults for the batch tests."""
import numpy as np

ITERS = "5"  # few iterations: these tests check the plumbing, not the optimizer


# The paper's Adam with few steps: a fixed, cheap amount of work per item, and "iters" in the
# report is then the count passed through (refine's options reach every worker).
FAST = ["--solver", "adam", "--iters", ITERS, "--cues", "none", "--quiet"]


def _walk_npz(path, T=24, seed=0):
    """A small generic-npz input (synthetic walk, static camera, with 2D keypoints)."""
    import torch

    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.body import SkeletonBody
    from htd_refine.conventions import project, world_to_camera

    rng = np.random.default_rng(seed)
    gt = gt_from_params(SkeletonBody("smplx"), *synthetic_walk_params(T, 30.0, rng), fps=30.0)
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t = -np.einsum("tij,j->ti", R, np.array([0.0, 1.2, 6.0]))
    K = np.array([[1500.0, 0, 960], [0, 1500, 540], [0, 0, 1]])
    cam = world_to_camera(torch.as_tensor(gt.coco17), torch.as_tensor(R), torch.as_tensor(t))
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        global_orient=gt.global_orient + rng.normal(0, 0.02, (T, 3)),
        body_pose=gt.body_pose,
        transl=gt.transl + rng.normal(0, 0.01, (T, 3)),
        R_w2c=R,
        t_w2c=t,
        K=K,
        fps=30.0,
        family="smplx",
        image_size=np.array([1920, 1080]),
        kp2d=project(cam, torch.as_tensor(K)).numpy(),
        kp2d_conf=np.ones((T, 17)),
    )


def _defaults() -> dict:
    """refine's defaults, as the batch command would pass them."""
    import argparse

    from htd_refine.commands import batch as batch_cmd

    p = argparse.ArgumentParser()
    batch_cmd.add_arguments(p)
    a = p.parse_args(["x", "-o", "y"])
    d = {k: getattr(a, k) for k in a._refine_dests}
    d.update(quiet=True)
    return d
