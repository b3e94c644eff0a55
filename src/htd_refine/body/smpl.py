"""SMPL, SMPL-H and SMPL-X bodies from user-supplied model files (the split follows smplx's).

* :mod:`htd_refine.body.model_file` reads and validates the model file (licence-gated, never
  shipped; ``.pkl`` through the restricted unpickler, so no code in it ever runs);
* :mod:`htd_refine.body.lbs` is the linear blend skinning;
* this module is the model class, :class:`SMPLBody`, and the keypoint tables it uses.

:meth:`SMPLBody.forward` evaluates only what the optimizer needs: the joints (from the
shaped rest joints, as real SMPL does) and the keypoints, from a sparse set of vertices
(the support of the COCO-17 regressor plus the four foot vertices) with their shape and
pose blend shapes. Since keypoints are linear in skinned vertices, the vertices are summed
per (keypoint, joint) pair at load time, so that the per-frame cost grows with the joints
each keypoint touches (tens of pairs on a real body), not with the regressor's support.
:meth:`SMPLBody.vertices` is the dense path for export and visualization.

Hand, jaw and eye joints of SMPL-H / SMPL-X are held at identity rotation. Then their
skinning transform equals their parent's exactly (``x_p + R_p (J_j − J_p) − R_p J_j =
x_p − R_p J_p``) and their pose-blend-shape features ``R − I`` are zero, so their skinning
weights are folded onto the nearest body ancestor and their posedirs dropped: forward
kinematics runs over the 22 body joints only, with no approximation.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
import torch

from ..conventions import SMPL_FOOT_VERTEX_IDS, SMPL_PARENTS, check_family
from ..core import rotations as roma  # roma's two conversions without torch._dynamo
from ..core.errors import InputError
from .base import BodyModel, BodyOutput, broadcast_betas, split_pose
from .lbs import fk_levels, skin_vertices, skinning_transforms
from .model_file import (
    FAMILY_NUM_JOINTS,
    FAMILY_OUTPUT_JOINTS,
    check_model_arrays,
    fold_weights,
    ids_matrix,
    load_matrix,
    load_model_arrays,
)

__all__ = [
    "SMPLBody",
    "SMPL_FACE_VERTEX_IDS",
    "SMPLX_FACE_VERTEX_IDS",
    "SMPLX_FOOT_VERTEX_IDS",
    "COCO17_FROM_JOINTS",
]

#: SMPL / SMPL-H vertex ids of the COCO face keypoints (nose, left eye, right eye, left
#: ear, right ear), the values that SMPL-fitting code commonly uses for OpenPose/COCO face
#: points. Left is the subject's left (+x in the rest pose); SMPL numbers its left half
#: first, consistent with the left foot vertices 3216/3387 of
#: :data:`~htd_refine.conventions.SMPL_FOOT_VERTEX_IDS`. Not verifiable here without the
#: licence-gated model: a user COCO regressor is preferred when available.
SMPL_FACE_VERTEX_IDS: tuple[int, ...] = (332, 2800, 6260, 583, 4071)
#: SMPL-X counterparts of :data:`SMPL_FACE_VERTEX_IDS` (same order), the commonly used ids.
SMPLX_FACE_VERTEX_IDS: tuple[int, ...] = (9120, 9448, 9929, 6, 616)
#: SMPL-X vertices named big toe / heel in common SMPL-X keypoint tables (left toe, left
#: heel, right toe, right heel). Used only without ``smplx2smpl``; they are the same
#: anatomical landmarks as SMPL's but not the exact surface points that GVHMR/WHAM's
#: evaluation reads after mapping SMPL-X to SMPL.
SMPLX_FOOT_VERTEX_IDS: tuple[int, ...] = (5770, 8846, 8463, 8635)
#: COCO-17 keypoints 5..16 taken from body joints when no COCO regressor is given
#: (shoulders, elbows, wrists, hips, knees, ankles), COCO index → SMPL joint index.
COCO17_FROM_JOINTS: dict[int, int] = {
    5: 16, 6: 17, 7: 18, 8: 19, 9: 20, 10: 21, 11: 1, 12: 2, 13: 4, 14: 5, 15: 7, 16: 8,
}


def _keypoint_pairs(C: np.ndarray, Ws: np.ndarray, template: np.ndarray, sd: np.ndarray, pd: np.ndarray) -> dict:
    """The (keypoint k, joint j) pairs of keypoint maps ``C`` (K,N) on support vertices skinned by ``Ws`` (N,n).

    A skinned vertex is Σ_j w_vj (R_j p_v + t_j). Summing over the vertices first gives, per
    pair, kp_k = Σ_j R_j q_kj + m_kj t_j with q_kj = Σ_v c_kv w_vj p_v (p_v: shaped and
    pose-blended rest vertex, linear in β and in the pose features) and m_kj = Σ_v c_kv w_vj.
    The cost is bounded by 17+4 times the joints a keypoint touches, however many vertices a
    COCO regressor spreads over. ``template`` (N,3), ``sd`` (N,3,S), ``pd`` (N,3,P) of the support.
    """
    m_kj = C @ Ws  # (K,n)
    pk, pj = np.nonzero((np.abs(C) @ np.abs(Ws)) > 0)  # |·|: regressors may hold negative weights
    order = np.lexsort((pk, pj))  # group the pairs by joint: one small matmul per joint
    pk, pj = pk[order], pj[order]
    G = C[pk] * Ws[:, pj].T  # (pairs,N): weight of each support vertex in each pair
    P = pd.shape[2]
    return dict(pk=pk, pj=pj, m=m_kj[pk, pj], q0=G @ template, qs=np.einsum("iv,vcs->sic", G, sd),
                qp=(G @ pd.reshape(len(template), 3 * P)).reshape(-1, 3, P))


# ---------------------------------------------------------------------------------------
# The body
# ---------------------------------------------------------------------------------------
class SMPLBody(BodyModel):
    """An SMPL / SMPL-H / SMPL-X body read from the user's model file.

    Args:
        model_path: ``.npz`` or ``.pkl`` model file (e.g. ``SMPL_NEUTRAL.pkl``,
            ``SMPLX_NEUTRAL.npz``, ``smplh/neutral/model.npz``).
        family: ``"smpl"`` (24 joints), ``"smplh"`` (52) or ``"smplx"`` (55); outputs have
            24 joints for SMPL and the 22 body joints for SMPL-H / SMPL-X.
        coco_regressor: COCO-17 regressor (17, V) or, for SMPL-X with ``smplx2smpl``,
            (17, 6890) on SMPL vertices: an array or a ``.npy``/``.npz``/``.pt`` file (GVHMR's
            ``smpl_coco17_J_regressor.pt``, WHAM's ``J_regressor_coco.npy``). Without it, the
            face keypoints are single vertices (:data:`SMPL_FACE_VERTEX_IDS`,
            :data:`SMPLX_FACE_VERTEX_IDS`) and the body keypoints joints
            (:data:`COCO17_FROM_JOINTS`).
        smplx2smpl: SMPL-X only: (6890, 10475) matrix mapping SMPL-X vertices to SMPL
            vertices (GVHMR's ``smplx2smpl_sparse.pt``). When given, feet and face keypoints
            are read on the mapped SMPL surface, as GVHMR's evaluation does.
        num_betas: shape coefficients used (at most the file's shape components).
        foot_vertex_ids, face_vertex_ids: override the vertex id tables (4 and 5 ids; on the
            SMPL topology when ``smplx2smpl`` is given), e.g. for non-standard meshes.
        dtype, device: of the buffers.
    """

    def __init__(
        self,
        model_path,
        family: str = "smpl",
        coco_regressor=None,
        smplx2smpl=None,
        num_betas: int = 10,
        dtype=torch.float32,
        device=None,
        foot_vertex_ids: Optional[Sequence[int]] = None,
        face_vertex_ids: Optional[Sequence[int]] = None,
    ):
        super().__init__()
        family = check_family(family)
        if family not in FAMILY_NUM_JOINTS:
            raise ValueError(f"SMPLBody family must be smpl, smplh or smplx, got {family!r}")
        self.family = family
        where = str(model_path)
        m = check_model_arrays(load_model_arrays(model_path), family, where)
        V = m["v_template"].shape[0]
        n = FAMILY_OUTPUT_JOINTS[family]
        self.num_joints = n
        self.parents = SMPL_PARENTS[:n]
        self._levels = fk_levels(self.parents)
        self.num_vertices = V
        self.num_betas = int(min(num_betas, m["num_shape"]))
        self.model_path = where

        # -- keypoints as linear maps of vertices (17|4, V) and of output joints (17, n)
        coco_v, coco_j, feet_v = self._keypoint_maps(
            family, V, n, coco_regressor, smplx2smpl, foot_vertex_ids, face_vertex_ids, where
        )
        support = np.flatnonzero((np.abs(coco_v).sum(0) + np.abs(feet_v).sum(0)) > 0)
        self.num_sparse_vertices = len(support)

        # -- shape: joints and selected vertices are linear in beta
        S = self.num_betas
        sd = m["shapedirs"][:, :, :S]  # (V,3,S)
        jreg = m["J_regressor"][:n]  # only the posed joints are needed (see module doc)
        J_template = jreg @ m["v_template"]  # (n,3)
        J_dirs = np.einsum("jv,vcs->sjc", jreg, sd)  # (S,n,3)
        W = fold_weights(m["weights"], m["parents"], n)  # (V,n)
        P = (n - 1) * 9
        pd = m["posedirs"][:, :P].reshape(V, 3, P)

        kw = dict(dtype=dtype, device=device)
        t = lambda a: torch.as_tensor(np.ascontiguousarray(a), **kw)  # noqa: E731
        self.register_buffer("J_template", t(J_template))
        self.register_buffer("J_shapedirs", t(J_dirs.reshape(S, n * 3)))
        self.register_buffer("sparse_ids", torch.as_tensor(support, dtype=torch.long, device=device))

        # Keypoints (COCO-17 then feet, K = 21) are linear in the skinned vertices: summed per
        # (keypoint, joint) pair at load time (:func:`_keypoint_pairs`).
        C = np.concatenate((coco_v, feet_v))[:, support]  # (K,N)
        pr = _keypoint_pairs(C, W[support], m["v_template"][support], sd[support], pd[support])
        pk, pj = pr["pk"], pr["pj"]
        self.num_keypoint_pairs = len(pk)
        joints_used, counts = np.unique(pj, return_counts=True)
        self._pair_groups = [(int(j), int(c)) for j, c in zip(joints_used, counts)]
        self.register_buffer("pair_sum", t(np.eye(len(C))[:, pk]))  # (K,pairs) pair → keypoint
        self.register_buffer("pair_m", t(pr["m"]))
        self.register_buffer("pair_template", t(pr["q0"]))
        self.register_buffer("pair_shapedirs", t(pr["qs"].reshape(S, -1)))
        self.register_buffer("pair_posedirs", t(pr["qp"].transpose(2, 0, 1).reshape(P, -1)))
        self.register_buffer("coco_from_joints", t(coco_j))
        self._coco_uses_joints = bool(np.any(coco_j))
        # Dense path (export / visualization only); not saved in state dicts.
        self.register_buffer("v_template", t(m["v_template"]), persistent=False)
        self.register_buffer("shapedirs", t(sd.transpose(2, 0, 1).reshape(S, -1)), persistent=False)
        self.register_buffer("posedirs", t(pd.transpose(2, 0, 1).reshape(P, -1)), persistent=False)
        self.register_buffer("lbs_weights", t(W), persistent=False)
        self.register_buffer("faces", torch.as_tensor(m["faces"], dtype=torch.long, device=device), persistent=False)

    # -- construction helpers ------------------------------------------------------------
    @staticmethod
    def _keypoint_maps(family, V, n, coco_regressor, smplx2smpl, foot_ids, face_ids, where):
        """COCO-17 and feet as (17,V), (17,n), (4,V) linear maps on this model's vertices/joints."""
        mapping = None
        target_V = V  # topology on which regressor / id tables live
        if smplx2smpl is not None:
            if family != "smplx":
                raise ValueError("smplx2smpl applies to family='smplx' only")
            mapping = load_matrix(smplx2smpl, "smplx2smpl", sparse=True)
            if mapping.shape[1] != V:
                raise InputError(f"{smplx2smpl}: smplx2smpl must be (6890,{V}), got {mapping.shape}")
            target_V = mapping.shape[0]
        smpl_topology = family in ("smpl", "smplh") or mapping is not None

        coco_j = np.zeros((17, n))
        if coco_regressor is not None:
            reg = load_matrix(coco_regressor, "COCO-17 regressor")
            if reg.shape[0] != 17:
                raise InputError(f"{coco_regressor}: COCO-17 regressor must have 17 rows, got {reg.shape}")
            if reg.shape[1] == V:
                coco_v = reg  # directly on this model's vertices
            elif mapping is not None and reg.shape[1] == target_V:
                coco_v = np.asarray((mapping.T @ reg.T).T)  # (17,6890)·(6890,V)
            else:
                need = f"{V}" + (f" or {target_V}" if mapping is not None else "")
                hint = ("" if mapping is not None or family != "smplx"
                        else " (an SMPL regressor on SMPL-X needs smplx2smpl)")
                raise InputError(f"{coco_regressor}: COCO-17 regressor must be (17,{need}), got {reg.shape}{hint}")
        else:
            if face_ids is None:
                face_ids = SMPL_FACE_VERTEX_IDS if smpl_topology else SMPLX_FACE_VERTEX_IDS
            if len(face_ids) != 5:
                raise ValueError(f"face_vertex_ids must be 5 ids (nose, eyes, ears), got {len(face_ids)}")
            face = ids_matrix(face_ids, target_V, "face vertex ids", where)
            coco_v = np.zeros((17, V))
            coco_v[:5] = face if mapping is None else np.asarray((mapping.T @ face.T).T)
            for k, j in COCO17_FROM_JOINTS.items():
                coco_j[k, j] = 1.0
        if foot_ids is None:
            foot_ids = SMPL_FOOT_VERTEX_IDS if smpl_topology else SMPLX_FOOT_VERTEX_IDS
        if len(foot_ids) != 4:
            raise ValueError(
                f"foot_vertex_ids must be 4 ids (left toe, left heel, right toe, right heel), got {len(foot_ids)}"
            )
        feet = ids_matrix(foot_ids, target_V, "foot vertex ids", where)
        feet_v = feet if mapping is None else np.asarray((mapping.T @ feet.T).T)
        return coco_v, coco_j, feet_v

    # -- shape -----------------------------------------------------------------------------
    def _betas(self, betas, T: int) -> Optional[torch.Tensor]:
        """None, or (B, S) with B = 1 (one shape for all frames) or T."""
        if betas is None or self.num_betas == 0:
            return None
        b = torch.as_tensor(betas, dtype=self.J_template.dtype, device=self.J_template.device)
        if b.dim() == 1:
            b = b[None]
        if b.dim() != 2 or b.shape[0] not in (1, T):
            raise ValueError(f"betas must be (S,), (1,S) or ({T},S), got {tuple(b.shape)}")
        return broadcast_betas(b, b.shape[0], self.num_betas, self.J_template)

    def _rest_joints(self, b: Optional[torch.Tensor]) -> torch.Tensor:
        if b is None:
            return self.J_template
        J = self.J_template + (b @ self.J_shapedirs).view(-1, self.num_joints, 3)
        return J[0] if J.shape[0] == 1 else J

    def rest_joints(self, betas: Optional[torch.Tensor] = None) -> torch.Tensor:
        """Rest joints (J, 3), metres, relative to the model origin, for one shape (S,) or the mean."""
        b = None if betas is None else self._betas(torch.as_tensor(betas).reshape(1, -1), 1)
        return self._rest_joints(b).reshape(self.num_joints, 3)

    # -- posing ------------------------------------------------------------------------------
    def _pose(self, global_orient, body_pose, transl, b):
        """Global rotations, joints (T,n,3), pose features (T,(n-1)·9) and skinning transforms (T,n,12)."""
        T = global_orient.shape[0]
        n = self.num_joints
        rotvecs = torch.cat((global_orient[:, None], split_pose(body_pose, n - 1)), dim=1)
        local = roma.rotvec_to_rotmat(rotvecs.reshape(-1, 3)).reshape(T, n, 3, 3)
        return skinning_transforms(local, self._rest_joints(b), self._levels, transl)

    def forward(self, global_orient, body_pose, transl, betas=None) -> BodyOutput:
        """Joints (T,J,3), COCO-17 (T,17,3), feet (T,4,3), rotmats (T,J,3,3), metres, in the parameters' frame."""
        T = global_orient.shape[0]
        b = self._betas(betas, T)
        rotmats, joints, pose_feature, A = self._pose(global_orient, body_pose, transl, b)
        n_pairs = self.pair_template.shape[0]
        q = self.pair_template if b is None else self.pair_template + (b @ self.pair_shapedirs).view(-1, n_pairs, 3)
        q = q + (pose_feature @ self.pair_posedirs).view(T, n_pairs, 3)
        # One (T,c,3)·(T,3,3) product per joint over its c pairs; unbind keeps autograd cheap.
        Rs, ts, qs = rotmats.unbind(1), A[..., 9:].unbind(1), q.split([c for _, c in self._pair_groups], dim=1)
        ms = self.pair_m.split([c for _, c in self._pair_groups])
        x = torch.cat(
            [
                qj @ Rs[j].transpose(1, 2) + mj[:, None] * ts[j][:, None]
                for (j, _), qj, mj in zip(self._pair_groups, qs, ms)
            ],
            dim=1,
        )
        kp = torch.einsum("ki,tic->tkc", self.pair_sum, x)
        coco, feet = kp[:, :17], kp[:, 17:]
        if self._coco_uses_joints:
            coco = coco + torch.einsum("kj,tjc->tkc", self.coco_from_joints, joints)
        return BodyOutput(joints=joints, coco17=coco, feet=feet, rotmats=rotmats)

    def vertices(self, global_orient, body_pose, transl, betas=None, chunk: int = 256) -> torch.Tensor:
        """All posed vertices (T, V, 3), metres: the dense path, for export and visualization.

        Frames are processed ``chunk`` at a time to bound memory (T·V·12 numbers per chunk).
        """
        T = global_orient.shape[0]
        b_all = self._betas(betas, T)
        out = []
        for s in range(0, T, chunk):
            e = min(T, s + chunk)
            b = b_all if b_all is None or b_all.shape[0] == 1 else b_all[s:e]
            _, _, pose_feature, A = self._pose(global_orient[s:e], body_pose[s:e], transl[s:e], b)
            out.append(
                skin_vertices(self.v_template, self.shapedirs, self.posedirs, self.lbs_weights, b, pose_feature, A)
            )
        return torch.cat(out, dim=0)
