#!/usr/bin/env python
"""Regenerate ``src/htd_refine/body/assets/body_mesh_default.npz``: the open skinned body mesh.

Derived from Anny (``pip install -e ".[anny]"``: Anny, Apache-2.0 code, CC0 MakeHuman data, and
fast-simplification for the decimation) with the same neutral phenotype, the same sampled adults
and the same A-pose → T-pose limb rotations as ``scripts/build_skeleton_asset.py`` (whose
functions it imports), so the mesh sits on the shipped skeleton:

1. Anny's rest mesh (body only: its largest connected part, without eyes and teeth) of the neutral
   adult, in SMPL's frame.
2. Skinning weights on SMPL's 24 joints: each of Anny's 102 bones belongs to the SMPL joint whose
   segment it lies in (:data:`SEGMENT_ROOTS`, walking up the bone tree), Anny's own vertex weights
   are summed per joint, and the 4 largest are kept and renormalised.
3. The T-pose: Anny's A-pose mesh posed by linear blend skinning, with all of Anny's weights (up to
   9 bones per vertex), by the rigid limb rotations that turn the skeleton's A-pose joints into its
   T-pose joints (collar elevation, arm about the shoulder, leg about the hip). So the rest mesh is
   Anny's rest mesh under those rotations exactly; the script also prints how far the shipped
   4-influence weights would put it (the error of posing with 4 weights, for reference).
4. Shape: every sampled adult's T-posed mesh is regressed on the β that the skeleton's shape space
   gives its joints, so β moves the mesh with the joints.
5. Decimation to ``--vertices`` (quadric edge collapse); each kept vertex takes position, weights
   and shape directions from the closest point of the full mesh (barycentric).
6. The weights of the vertices weighted on a collar or a shoulder are refitted so that linear blend skinning
   keeps each segment's volume as the arms come down from the T-pose (``scripts/body_mesh_weights.py``; Anny's
   summed weights fold the armpit in: the upper arm lost up to 25 % of its volume on the tests' walk). The rest
   mesh, the joints and the shape directions do not change.

Run: ``python scripts/build_body_mesh.py [--vertices 3500] [--samples 400] [--seed 0]``.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
sys.path.insert(0, str(REPO / "src"))

import body_mesh_weights as bw  # noqa: E402
import build_skeleton_asset as sk  # noqa: E402

from htd_refine.conventions import SMPL_JOINT_NAMES, SMPL_PARENTS  # noqa: E402
from htd_refine.io.atomic import atomic_path  # noqa: E402

DEFAULT_OUT = REPO / "src" / "htd_refine" / "body" / "assets" / "body_mesh_default.npz"
SKELETON = REPO / "src" / "htd_refine" / "body" / "assets" / "skeleton_default.json"

#: Anny bone → SMPL joint whose segment begins there; other bones take their nearest such ancestor.
SEGMENT_ROOTS: dict[str, str] = {"root": "pelvis", "spine03": "spine1", "spine02": "spine2", "spine01": "spine3",
                                 "neck01": "neck", "head": "head"}
for _s, _S in (("left", "L"), ("right", "R")):
    SEGMENT_ROOTS.update({
        f"upperleg01.{_S}": f"{_s}_hip", f"lowerleg01.{_S}": f"{_s}_knee", f"foot.{_S}": f"{_s}_ankle",
        **{f"toe{k}-1.{_S}": f"{_s}_foot" for k in range(1, 6)},
        f"clavicle.{_S}": f"{_s}_collar", f"upperarm01.{_S}": f"{_s}_shoulder", f"lowerarm01.{_S}": f"{_s}_elbow",
        f"wrist.{_S}": f"{_s}_wrist", **{f"finger{k}-1.{_S}": f"{_s}_hand" for k in range(1, 6)},
    })
MAX_INFLUENCES = 4


def bone_segments(labels, parents) -> np.ndarray:
    """(bones,) SMPL joint index of each Anny bone."""
    J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
    out = []
    for b in range(len(labels)):
        a = b
        while labels[a] not in SEGMENT_ROOTS:
            a = parents[a]
            if a < 0:
                raise ValueError(f"Anny bone {labels[b]} has no SMPL segment")
        out.append(J[SEGMENT_ROOTS[labels[a]]])
    return np.array(out)


def rigid(R: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """(B,4,4) rotation R (B,3,3) about pivot (B,3)."""
    B = R.shape[0]
    T = torch.eye(4, dtype=R.dtype).repeat(B, 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = pivot - (R @ pivot[..., None])[..., 0]
    return T


def descendants(j: int) -> list[int]:
    out = [j]
    for k, p in enumerate(SMPL_PARENTS):
        if p >= 0 and p in out and k not in out:
            out.append(k)
    return out


def t_pose_transforms(joints: torch.Tensor) -> torch.Tensor:
    """(B,24,4,4) world transforms of each SMPL segment taking the A-pose to the T-pose, the same
    rotations as :func:`build_skeleton_asset.a_to_t_pose` (checked against its joints by the caller)."""
    B = joints.shape[0]
    G = torch.eye(4, dtype=joints.dtype).repeat(B, 24, 1, 1)
    cur = joints.clone()

    def apply(T, segs):
        G[:, segs] = T[:, None] @ G[:, segs]
        h = torch.cat((cur[:, segs], torch.ones_like(cur[:, segs, :1])), -1)
        cur[:, segs] = (T[:, None] @ h[..., None])[..., :3, 0]

    for (pivot, jj, cc, ff, tip, side), collar in zip(sk.ARMS, (sk.J["left_collar"], sk.J["right_collar"])):
        ang = torch.tensor(side * sk.CLAVICLE_ELEVATION_DEG * torch.pi / 180, dtype=joints.dtype)
        Rc = torch.tensor(
            [[torch.cos(ang), -torch.sin(ang), 0.0], [torch.sin(ang), torch.cos(ang), 0.0], [0.0, 0.0, 1.0]],
            dtype=joints.dtype,
        ).expand(B, 3, 3)
        apply(rigid(Rc, cur[:, collar].clone()), descendants(collar))
        p = cur[:, pivot].clone()
        target = torch.tensor([side, 0.0, 0.0], dtype=joints.dtype).expand(B, 3)
        apply(rigid(sk.rotation_between(cur[:, tip] - p, target), p), descendants(pivot))
    for pivot, jj, cc, ff, tip, side in sk.LEGS:
        p = cur[:, pivot].clone()
        d = cur[:, tip] - p
        target = torch.stack((torch.zeros_like(d[:, 0]), d[:, 1], d[:, 2]), dim=-1)
        apply(rigid(sk.rotation_between(d, target), p), descendants(pivot))
    return G, cur


def skin(verts: torch.Tensor, G: torch.Tensor, W: torch.Tensor) -> torch.Tensor:
    """LBS: verts (B,V,3), G (B,J,4,4), W (V,J) → (B,V,3)."""
    M = torch.einsum("vj,bjkl->bvkl", W, G)
    return (M[..., :3, :3] @ verts[..., None])[..., 0] + M[..., :3, 3]


def top_k_weights(W: np.ndarray, k: int = MAX_INFLUENCES):
    """(V,J) weights → (V,k) joint indices, (V,k) weights summing to 1 (largest first), and the dense (V,J)."""
    idx = np.argsort(-W, axis=1)[:, :k]
    w = np.take_along_axis(W, idx, 1)
    w = w / w.sum(1, keepdims=True)
    dense = np.zeros_like(W)
    np.put_along_axis(dense, idx, w, 1)
    return idx, w, dense


def body_rows(model, regressor, ph, labels, body_idx):
    """T-posed geometry of a batch of phenotypes: (asset rows, A-pose joints, T transforms, T-posed verts rel.
    pelvis)."""
    geo = sk.rest_geometry(model, regressor, ph)
    rows, _, _, pts = sk.t_pose_asset_rows(geo, labels, regressor.labels)
    joints_a = sk.smpl_joints(geo["heads"], labels)
    G, joints_t = t_pose_transforms(joints_a)
    err = float((joints_t - pts["joints"]).abs().max())
    if err > 1e-9:
        raise AssertionError(f"T-pose transforms disagree with build_skeleton_asset by {err:.2e} m")
    return rows, joints_t, G, geo["verts"][:, body_idx]


def body_part(model):
    """(vertex ids, faces, (V,24) weights) of the body part of Anny's mesh (its largest connected part, without
    eyes and teeth): Anny's per-bone weights summed per SMPL segment."""
    import trimesh

    faces_all = model.faces.numpy()
    full = trimesh.Trimesh(model.template_vertices.numpy(), faces_all, process=False)
    comps = trimesh.graph.connected_components(full.edges, nodes=np.arange(len(full.vertices)))
    body_idx = np.sort(max(comps, key=len))
    remap = -np.ones(len(full.vertices), int)
    remap[body_idx] = np.arange(len(body_idx))
    faces = remap[faces_all[np.isin(faces_all, body_idx).all(1)]]
    seg = bone_segments(list(model.bone_labels), list(model.bone_parents))
    bi = model.vertex_bone_indices.numpy()[body_idx]
    bw = model.vertex_bone_weights.numpy()[body_idx]
    W = np.zeros((len(body_idx), 24))
    np.add.at(W, (np.repeat(np.arange(len(body_idx)), bi.shape[1]), seg[bi].ravel()), bw.ravel())
    return body_idx, faces, W / W.sum(1, keepdims=True)


