"""A slow walk of a subject whose lower foot stands on the floor in every frame, filmed by a given (metric) camera,
with keypoints from the true body: shared by the shape tests (tests/optim/test_shape_floor.py, test_shape_height.py,
tests/commands/test_refine_height.py)."""
import numpy as np

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.conventions import project, world_to_camera
from htd_refine.sequence import MotionSequence

C = np.array([0.0, 1.5, 6.0])  # camera centre (m, world, floor at y = 0), looking along -z, 1.5 m above the floor
UP = np.array([0.0, 1.0, 0.0])


def camera_path(T: int, floor_y: float = 0.0, speed_m_s: float = 0.0, fps: float = 30.0) -> np.ndarray:
    """(T,3) camera centres (m, world): :data:`C` raised by ``floor_y``, trucking sideways (+x) at ``speed_m_s``."""
    return C + floor_y * UP + np.outer(np.arange(T) / fps * speed_m_s, [1.0, 0.0, 0.0])


def floor_walk(T: int = 120, stature_beta: float = 1.7, seed: int = 3, floor_y: float = 0.0,
               camera_speed: float = 0.0):
    """(sequence with keypoints and betas None, body, true betas): the subject's shape has stature coefficient
    ``stature_beta``; the floor, the subject and the camera are all raised by ``floor_y`` (m); the camera trucks
    sideways at ``camera_speed`` m/s (:func:`camera_path`; 0: static)."""
    from htd_refine.bench.retarget import synthetic_walk_params

    rng = np.random.default_rng(seed)
    body = SkeletonBody("smplx")
    go, bp, tr = synthetic_walk_params(T, 30.0, rng, speed_m_s=0.5, turn_deg_s=0.0)[:3]
    b = np.zeros(body.num_betas, np.float32)
    b[0] = stature_beta
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t = -np.einsum("tij,tj->ti", R, camera_path(T, floor_y, camera_speed))
    K = np.array([[1200.0, 0, 540], [0, 1200, 960], [0, 0, 1]])
    seq = MotionSequence(global_orient=go.astype(np.float32), body_pose=bp.astype(np.float32),
                         transl=tr.astype(np.float32), R_w2c=R.astype(np.float32), t_w2c=t.astype(np.float32),
                         K=K.astype(np.float32), fps=30.0, family="smplx", betas=b)
    out = pose_sequence(body, seq)
    lift = floor_y - out.feet[..., 1].min(dim=1).values.double().numpy()
    seq = seq.replace(transl=(tr + lift[:, None] * UP).astype(np.float32))
    cw = pose_sequence(body, seq).coco17.double().numpy()
    uv = project(world_to_camera(cw, R, t), K)
    kp = (uv + rng.normal(0, 1.5, uv.shape)).astype(np.float32)
    return seq.replace(kp2d=kp, kp2d_conf=np.full((T, 17), 0.9, np.float32), betas=None), body, b


def standing(T: int = 120, stature_beta: float = 1.7, seed: int = 3, camera_speed: float = 0.0, step_m: float = 0.4):
    """:func:`floor_walk`'s subject standing with both feet planted on y = 0, except for a shift of ``step_m`` along
    x over the middle sixth of the frames (so each foot has two stances), filmed by the camera of :func:`camera_path`
    (trucking at ``camera_speed`` m/s). Same return as :func:`floor_walk`."""
    from htd_refine.bench.retarget import synthetic_walk_params

    rng = np.random.default_rng(seed)
    body = SkeletonBody("smplx")
    go, bp, tr = synthetic_walk_params(T, 30.0, rng, speed_m_s=0.5, turn_deg_s=0.0)[:3]
    go, bp = np.repeat(go[:1], T, 0), np.repeat(bp[:1], T, 0)
    u = np.clip((np.arange(T) - 5 * T / 12) / (T / 6), 0.0, 1.0)
    tr = tr[:1] + np.outer(step_m * (3 * u**2 - 2 * u**3), [1.0, 0.0, 0.0])  # a smooth step
    b = np.zeros(body.num_betas, np.float32)
    b[0] = stature_beta
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    t = -np.einsum("tij,tj->ti", R, camera_path(T, 0.0, camera_speed))
    K = np.array([[1200.0, 0, 540], [0, 1200, 960], [0, 0, 1]])
    seq = MotionSequence(global_orient=go.astype(np.float32), body_pose=bp.astype(np.float32),
                         transl=tr.astype(np.float32), R_w2c=R.astype(np.float32), t_w2c=t.astype(np.float32),
                         K=K.astype(np.float32), fps=30.0, family="smplx", betas=b)
    out = pose_sequence(body, seq)
    seq = seq.replace(transl=(tr - float(out.feet[..., 1].min()) * UP).astype(np.float32))
    cw = pose_sequence(body, seq).coco17.double().numpy()
    uv = project(world_to_camera(cw, R, t), K)
    kp = (uv + rng.normal(0, 1.5, uv.shape)).astype(np.float32)
    return seq.replace(kp2d=kp, kp2d_conf=np.full((T, 17), 0.9, np.float32), betas=None), body, b


def too_far(seq, body, factor: float, floor_y: float = 0.0, camera_speed: float = 0.0):
    """The init ``factor`` times too far along the camera rays (its 2D projection kept), camera unchanged
    (:func:`floor_walk`'s ``floor_y`` and ``camera_speed``)."""
    c = C + floor_y * UP if camera_speed == 0.0 else camera_path(seq.num_frames, floor_y, camera_speed)
    pel = pose_sequence(body, seq).joints[:, 0].double().numpy()
    return seq.replace(transl=(seq.transl + (c + factor * (pel - c)) - pel).astype(np.float32))
