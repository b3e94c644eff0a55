"""Several synthetic people written as a TRAM folder (multi-person tests)."""
import numpy as np


def _write_tram(folder, seqs):
    """A TRAM-format folder (camera.npy + hps/hps_track_<k>.npy) holding ``seqs`` on one camera."""
    from scipy.spatial.transform import Rotation

    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.io.validate import rest_pelvis

    (folder / "hps").mkdir(parents=True)
    A = seqs[0]
    R = A.R_w2c.astype(np.float64)
    Rc2w = np.transpose(R, (0, 2, 1))
    tc2w = -np.einsum("tij,tj->ti", Rc2w, A.t_w2c.astype(np.float64))
    K = A.K[0].astype(np.float64)
    np.save(folder / "camera.npy", {"world_cam_R": Rc2w, "world_cam_T": tc2w, "img_focal": K[0, 0],
                                    "img_center": K[:2, 2]}, allow_pickle=True)
    J0 = rest_pelvis(SkeletonBody(family="smpl"), None)
    for k, s in enumerate(seqs):
        fr = s.meta["frames"]
        Rw = Rotation.from_rotvec(s.global_orient.astype(np.float64)).as_matrix()
        nb = s.body_pose.shape[1] // 3
        rot = np.tile(np.eye(3), (s.num_frames, 24, 1, 1))
        rot[:, 0] = R[fr] @ Rw
        rot[:, 1:1 + nb] = Rotation.from_rotvec(s.body_pose.astype(np.float64).reshape(-1, 3)).as_matrix().reshape(-1, nb, 3, 3)
        tr_c = np.einsum("tij,tj->ti", R[fr], s.transl.astype(np.float64) + J0) + A.t_w2c.astype(np.float64)[fr] - J0
        np.save(folder / "hps" / f"hps_track_{k}.npy", {"pred_rotmat": rot, "pred_shape": np.zeros((s.num_frames, 10)),
                                                       "pred_trans": tr_c[:, None], "frame": fr}, allow_pickle=True)
