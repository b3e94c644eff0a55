#!/usr/bin/env python
"""Regenerate ``src/htd_refine/body/assets/skeleton_default.json`` from the Anny body model.

Anny (``pip install anny``; Apache-2.0 code, CC0 MakeHuman data) is needed only here, never
at run time. The first model build takes a minute or more and fills ~1 GB of cache
(``~/.cache/anny``, or ``$ANNY_CACHE_DIR``).

What it does:

1. Evaluates Anny's rest geometry (bone heads, rest mesh, COCO regressor on the rest mesh) for
   a neutral adult and for a fixed-seed sample of adult phenotypes.
2. Maps Anny bone heads to SMPL's 24 joints (table :data:`SMPL_FROM_ANNY`) and converts
   Anny's frame (Z up, facing -Y, +X = subject's left) to SMPL's body rest frame
   (y up, facing +z, +x = subject's left): ``x = x_a, y = z_a, z = -y_a``.
3. Turns Anny's rest A-pose into SMPL's rest T-pose by rigid rotations of whole limbs, which
   keep every Anny bone length and the arm's own elbow bend and twist exactly:
   each shoulder girdle (shoulder and arm) about its collar joint by CLAVICLE_ELEVATION_DEG, as
   the clavicle rises when the arm is raised; then each arm about its shoulder joint so that shoulder→wrist points
   along ±x (horizontal,
   lateral, as in SMPL's T-pose); each leg about its hip joint, about the forward axis, so
   that hip→ankle has no sideways component (SMPL's legs hang nearly vertical; Anny's rest
   legs are ~5° abducted, which would put the feet of a standing SMPL pose ~7 cm too wide).
   Keypoints attached to limb joints turn with their limb. Rebuilding the chain from bone
   lengths along SMPL's rest directions would instead need SMPL's rest directions, i.e.
   numbers from SMPL's licence-gated model, which this open asset avoids.
4. Expresses COCO-17 and foot keypoints as rest-frame offsets from their parent joint, and
   fits a linear shape space: direction 0 = stature (regression on standardised stature,
   so β_0 = +1 is one population standard deviation of stature), then PCA of what remains,
   each direction scaled so that β ~ N(0, 1) over the sampled phenotypes.

Run: ``python scripts/build_skeleton_asset.py [--samples 400] [--seed 0] [--out PATH]``.
Deterministic for a given Anny version, seed and sample count. Prints a summary.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from htd_refine.conventions import COCO17_NAMES, SMPL_JOINT_NAMES  # noqa: E402
from htd_refine.io.atomic import save_text  # noqa: E402

DEFAULT_OUT = REPO / "src" / "htd_refine" / "body" / "assets" / "skeleton_default.json"

#: Anny rig used. Every bone of the 36-bone ``anny-notoes-nohands-noeyes`` rig has the same
#: head in it (checked to 1e-15 m); it adds the toe and finger bones whose heads give the
#: balls of the feet and the knuckles.
ANNY_RIG = "anny-noeyes"

#: SMPL joint → the Anny bone heads whose mean it is (one head for most joints).
SMPL_FROM_ANNY: dict[str, tuple[str, ...]] = {
    # Pelvis: special rule in smpl_joints(): x / depth of the hip-joint midpoint, height of
    # the mean of the root and spine04 heads (PELVIS_HEIGHT_BONES). SMPL's pelvis sits above
    # its hips, in line with them front to back; Anny's root head is at hip height and its
    # spine04 head ~8 cm above and 3 cm behind. Their mean was checked against real GVHMR
    # SMPL-X output (tests/body/test_skeleton.py): with spine04 alone the legs' COCO points
    # project ~25 px (~5 cm) below ViTPose's, with the root alone ~20 px above, with the mean
    # within ~8 px.
    "pelvis": ("upperleg01.L", "upperleg01.R"),
    "left_hip": ("upperleg01.L",),
    "right_hip": ("upperleg01.R",),
    "spine1": ("spine03",),
    "left_knee": ("lowerleg01.L",),
    "right_knee": ("lowerleg01.R",),
    "spine2": ("spine02",),
    "left_ankle": ("foot.L",),
    "right_ankle": ("foot.R",),
    "spine3": ("spine01",),
    # Ball of the foot = centre of the five metatarsophalangeal joints (toe bone roots).
    "left_foot": ("toe1-1.L", "toe2-1.L", "toe3-1.L", "toe4-1.L", "toe5-1.L"),
    "right_foot": ("toe1-1.R", "toe2-1.R", "toe3-1.R", "toe4-1.R", "toe5-1.R"),
    "neck": ("neck01",),
    "left_collar": ("clavicle.L",),
    "right_collar": ("clavicle.R",),
    "head": ("head",),
    "left_shoulder": ("upperarm01.L",),
    "right_shoulder": ("upperarm01.R",),
    "left_elbow": ("lowerarm01.L",),
    "right_elbow": ("lowerarm01.R",),
    "left_wrist": ("wrist.L",),
    "right_wrist": ("wrist.R",),
    # Hand = centre of the four finger knuckles (metacarpophalangeal joints, fingers 2-5).
    "left_hand": ("finger2-1.L", "finger3-1.L", "finger4-1.L", "finger5-1.L"),
    "right_hand": ("finger2-1.R", "finger3-1.R", "finger4-1.R", "finger5-1.R"),
}
PELVIS_HEIGHT_BONES = ("root", "spine04")

#: SMPL joint each COCO-17 keypoint hangs from.
COCO17_PARENT = (15, 15, 15, 15, 15, 16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8)
#: Foot points (left toe, left heel, right toe, right heel) from Anny's keypoints; toes hang
#: from the ball of the foot (they follow SMPL's toe rotation), heels from the ankle.
FEET_LABELS = ("left_big_toe", "left_heel", "right_big_toe", "right_heel")
FEET_PARENT = (10, 7, 11, 8)

J = {n: i for i, n in enumerate(SMPL_JOINT_NAMES)}
#: Rigid limbs of the A→T conversion: (pivot joint, moved joints, moved COCO keypoints,
#: moved foot points, joint whose direction from the pivot is straightened).
ARMS = (
    (J["left_shoulder"], (J["left_elbow"], J["left_wrist"], J["left_hand"]), (5, 7, 9), (), J["left_wrist"], 1.0),
    (
        J["right_shoulder"],
        (J["right_elbow"], J["right_wrist"], J["right_hand"]),
        (6, 8, 10),
        (),
        J["right_wrist"],
        -1.0,
    ),
)
LEGS = (
    (J["left_hip"], (J["left_knee"], J["left_ankle"], J["left_foot"]), (11, 13, 15), (0, 1), J["left_ankle"], 1.0),
    (
        J["right_hip"],
        (J["right_knee"], J["right_ankle"], J["right_foot"]),
        (12, 14, 16),
        (2, 3),
        J["right_ankle"],
        -1.0,
    ),
)
#: Clavicle elevation added in the T-pose (degrees, about the forward axis through the collar
#: joint): the clavicle rises roughly 4° per 10° of arm abduction (Inman et al. 1944), i.e.
#: ~15-20° between Anny's arms at ~45° and SMPL's T-pose at 90°.
CLAVICLE_ELEVATION_DEG = 15.0
#: Shape directions after stature.
NUM_PCA = 5
#: Neutral adult (the mean of the asset): this morphological age and gender 0.5.
NEUTRAL_AGE_YEARS = 30.0
NEUTRAL_GENDER = 0.5
#: Adult sample: morphological age uniform in this range (years), gender uniform in [0, 1].
ADULT_AGE_YEARS = (18.0, 65.0)


def anny_to_smpl(x: torch.Tensor) -> torch.Tensor:
    """Anny frame (Z up, facing -Y) → SMPL rest frame (y up, facing +z); +x = left in both."""
    return torch.stack((x[..., 0], x[..., 2], -x[..., 1]), dim=-1)


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Smallest rotation (B,3,3) taking direction a (B,3) onto direction b (B,3); not for a ≈ -b."""
    a = a / a.norm(dim=-1, keepdim=True)
    b = b / b.norm(dim=-1, keepdim=True)
    v = torch.cross(a, b, dim=-1)
    c = (a * b).sum(-1)
    vx = torch.zeros(a.shape[0], 3, 3, dtype=a.dtype)
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx = vx - vx.transpose(1, 2)
    eye = torch.eye(3, dtype=a.dtype).expand_as(vx)
    return eye + vx + vx @ vx / (1.0 + c)[:, None, None]


