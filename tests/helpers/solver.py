"""A small LM problem on the synthetic walk (the solver and camera-refine tests)."""
import numpy as np
import torch

from htd_refine.body.skeleton import SkeletonBody
from htd_refine.optim.energy import CueTensors, EnergyWeights
from htd_refine.optim.solver_lm import Problem
from tests.helpers.walks import exact_cues, make_walk


def _problem(T=24, conf=True, seed=0, **weights):
    body = SkeletonBody("smpl").double()
    clean = make_walk(T)
    noisy = make_walk(T, seed=seed, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(SkeletonBody("smpl"), clean)
    if conf:
        rng = np.random.default_rng(seed)
        cues = cues.replace(kp2d_conf=rng.uniform(0.2, 1, (T, 17)), vel_conf=rng.uniform(0.2, 1, (T, 17)),
                            acc_conf=rng.uniform(0.2, 1, (T, 17)))
    d = noisy.torch(dtype=torch.float64)
    x0 = torch.cat((d["body_pose"], d["global_orient"], d["transl"]), 1)
    return Problem(body, 69, None, x0, d["R_w2c"], d["t_w2c"], d["K"], noisy.fps,
                   CueTensors.from_cues(cues, dtype=torch.float64), EnergyWeights(**weights))