def refit_arm_weights(verts, faces, jidx, jw):
    """Step 6: (joint indices, weights, a summary line) after :func:`body_mesh_weights.refit_weights` on the arm
    sweeps of the open body (its rest joints; ``verts`` relative to the pelvis, as stored)."""
    from htd_refine.body import SkeletonBody

    body = SkeletonBody()
    rest = body.rest_joints().double().numpy()
    v = verts.astype(np.float64) + rest[0]
    R, X = bw.training_poses(body)
    before = bw.worst_volume_change(v, faces, jidx, jw, rest, R, X)
    jidx, jw = bw.refit_weights(v, faces, jidx, jw, rest, R, X)
    after = bw.worst_volume_change(v, faces, jidx, jw, rest, R, X)
    held = list(bw.HELD_SEGMENTS)
    note = (f"weight refit on {len(R)} arm-sweep frames: worst segment volume change {before[held].max():.1%} -> "
            f"{after[held].max():.1%} (upper arms {before[[16, 17]].max():.1%} -> {after[[16, 17]].max():.1%})")
    return jidx, jw, note


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vertices", type=int, default=3500, help="vertices after decimation")
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    try:
        import fast_simplification
        import trimesh
        anny_mod, model, regressor = sk.build_model()
    except ImportError as e:
        print(f"error: this script needs Anny and fast-simplification (pip install -e '.[anny]'): {e}", file=sys.stderr)
        return 2
    import anny.shape_distribution  # noqa: F401

    labels = list(model.bone_labels)
    body_idx, faces, W_full = body_part(model)

    neutral = sk.neutral_phenotype(anny_mod, model)
    rows0, joints0, G0, verts_a = body_rows(model, regressor, neutral, labels, body_idx)
    Wt = torch.tensor(W_full)
    ref = skin(verts_a, G0, Wt)  # Anny's weights (per-bone weights of one segment move together), all influences
    _, _, W4 = top_k_weights(W_full)
    ours = skin(verts_a, G0, torch.tensor(W4))
    dev_full = float((ours - ref).norm(dim=-1).max())
    pelvis0 = joints0[:, 0]
    V0 = (ref - pelvis0[:, None])[0].numpy()  # the rest mesh is Anny's, posed with all its weights

    # Shape: regress every sample's T-posed mesh on its skeleton β.
    asset = json.loads(SKELETON.read_text())
    dirs = np.concatenate([np.asarray(asset["shape"][k]).reshape(len(asset["shape"]["names"]), -1)
                           for k in ("joints_dirs", "coco17_dirs", "feet_dirs")], 1)
    mean = np.concatenate([np.asarray(asset[k]).ravel() for k in ("joints_rest", "coco17_offset", "feet_offset")])
    ph = sk.sample_adults(anny_mod, model, args.samples, args.seed)
    betas, meshes = [], []
    for i in range(0, args.samples, 100):
        r, jt, G, va = body_rows(model, regressor, {k: v[i:i + 100] for k, v in ph.items()}, labels, body_idx)
        betas.append(np.linalg.lstsq(dirs.T, (r.numpy() - mean).T, rcond=None)[0].T)
        meshes.append((skin(va, G, Wt) - jt[:, :1]).numpy())
    betas, meshes = np.concatenate(betas), np.concatenate(meshes)
    X = np.concatenate((betas, np.ones((len(betas), 1))), 1)
    coef = np.linalg.lstsq(X, (meshes - V0).reshape(len(betas), -1), rcond=None)[0]
    vdirs = coef[:-1].reshape(len(dirs), -1, 3)
    resid = np.linalg.norm(meshes - V0 - np.einsum("bs,svc->bvc", betas, vdirs), axis=-1)

    # Decimate the neutral T-posed mesh; attributes from the closest point of the full mesh.
    fv, ff = fast_simplification.simplify(V0.astype(np.float32), faces.astype(np.int32),
                                          target_reduction=1.0 - args.vertices / len(V0))
    fullt = trimesh.Trimesh(V0, faces, process=False)
    closest, _, tri = trimesh.proximity.closest_point(fullt, fv.astype(np.float64))
    bary = trimesh.triangles.points_to_barycentric(fullt.triangles[tri], closest)
    corner = faces[tri]  # (n,3)

    def interp(a):
        return np.einsum("nk,nk...->n...", bary, a[corner])

    verts = interp(V0)
    wd = interp(W_full)
    jidx, jw, _ = top_k_weights(wd)
    vd = np.stack([interp(d) for d in vdirs])
    mesh = trimesh.Trimesh(verts, ff, process=False)
    if mesh.volume < 0:
        ff = ff[:, ::-1]
    mesh = trimesh.Trimesh(verts, ff, process=False)
    jidx, jw, refit_note = refit_arm_weights(verts, ff, jidx, jw)

    source = (
        f"Anny {anny_mod.__version__} (Apache-2.0 code, CC0 MakeHuman data), rig {sk.ANNY_RIG!r}, body part of "
        f"its mesh ({len(V0)} vertices) decimated to {len(verts)}; skinning weights = Anny's summed per SMPL "
        f"segment, {MAX_INFLUENCES} largest kept, refitted around the shoulders to keep the segments' volume "
        f"(scripts/body_mesh_weights.py); rest = the skeleton's T-pose; shape directions regressed on the "
        f"skeleton's beta over {args.samples} adults (seed {args.seed}); built by scripts/build_body_mesh.py."
    )
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        vertices=verts.astype(np.float32),
        faces=ff.astype(np.uint16 if len(verts) < 65536 else np.uint32),
        joint_indices=jidx.astype(np.uint8),
        joint_weights=jw.astype(np.float32),
        shape_dirs=vd.astype(np.float32),
        source=np.array(source),
        a_to_t_with_4_weights_max_dev_m=np.array(dev_full),
    )
    with atomic_path(args.out, suffix=".npz") as tmp:
        tmp.write_bytes(buf.getvalue())

    print(f"wrote {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")
    print(f"full body mesh {len(V0)} vertices, {len(faces)} faces; decimated {len(verts)} vertices, {len(ff)} faces; "
          f"watertight {mesh.is_watertight}, volume {mesh.volume * 1000:.1f} L (full {fullt.volume * 1000:.1f} L)")
    print(
        "rest mesh = Anny's under the T-pose rotations (0 mm); the same A→T pose with 4 influences: max "
        f"{dev_full * 1000:.3f} mm; weights > 4 segments on "
        f"{int(((W_full > 1e-6).sum(1) > 4).sum())} vertices; weight mass dropped max "
        f"{float((1 - np.sort(W_full, 1)[:, -4:].sum(1)).max()):.4f}"
    )
    print(f"shape regression residual per vertex: mean {resid.mean() * 1000:.1f} mm, p99 "
          f"{np.percentile(resid, 99) * 1000:.1f} mm, "
          f"max {resid.max() * 1000:.1f} mm; sample beta std {' '.join(f'{s:.2f}' for s in betas.std(0))}")
    print(refit_note)
    dj = np.asarray(asset["joints_rest"]) - joints0[0].numpy() + pelvis0[0].numpy()
    print(f"mesh neutral vs skeleton asset joints: max {np.abs(dj).max() * 1000:.3f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
