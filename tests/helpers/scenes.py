"""A synthetic person seen by a known camera (render and viewer tests)."""
import numpy as np

from htd_refine.sequence import MotionSequence

W, H, FPS, T = 320, 240, 25.0, 6  # image size (px), frame rate, frames


def _seq(T=T, dx=0.0, walk=0.0, kp=False):
    """A person standing 3 m in front of a static camera (world y up; camera looks along world -z)."""
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t = np.zeros((T, 3))
    K = np.array([[260.0, 0, W / 2], [0, 260.0, H / 2], [0, 0, 1]])
    transl = np.zeros((T, 3))
    transl[:, 0] = dx + walk * np.arange(T) / FPS
    transl[:, 1] = 0.1
    transl[:, 2] = -3.0
    go = np.zeros((T, 3))
    go[:, 1] = np.pi  # face the camera
    pose = np.zeros((T, 69))
    pose[:, 3 * 15 + 2] = 0.4  # raise the left shoulder a little so the arms stand off the body
    kw = {}
    if kp:
        kw = dict(kp2d=np.tile(np.array([[W / 2, H / 2]]), (T, 17, 1)), kp2d_conf=np.ones((T, 17)))
    return MotionSequence(global_orient=go, body_pose=pose, transl=transl, R_w2c=R, t_w2c=t, K=np.tile(K, (T, 1, 1)),
                          fps=FPS, family="smpl", image_size=(W, H), **kw)
