"""Two synthetic walkers on one camera, and several people written as a TRAM folder (tests/optim/test_multi.py,
tests/test_cli_paths_matrix.py, benchmarks/multi_person.py)."""
import numpy as np

from htd_refine.bench.cues_sim import simulate_cues
from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.scenes import Scene, make_scene
from htd_refine.bench.simulate import simulate, tram_like
from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.metrics import jitter, wa_mpjpe

BODY = SkeletonBody(family="smpl")
T, START_B, FPS = 90, 20, 30.0
KIND = "static"


def _crop_gt(gt, a):
    from dataclasses import fields, replace

    ch = {}
    for f in fields(gt):
        v = getattr(gt, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == gt.num_frames and f.name != "betas":
            ch[f.name] = v[a:]
    return replace(gt, **ch)


def two_walkers(kind=KIND):
    """Two walkers filmed by one camera (``kind``: static by default); B enters at frame 20. Both inits share one
    estimated camera. Returns (gtA, gtB), (initA, initB), (cuesA, cuesB), the scene."""
    from htd_refine.body.betas import rest_pelvis
    from htd_refine.io.camera_file import CameraTrajectory, rebase_on_camera

    gtA = gt_from_params(BODY, *synthetic_walk_params(T, FPS, np.random.default_rng(11)), FPS)
    go, bp, tr = synthetic_walk_params(T, FPS, np.random.default_rng(12), speed_m_s=0.9)
    gtB = _crop_gt(gt_from_params(BODY, go, bp, tr + np.array([1.5, 0.0, 0.5]), FPS), START_B)
    pts = np.concatenate((gtA.coco17, np.concatenate((gtB.coco17[:1].repeat(START_B, 0), gtB.coco17))), 1)
    sc = make_scene(kind, gtA.joints[:, 0], pts, FPS, np.random.default_rng(3))
    scB = Scene(sc.R_w2c[START_B:], sc.t_w2c[START_B:], sc.K[START_B:], sc.image_size, sc.kind)
    sA = simulate(gtA, sc, tram_like(), np.random.default_rng(21), body=BODY)
    sB = simulate(gtB, scB, tram_like(), np.random.default_rng(22), body=BODY)
    sA.meta.update(frames=np.arange(T), track=0)
    sB.meta.update(frames=np.arange(START_B, T), track=1)
    # one camera for the video (as TRAM writes it): B re-expressed on A's estimated camera
    cam = CameraTrajectory(sA.R_w2c.astype(np.float64), sA.t_w2c.astype(np.float64), None, "A's", "A's camera", "test")
    sB = rebase_on_camera(sB, cam, rest_pelvis(BODY, sB.betas))
    cA, _ = simulate_cues(gtA, sc, np.random.default_rng(31))
    cB, _ = simulate_cues(gtB, scB, np.random.default_rng(32))
    return (gtA, gtB), (sA, sB), (cA, cB), sc


def _metrics(gt, seq):
    j = pose_sequence(BODY, seq).joints.double().numpy()
    return wa_mpjpe(j, gt.joints), jitter(j, fps=FPS)  # mm, m/s³


def _write_tram(folder, seqs):
    """A TRAM-format folder (camera.npy + hps/hps_track_<k>.npy) holding ``seqs`` on one camera."""
    from scipy.spatial.transform import Rotation

    from htd_refine.body.betas import rest_pelvis

    (folder / "hps").mkdir(parents=True)
    A = seqs[0]
    R = A.R_w2c.astype(np.float64)
    Rc2w = np.transpose(R, (0, 2, 1))
    tc2w = -np.einsum("tij,tj->ti", Rc2w, A.t_w2c.astype(np.float64))
    K = A.K[0].astype(np.float64)
    np.save(folder / "camera.npy", {"world_cam_R": Rc2w, "world_cam_T": tc2w, "img_focal": K[0, 0],
                                    "img_center": K[:2, 2]}, allow_pickle=True)
    J0 = rest_pelvis(BODY, None)
    for k, s in enumerate(seqs):
        fr = s.meta["frames"]
        Rw = Rotation.from_rotvec(s.global_orient.astype(np.float64)).as_matrix()
        nb = s.body_pose.shape[1] // 3
        rot = np.tile(np.eye(3), (s.num_frames, 24, 1, 1))
        rot[:, 0] = R[fr] @ Rw
        rot[:, 1 : 1 + nb] = (
            Rotation.from_rotvec(s.body_pose.astype(np.float64).reshape(-1, 3)).as_matrix().reshape(-1, nb, 3, 3)
        )
        tr_c = np.einsum("tij,tj->ti", R[fr], s.transl.astype(np.float64) + J0) + A.t_w2c.astype(np.float64)[fr] - J0
        np.save(folder / "hps" / f"hps_track_{k}.npy", {"pred_rotmat": rot, "pred_shape": np.zeros((s.num_frames, 10)),
                                                       "pred_trans": tr_c[:, None], "frame": fr}, allow_pickle=True)
