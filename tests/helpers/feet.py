"""A walk on a known ground (feet metrics and eval tests)."""
import numpy as np


def walk(T=240, ground=0.0, tilt=None, seed=0):
    """Four foot points of an alternating walk on a plane: each foot planted half the time, lifted 8 cm."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)
    feet = np.zeros((T, 4, 3))
    for side, (a, b) in enumerate(((0, 1), (2, 3))):
        phase = ((t // 30) + side) % 2  # 1 s steps: planted when phase == 0
        x = np.zeros(T)
        for i in range(1, T):  # move forward only while swinging
            x[i] = x[i - 1] + (1.2 * np.sin(np.pi * (i % 30) / 30) ** 2 / 30 if phase[i] == 1 else 0.0)
        lift = np.where(phase == 1, 0.1 * np.sin(np.pi * (t % 30) / 30), 0.0)
        z = 0.1 if side == 0 else -0.1
        feet[:, a] = np.stack((x + 0.12, ground + lift, np.full(T, z)), 1)  # toe
        feet[:, b] = np.stack((x - 0.12, ground + lift, np.full(T, z)), 1)  # heel
    feet += rng.normal(0, 0.0005, feet.shape)
    if tilt is not None:  # rotate the world about z by `tilt` degrees
        c, s = np.cos(np.radians(tilt)), np.sin(np.radians(tilt))
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        feet = feet @ R.T
    return feet


def sliding_planted_foot(T=70, a=20, b=50, speed=0.2, truth_keypoints=True):
    """(body, init, cues): a person standing still, static camera; in the init the left leg abducts on frames
    a..b so that its foot slides at about ``speed`` m/s (then stays out); the keypoints and acceleration cues are
    the init's (``truth_keypoints``: the keypoints are the truth's), the velocity cue says the left ankle is still
    (it is planted in the truth)."""
    from tests.helpers.postproc import sliding_foot_case

    body, gt, _ = sliding_foot_case(T)
    pose = gt.body_pose.reshape(T, 23, 3).copy()
    pose[:, 0, 2] = 0.0
    gt = gt.replace(body_pose=pose.reshape(T, 69).astype(np.float32))
    pose = pose.copy()
    rate = speed / 30.0 / 0.85  # rad/frame: the ankle is ≈ 0.85 m below the hip
    pose[:, 0, 2] = rate * np.clip(np.arange(T) - a, 0, b - a)
    seq = gt.replace(body_pose=pose.reshape(T, 69).astype(np.float32))
    from tests.helpers.walks import exact_cues

    c = exact_cues(body, seq)
    truth = exact_cues(body, gt)
    vel = c.vel.copy()
    vel[a:b + 1, 15] = 0.0  # the cue: the left ankle is still while the init slides it
    return body, seq, c.replace(vel=vel, kp2d=truth.kp2d if truth_keypoints else c.kp2d)