def build_model():
    import anny

    model = anny.Anny(rig=ANNY_RIG)  # float64 by default
    regressor = anny.KeypointsRegressor.coco(model)
    return anny, model, regressor


def rest_geometry(model, regressor, phenotypes: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Anny rest A-pose for a batch of phenotypes, in SMPL's frame (metres)."""
    with torch.no_grad():
        out = model(phenotype_kwargs=phenotypes)
        kps = regressor({"vertices": out["rest_vertices"]})
    return {
        "heads": anny_to_smpl(out["rest_bone_heads"]),
        "verts": anny_to_smpl(out["rest_vertices"]),
        "kps": anny_to_smpl(kps),
    }


def smpl_joints(heads: torch.Tensor, bone_labels: list[str]) -> torch.Tensor:
    """(B, bones, 3) heads → (B, 24, 3) SMPL joints by :data:`SMPL_FROM_ANNY`."""
    idx = {n: i for i, n in enumerate(bone_labels)}
    joints = torch.stack(
        [heads[:, [idx[b] for b in SMPL_FROM_ANNY[name]]].mean(1) for name in SMPL_JOINT_NAMES], dim=1
    )
    joints[:, 0, 1] = heads[:, [idx[b] for b in PELVIS_HEIGHT_BONES], 1].mean(1)
    return joints


def rotate_about(points: torch.Tensor, R: torch.Tensor, pivot: torch.Tensor) -> torch.Tensor:
    """points (B,N,3) rotated by R (B,3,3) about pivot (B,3)."""
    return torch.einsum("bij,bnj->bni", R, points - pivot[:, None]) + pivot[:, None]


def a_to_t_pose(joints, coco, feet, verts):
    """Rigid limb rotations A-pose → T-pose (see the module docstring). Returns new tensors and the
    rotated sole (the leg's vertices below the knee) for the ground height."""
    joints, coco, feet = joints.clone(), coco.clone(), feet.clone()
    B = joints.shape[0]
    for (pivot, jj, cc, ff, tip, side), collar in zip(ARMS, (J["left_collar"], J["right_collar"])):
        # Shoulder girdle: raising the arm from Anny's ~45° to 90° also elevates the clavicle.
        c = joints[:, collar]
        ang = torch.tensor(side * CLAVICLE_ELEVATION_DEG * torch.pi / 180, dtype=joints.dtype)
        Rc = torch.tensor(
            [[torch.cos(ang), -torch.sin(ang), 0.0], [torch.sin(ang), torch.cos(ang), 0.0], [0.0, 0.0, 1.0]],
            dtype=joints.dtype,
        ).expand(B, 3, 3)
        joints[:, [pivot, *jj]] = rotate_about(joints[:, [pivot, *jj]], Rc, c)
        coco[:, list(cc)] = rotate_about(coco[:, list(cc)], Rc, c)
        p = joints[:, pivot]
        target = torch.tensor([side, 0.0, 0.0], dtype=joints.dtype).expand(B, 3)
        R = rotation_between(joints[:, tip] - p, target)
        joints[:, list(jj)] = rotate_about(joints[:, list(jj)], R, p)
        coco[:, list(cc)] = rotate_about(coco[:, list(cc)], R, p)
    soles = []
    for pivot, jj, cc, ff, tip, side in LEGS:
        p = joints[:, pivot]
        d = joints[:, tip] - p
        target = torch.stack((torch.zeros_like(d[:, 0]), d[:, 1], d[:, 2]), dim=-1)  # no sideways part
        R = rotation_between(d, target)
        knee_y = joints[:, jj[0], 1]
        # Leg vertices below the knee on this side: rigid with the shank and foot.
        mask = (verts[..., 1] < knee_y[:, None]) & (verts[..., 0] * side > 0)
        lower = torch.where(mask[..., None], verts, p[:, None].expand_as(verts))
        lower = rotate_about(lower, R, p)
        soles.append(torch.where(mask, lower[..., 1], torch.full_like(lower[..., 1], float("inf"))).amin(1))
        joints[:, list(jj)] = rotate_about(joints[:, list(jj)], R, p)
        coco[:, list(cc)] = rotate_about(coco[:, list(cc)], R, p)
        feet[:, list(ff)] = rotate_about(feet[:, list(ff)], R, p)
    ground = torch.minimum(soles[0], soles[1])
    return joints, coco, feet, ground


def t_pose_asset_rows(geo, bone_labels, kp_labels):
    """Flattened (B, 24*3 + 17*3 + 4*3) rest vectors [joints rel. pelvis, COCO offsets, feet offsets],
    plus ground height, stature (sole to crown) and the T-pose points, all metres."""
    joints = smpl_joints(geo["heads"], bone_labels)
    kp = {n: i for i, n in enumerate(kp_labels)}
    coco = geo["kps"][:, [kp[n] for n in COCO17_NAMES]]
    feet = geo["kps"][:, [kp[n] for n in FEET_LABELS]]
    joints, coco, feet, ground = a_to_t_pose(joints, coco, feet, geo["verts"])
    crown = geo["verts"][..., 1].amax(1)
    pelvis = joints[:, :1]
    coco_off = coco - joints[:, list(COCO17_PARENT)]
    feet_off = feet - joints[:, list(FEET_PARENT)]
    rows = torch.cat(((joints - pelvis).flatten(1), coco_off.flatten(1), feet_off.flatten(1)), dim=1)
    return rows, ground - pelvis[:, 0, 1], crown - ground, dict(joints=joints, coco=coco, feet=feet, ground=ground)


def mirror_rows(rows: torch.Tensor) -> torch.Tensor:
    """Left/right mirror image of asset rows (swap sides, negate x)."""
    def swap(names):
        out = []
        for n in names:
            m = n.replace("left", "LEFT").replace("right", "left").replace("LEFT", "right")
            out.append(names.index(m))
        return out

    B = rows.shape[0]
    j = rows[:, :72].reshape(B, 24, 3)[:, swap(list(SMPL_JOINT_NAMES))]
    c = rows[:, 72:123].reshape(B, 17, 3)[:, swap(list(COCO17_NAMES))]
    f = rows[:, 123:].reshape(B, 4, 3)[:, [2, 3, 0, 1]]
    flip = torch.tensor([-1.0, 1.0, 1.0], dtype=rows.dtype)
    return torch.cat(((j * flip).flatten(1), (c * flip).flatten(1), (f * flip).flatten(1)), dim=1)


def neutral_phenotype(anny_mod, model) -> dict[str, torch.Tensor]:
    """Neutral adult: gender 0.5, Anny age of morphological age 30 y, and height, weight, muscle,
    proportions at the mean of Anny's calibrated adult distributions at that age (boys/girls averaged)."""
    dist = anny_mod.shape_distribution.SimpleShapeDistribution(model)
    age = dist.morphological_age_mapping.morphological_to_anny_age(
        torch.tensor([NEUTRAL_AGE_YEARS], dtype=model.dtype)
    )
    ph = {"gender": torch.tensor([NEUTRAL_GENDER], dtype=model.dtype), "age": age}
    for key in ("height", "weight", "muscle", "proportions"):
        means = [
            getattr(dist, f"{sex}_conditional_{key}_distribution").get_torch_distribution(age).mean
            for sex in ("boys", "girls")
        ]
        ph[key] = 0.5 * (means[0] + means[1])
    return ph


def sample_adults(anny_mod, model, n: int, seed: int) -> dict[str, torch.Tensor]:
    import anny.shape_distribution as sd

    torch.manual_seed(seed)
    age = torch.distributions.Uniform(
        torch.tensor(ADULT_AGE_YEARS[0], dtype=model.dtype), torch.tensor(ADULT_AGE_YEARS[1], dtype=model.dtype)
    )
    dist = sd.SimpleShapeDistribution(model, morphological_age_distribution=age)
    _, ph = dist.sample(n)
    return {k: v for k, v in ph.items() if k in model.phenotype_labels}


def fit_shape_space(rows: torch.Tensor, mean: torch.Tensor, stature: torch.Tensor, num_pca: int):
    """Directions (1 + num_pca, D): stature regression, then PCA of the rest, each with β ~ N(0,1)."""
    X = rows - mean
    s = (stature - stature.mean()) / stature.std()
    Xc = X - X.mean(0)
    d0 = (s[:, None] * Xc).sum(0) / (s * s).sum()
    R = Xc - s[:, None] * d0
    U, S, Vh = torch.linalg.svd(R, full_matrices=False)
    scale = S[:num_pca] / (rows.shape[0] - 1) ** 0.5  # std of each PCA coordinate
    dirs = torch.cat((d0[None], scale[:, None] * Vh[:num_pca]), dim=0)
    # Fix each PCA sign so the largest component is positive: deterministic output.
    for k in range(1, dirs.shape[0]):
        if dirs[k, dirs[k].abs().argmax()] < 0:
            dirs[k] = -dirs[k]
    explained = (S[:num_pca] ** 2).sum() / (S**2).sum()
    total_var = (Xc**2).sum()
    stature_var = ((s[:, None] * d0) ** 2).sum()
    return dirs, float(stature_var / total_var), float(explained * (1 - stature_var / total_var)), float(stature.std())


def fmt_rows(x, nd=5) -> str:
    """Compact JSON: one row of numbers per line."""
    def num(v):
        v = round(float(v), nd)
        return "0.0" if v == 0 else repr(v)

    x = x.tolist() if hasattr(x, "tolist") else x
    if x and isinstance(x[0], list) and x[0] and isinstance(x[0][0], list):
        return "[\n" + ",\n".join(fmt_rows(r, nd) for r in x) + "\n]"
    if x and isinstance(x[0], list):
        return "[\n" + ",\n".join("  [" + ", ".join(num(v) for v in r) + "]" for r in x) + "\n]"
    return "[" + ", ".join(num(v) for v in x) + "]"


def split(row: torch.Tensor):
    return row[:72].reshape(24, 3), row[72:123].reshape(17, 3), row[123:].reshape(4, 3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=400, help="adult phenotypes sampled for the shape space")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pca", type=int, default=NUM_PCA, help="PCA directions after stature")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)

    try:
        anny_mod, model, regressor = build_model()
    except ImportError as e:
        print(f"error: this script needs Anny (pip install anny): {e}", file=sys.stderr)
        return 2
    import anny.shape_distribution  # noqa: F401  (attribute access below)

    labels = list(model.bone_labels)
    neutral = neutral_phenotype(anny_mod, model)
    mean_rows, mean_p2g, mean_stature, mean_pts = t_pose_asset_rows(
        rest_geometry(model, regressor, neutral), labels, regressor.labels
    )
    # Anny's mesh is mirror-symmetric to round-off; symmetrising removes that round-off exactly.
    asym = float((mean_rows - mirror_rows(mean_rows)).abs().max())
    mean_rows = 0.5 * (mean_rows + mirror_rows(mean_rows))

    ph = sample_adults(anny_mod, model, args.samples, args.seed)
    rows, p2g, stature = [], [], []
    for i in range(0, args.samples, 100):
        r, g, s, _ = t_pose_asset_rows(
            rest_geometry(model, regressor, {k: v[i : i + 100] for k, v in ph.items()}), labels, regressor.labels
        )
        rows.append(r), p2g.append(g), stature.append(s)
    rows, p2g, stature = torch.cat(rows), torch.cat(p2g), torch.cat(stature)
    # Symmetric population: each sampled body and its mirror image.
    rows_sym = torch.cat((rows, mirror_rows(rows)))
    dirs, var_stature, var_pca, stature_std = fit_shape_space(
        rows_sym, mean_rows[0], torch.cat((stature, stature)), args.pca
    )
    dirs = 0.5 * (dirs + mirror_rows(dirs))

    # β of the sample under the fitted space (least squares), to check N(0,1).
    beta = torch.linalg.lstsq(dirs.T, (rows - mean_rows).T).solution.T

    jm, cm, fm = split(mean_rows[0])
    dj = torch.stack([split(d)[0] for d in dirs])
    dc = torch.stack([split(d)[1] for d in dirs])
    df = torch.stack([split(d)[2] for d in dirs])
    names = ["stature"] + [f"pca{k}" for k in range(1, args.pca + 1)]
    ph_txt = ", ".join(f"{k}={float(v):.4f}" for k, v in neutral.items())
    source = (
        f"Anny {anny_mod.__version__} (Apache-2.0 code, CC0 MakeHuman data), rig {ANNY_RIG!r}, "
        f"rest A-pose turned into SMPL's T-pose by rigid limb rotations; built by scripts/build_skeleton_asset.py. "
        f"Mean = neutral adult ({ph_txt}: gender 0.5, morphological age {NEUTRAL_AGE_YEARS:g} y, other phenotypes at "
        f"the mean of Anny's calibrated distributions). Shape space from {args.samples} adult phenotypes "
        f"(Anny SimpleShapeDistribution, morphological age uniform {ADULT_AGE_YEARS[0]:g}-{ADULT_AGE_YEARS[1]:g} y, "
        f"gender uniform, seed {args.seed}) and their mirror images: shape[0] 'stature' = +1 population std of "
        f"stature ({stature_std * 100:.1f} cm), then {args.pca} PCA directions, beta ~ N(0,1). "
        f"pelvis_to_ground_m: ground = lowest rest-mesh vertex (sole)."
    )
    text = (
        "{\n"
        f'"source": {json.dumps(source)},\n'
        f'"pelvis_to_ground_m": {round(float(-mean_p2g[0]), 5)},\n'
        f'"joints_rest": {fmt_rows(jm)},\n'
        f'"coco17_parent": {json.dumps(list(COCO17_PARENT))},\n'
        f'"coco17_offset": {fmt_rows(cm)},\n'
        f'"feet_parent": {json.dumps(list(FEET_PARENT))},\n'
        f'"feet_offset": {fmt_rows(fm)},\n'
        '"shape": {\n'
        f'"names": {json.dumps(names)},\n'
        f'"joints_dirs": {fmt_rows(dj)},\n'
        f'"coco17_dirs": {fmt_rows(dc)},\n'
        f'"feet_dirs": {fmt_rows(df)}\n'
        "}\n}\n"
    )
    json.loads(text)  # it must parse before it replaces the shipped asset
    save_text(args.out, text)

    # ---------------- summary ----------------
    jt = jm.clone()
    coco_abs = cm + jm[list(COCO17_PARENT)]
    feet_abs = fm + jm[list(FEET_PARENT)]
    ground = float(mean_p2g[0])  # ground y relative to the pelvis
    print(f"wrote {args.out}")
    print(f"Anny {anny_mod.__version__}, rig {ANNY_RIG}, {len(labels)} bones; neutral phenotype: {ph_txt}")
    print(f"neutral: stature {float(mean_stature[0]):.3f} m, pelvis above ground {-ground:.3f} m, "
          f"ankle-to-head {float(jt[15, 1] - jt[7:9, 1].mean()):.3f} m, pelvis-to-head {float(jt[15, 1]):.3f} m, "
          f"left/right round-off before symmetrising {asym:.1e} m")
    print(f"hips x ±{float(jt[1, 0]):.3f} m, {float(jt[1, 1]):+.3f} m below/above pelvis; knees y "
          f"{float(jt[4, 1]):+.3f}; "
          f"ankles y {float(jt[7, 1]):+.3f}; feet (balls) y {float(jt[10, 1]):+.3f}, z {float(jt[10, 2]):+.3f}")
    print(f"shoulders x ±{float(jt[16, 0]):.3f}, y {float(jt[16, 1]):+.3f}; wrist span "
          f"{float(jt[20, 0] - jt[21, 0]):.3f} m; "
          f"hand-joint span {float(jt[22, 0] - jt[23, 0]):.3f} m")
    print("foot points above ground (toe, heel, toe, heel): "
          + ", ".join(f"{float(y - ground):.3f}" for y in feet_abs[:, 1]) + " m")
    print(
        "COCO above ground: " + ", ".join(f"{n}={float(y - ground):.2f}" for n, y in zip(COCO17_NAMES, coco_abs[:, 1]))
    )
    print(
        f"sample ({args.samples}): stature {float(stature.mean()):.3f} ± {stature_std:.3f} m "
        f"[{float(stature.min()):.2f}, {float(stature.max()):.2f}]; pelvis height {float(-p2g.mean()):.3f} ± "
        f"{float(p2g.std()):.3f} m"
    )
    print(f"variance explained: stature {var_stature:.1%}, +{args.pca} PCA {var_pca:.1%} "
          f"(total {var_stature + var_pca:.1%})")
    print("sample beta mean " + " ".join(f"{float(v):+.2f}" for v in beta.mean(0))
          + " | std " + " ".join(f"{float(v):.2f}" for v in beta.std(0)))
    resid = (rows - mean_rows - beta @ dirs).reshape(len(rows), -1, 3).norm(dim=-1)
    print(f"shape-space residual per point: mean {float(resid.mean()) * 1000:.1f} mm, max "
          f"{float(resid.max()) * 1000:.1f} mm")
    print(
        f"beta_0 = +1: ankle-to-head {float(dj[0, 15, 1] - dj[0, 7, 1]) * 100:+.1f} cm, "
        f"ankle-to-pelvis {float(-dj[0, 7, 1]) * 100:+.1f} cm, wrist span "
        f"{float(dj[0, 20, 0] - dj[0, 21, 0]) * 100:+.1f} cm"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
