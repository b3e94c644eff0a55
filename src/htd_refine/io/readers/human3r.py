"""Human3R per-frame output reader (``smpl/%06d.npz``).

What Human3R writes, one npz per video frame (``smpl/000000.npz``, ...):

* ``rotvec (n,53,3)``: SMPL-X axis-angle of the ``n`` people in that frame, **camera
  frame** (OpenCV); ``[0]`` = global orientation, ``[1:22]`` = the 21 body joints (the
  rest, jaw/eyes/hands, is not used here);
* ``shape (n,S)``: SMPL-X betas;
* ``transl (n,3)``: the **head joint** position in the camera frame (metres), not SMPL-X's
  translation parameter;
* ``cam2world (4,4)``: camera-to-world; Human3R's world is the **first camera** (OpenCV
  axes, y down), **not gravity-aligned**: ``meta['notes']`` says so and downstream code
  that needs a ground plane must not assume one;
* ``intrinsics (3,3)``: at Human3R's resized network input resolution.

Conversions made here:

* translation: ``transl_origin = transl_head − head_rest_posed`` where ``head_rest_posed`` is
  the head joint (SMPL joint 15) of ``body`` posed by the frame's global orientation and
  body pose with zero translation, i.e. relative to the model origin (forward kinematics of
  ``body``, default ``SkeletonBody('smplx')``; use the same body downstream);
* intrinsics to full resolution: the network input is taken as a centred, uniformly scaled
  copy of the video frame, with size twice its principal point; the focal lengths are
  scaled by ``max(W, H) / max(w_in, h_in)`` and the principal point put at the full image
  centre. The full size ``(W, H)`` is ``orig_size`` (CLI ``--orig-size W H``), else that of an
  MP4 beside the ``smpl`` folder (or one level up); without either, the intrinsics stay at
  the network resolution, with a warning;
* world parameters from the camera ones with ``cam2world`` (paper Sec. 3.1).

People are matched across frames **by index** (person ``p`` of each frame = track ``p``),
as Human3R orders them; ``track=None`` takes the longest. Family ``smplx``; 30 fps unless told.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ...body import default_body
from ...body.betas import rest_pelvis
from ...conventions import CAMERA_GIVEN as GIVEN
from ...core.errors import InputError
from ...core.geometry import incam_to_world, invert_rigid, rotmat, rotvec
from ..gaps import fill_gaps
from ..probe import image_size_near
from ..tracks import make_sequence, select_track
from ..units import centimetre_scale
from ..validate import as_array, as_vectors, check_intrinsics, check_min_frames, check_rotations, warn_note

FPS = 30.0
FAMILY = "smplx"
HEAD = 15  # SMPL/SMPL-X joint index of the head
_NUM = re.compile(r"(\d+)\.npz$")


def frame_files(path) -> tuple[Path, dict]:
    """The ``smpl`` folder and {frame index: npz path} for a Human3R output folder, its ``smpl`` folder or one npz."""
    path = Path(path)
    if path.is_file():
        path = path.parent
    folder = path / "smpl" if (path / "smpl").is_dir() else path
    files = {int(_NUM.search(f.name).group(1)): f for f in sorted(folder.glob("*.npz")) if _NUM.search(f.name)}
    if not files:
        raise InputError(f"{folder}: no Human3R frame files (smpl/%06d.npz)")
    return folder, files


def _load_frame(f: Path) -> dict:
    try:
        with np.load(f, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as e:
        raise InputError(f"{f}: not a readable npz file ({e.__class__.__name__}: {e})") from None
    for key in ("rotvec", "transl", "cam2world"):
        if key not in d:
            raise InputError(f"{f}: missing field {key!r}")
    rv = as_array(d["rotvec"], f, "rotvec")
    if rv.ndim == 2:  # a single person saved without the people axis
        rv = rv[None]
    if rv.ndim != 3 or rv.shape[1] < 22 or rv.shape[2] != 3:
        raise InputError(f"{f}: field 'rotvec' has shape {rv.shape}, expected (n,53,3)")
    n = rv.shape[0]
    tr = as_vectors(d["transl"], f, "transl")
    if tr.shape[0] != n:
        raise InputError(f"{f}: field 'transl' has {tr.shape[0]} people, 'rotvec' has {n}")
    out = {"rotvec": rv, "transl": tr, "cam2world": as_array(d["cam2world"], f, "cam2world", (4, 4))}
    check_rotations(out["cam2world"][:3, :3], f, "cam2world")
    if "shape" in d:
        sh = as_array(d["shape"], f, "shape")
        if n and sh.size % n:
            raise InputError(f"{f}: field 'shape' has shape {tuple(sh.shape)}, expected ({n},S) for {n} people")
        out["shape"] = sh.reshape(n, -1) if n else np.zeros((0, 10))
    if "intrinsics" in d:
        out["intrinsics"] = check_intrinsics(as_array(d["intrinsics"], f, "intrinsics", (3, 3)), f, "intrinsics")
    return out


def full_res_intrinsics(K_in: np.ndarray, orig_size) -> np.ndarray:
    """Network-resolution intrinsics (T,3,3) → full image ``orig_size = (W, H)``, under a centred uniform resize."""
    W, H = orig_size
    w_in, h_in = 2 * K_in[:, 0, 2], 2 * K_in[:, 1, 2]
    s = max(W, H) / np.maximum(w_in, h_in)
    K = np.zeros_like(K_in)
    K[:, 0, 0], K[:, 1, 1] = K_in[:, 0, 0] * s, K_in[:, 1, 1] * s
    K[:, 0, 2], K[:, 1, 2], K[:, 2, 2] = W / 2.0, H / 2.0, 1.0
    return K


def read_human3r(path, *, track=None, body=None, fps: float = FPS, orig_size=None, long_gaps: str = "longest"):
    """Read Human3R output (folder, ``smpl`` folder or one of its npz files) as a MotionSequence.

    track: person index within each frame; None = the longest track.
    orig_size: (width, height) of the input video in pixels, for the intrinsics.
    """
    import torch

    folder, files = frame_files(path)
    notes = ["Human3R world is the first camera, not gravity-aligned (y down, no ground plane)"]
    frames_all = sorted(files)
    data = {i: _load_frame(files[i]) for i in frames_all}
    n_people = {i: data[i]["rotvec"].shape[0] for i in frames_all}
    max_n = max(n_people.values())
    lengths = {p: sum(1 for i in frames_all if n_people[i] > p) for p in range(max_n)}
    if not lengths:
        raise InputError(f"{folder}: empty: no person in any of {len(files)} frame files")
    k = select_track(folder, lengths, None if track is None else int(track))
    fr = np.array([i for i in frames_all if n_people[i] > k], np.int64)
    check_min_frames(fr.size, folder, f"track {k} (frames with person {k})")
    rv = np.stack([data[i]["rotvec"][k, :22] for i in fr])  # (N,22,3)
    head_c = np.stack([data[i]["transl"][k] for i in fr])
    c2w = np.stack([data[i]["cam2world"] for i in fr])
    s = centimetre_scale(folder, notes, None, head_c, fps)
    lin = {"head": head_c * s, "t_c2w": c2w[:, :3, 3] * s}
    has_K = all("intrinsics" in data[i] for i in fr)
    if has_K:
        lin["K"] = np.stack([data[i]["intrinsics"] for i in fr])
    has_shape = all("shape" in data[i] for i in fr)
    betas = np.stack([data[i]["shape"][k] for i in fr]).mean(0) if has_shape else None
    rot = {"pose": rv, "R_c2w": rotvec(c2w[:, :3, :3])}
    fr, rot, lin = fill_gaps(folder, fr, rot, lin, notes, long_gaps=long_gaps)
    T = fr.size
    go_c, body_pose = rot["pose"][:, 0], rot["pose"][:, 1:22].reshape(T, 63)
    Rc2w, tc2w = rotmat(rot["R_c2w"]), lin["t_c2w"]

    # Head joint → SMPL-X translation parameter (model origin).
    body = default_body(FAMILY, body)
    with torch.no_grad():
        go_t = torch.as_tensor(go_c, dtype=body.dtype, device=body.device)
        out = body(go_t, torch.as_tensor(body_pose, dtype=body.dtype, device=body.device), torch.zeros_like(go_t))
    head_rel = out.joints[:, HEAD].double().cpu().numpy()
    transl_c = lin["head"] - head_rel
    J0 = rest_pelvis(body, betas)
    go_w, tr_w = incam_to_world(go_c, transl_c, Rc2w, tc2w, J0)
    R_w2c, t_w2c = invert_rigid(Rc2w, tc2w)

    # Intrinsics at full resolution.
    if orig_size is None:
        found = image_size_near(folder.parent) or image_size_near(folder.parent.parent)
        if found:
            orig_size = found[0]
            notes.append(f"full image size {orig_size[0]}x{orig_size[1]} from {Path(found[1]).name}")
    if has_K:
        K_in = lin["K"]
        if orig_size is not None:
            K = full_res_intrinsics(K_in, orig_size)
            image_size = tuple(int(v) for v in orig_size)
        else:
            K = K_in
            image_size = (int(round(2 * K_in[0, 0, 2])), int(round(2 * K_in[0, 1, 2])))
            warn_note(notes, f"{folder}: full image size unknown (pass orig_size / --orig-size W H); intrinsics "
                             f"and 2D coordinates stay at Human3R's input resolution {image_size[0]}x{image_size[1]}")
    else:
        from ..npz import default_camera

        image_size = tuple(orig_size) if orig_size else None
        K = default_camera(T, image_size or (1920, 1080))[2]
        warn_note(notes, f"{folder}: no 'intrinsics' in the frame files; using a default focal length")
    meta = {"format": "human3r", "track": k, "frames": fr, "world": "first camera, not gravity-aligned (Human3R)",
            "camera": GIVEN,  # cam2world is Human3R's own camera estimate: never smoothed under auto
            "tracks": {p: {"frames": n, **({"first": int(min(i for i in frames_all if n_people[i] > p)),
                                            "last": int(max(i for i in frames_all if n_people[i] > p))} if n else {})}
                       for p, n in lengths.items()}}
    return make_sequence(
        folder, go_w=go_w, body_pose=body_pose, transl_w=tr_w, R_w2c=R_w2c, t_w2c=t_w2c, K=K, fps=fps,
        family=FAMILY, betas=betas, image_size=image_size, incam={"global_orient": go_c, "transl": transl_c},
        meta=meta, notes=notes,
    )
