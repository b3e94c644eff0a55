"""A sliding foot whose cue says it is planted (post-processing tests)."""
import numpy as np
import torch

from htd_refine.body.skeleton import SkeletonBody
from tests.helpers.walks import exact_cues, make_walk

A, B = 20, 80  # stationary-cue interval


def sliding_foot_case(T=100):
    body = SkeletonBody("smpl")
    seq = make_walk(T)
    # standing still, static camera, the left leg slowly abducts: its ankle slides ~1.2 mm/frame
    pose = np.zeros((T, 23, 3), np.float32)
    pose[:, 15, 2], pose[:, 16, 2] = -1.2, 1.2
    pose[:, 0, 2] = np.linspace(0.0, 0.15, T)
    seq = seq.replace(body_pose=pose.reshape(T, 69), global_orient=np.zeros((T, 3), np.float32),
                      transl=np.zeros((T, 3), np.float32), R_w2c=np.repeat(seq.R_w2c[:1], T, 0),
                      t_w2c=np.repeat(seq.t_w2c[:1], T, 0))
    cues = exact_cues(body, seq)
    vel = cues.vel.copy()
    vel[:, 15] = 0.3 / np.sqrt(3)  # the cue says: left ankle moves, except...
    vel[A:B, 15] = 0.0  # ... here, where it is planted
    return body, seq, cues.replace(vel=vel)


def posed(body, seq):
    d = seq.torch()
    with torch.no_grad():
        o = body(d["global_orient"], d["body_pose"], d["transl"])
    return o.joints.numpy(), o.coco17.numpy()
