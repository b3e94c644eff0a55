"""Several people in one output file (``refine --track all``), and :func:`load_people` for every reader of outputs.

Layout (one npz; ``people_layout = "htd-refine/people-v1"``):

=======================  ==============  ==========================================================
field                    shape           meaning
=======================  ==============  ==========================================================
people_layout            str             ``"htd-refine/people-v1"``
person_ids               (P,)            track id of each person (the input's ``--track`` ids)
camera_frames            (F,)            video frame index of each shared-camera row
camera_R_w2c, camera_t   (F,3,3), (F,3)  the ONE world-to-camera trajectory all people share (m)
camera_K                 (F,3,3)         intrinsics (px)
fps, image_size          (), (2,)        frames per second; (width, height) px
person<k>.<field>        ...             person k's single-person fields: ``global_orient``,
                                         ``body_pose``, ``transl``, ``betas``, ``family``, ``frames`` (T_k,)
                                         (video frame of each sample), ``kp2d``/``kp2d_conf``,
                                         ``joints_world``, ``coco17_world``, ``feet_world``
(top level)              ...             person 0 (the longest track) again in the single-person
                                         layout of :mod:`htd_refine.io.npz`, so tools that read one
                                         person (``inspect``, ``eval``, older readers) still work
=======================  ==============  ==========================================================

A person's camera is ``camera_*`` at the rows whose ``camera_frames`` equal its ``frames``;
people are in one world (same axes, same metric scale, same camera).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

from ..core.errors import InputError
from ..sequence import MotionSequence
from .npz import npz_get, open_npz, sequence_arrays
from .validate import as_array, check_fps, check_sequence

LAYOUT = "htd-refine/people-v1"
#: Per-person derived arrays carried into ``meta['arrays']`` by :func:`load_people`.
DERIVED = ("joints_world", "coco17_world", "feet_world")
_PERSON_FIELDS = ("global_orient", "body_pose", "transl", "betas", "family", "frames", "kp2d", "kp2d_conf") + DERIVED


def _frames(seq: MotionSequence) -> np.ndarray:
    fr = seq.meta.get("frames")
    return (
        np.arange(seq.num_frames, dtype=np.int64)
        if fr is None or len(fr) != seq.num_frames
        else np.asarray(fr, np.int64)
    )


def people_arrays(
    seqs: Sequence[MotionSequence], camera_frames, R_w2c, t_w2c, K, extras: Optional[Sequence[dict]] = None
) -> dict:
    """The npz fields for people sharing one camera (``extras[k]``: person k's derived arrays)."""
    if not seqs:
        raise ValueError("no people to write")
    camera_frames = np.asarray(camera_frames, np.int64)
    out = {
        "people_layout": np.str_(LAYOUT),
        "person_ids": np.array([_track_id(s, k) for k, s in enumerate(seqs)], np.int64),
        "camera_frames": camera_frames,
        "camera_R_w2c": np.asarray(R_w2c),
        "camera_t_w2c": np.asarray(t_w2c),
        "camera_K": np.asarray(K),
        "fps": np.float64(seqs[0].fps),
    }
    if seqs[0].image_size is not None:
        out["image_size"] = np.asarray(seqs[0].image_size, np.int64)
    extras = list(extras or [{}] * len(seqs))
    for k, (s, ex) in enumerate(zip(seqs, extras)):
        fr = _frames(s)
        idx = np.searchsorted(camera_frames, fr)
        if (idx >= camera_frames.size).any() or not np.array_equal(
            camera_frames[np.minimum(idx, camera_frames.size - 1)], fr
        ):
            raise ValueError(f"person {k}: frames outside the shared camera's frames")
        d = {
            "global_orient": s.global_orient,
            "body_pose": s.body_pose,
            "transl": s.transl,
            "family": np.str_(s.family),
            "frames": fr,
        }
        if s.betas is not None:
            d["betas"] = s.betas
        if s.kp2d is not None:
            d["kp2d"], d["kp2d_conf"] = s.kp2d, s.kp2d_conf
        d.update({n: v for n, v in ex.items() if v is not None})
        for n, v in d.items():
            out[f"person{k}.{n}"] = v
    # person 0 again at the top level, single-person layout
    top = sequence_arrays(seqs[0])
    top.pop("fps", None)
    out.update(top)
    out.update({n: v for n, v in extras[0].items() if v is not None})
    return out


def _track_id(seq, k) -> int:
    t = seq.meta.get("track", k)
    try:
        return int(t)
    except (TypeError, ValueError):
        return k


def save_people_npz(path: Union[str, Path], seqs, camera_frames, R_w2c, t_w2c, K, extras=None, **more) -> Path:
    """Write several people sharing one camera atomically (layout in the module docstring)."""
    from .atomic import save_npz

    arrays = people_arrays(seqs, camera_frames, R_w2c, t_w2c, K, extras)
    for k, v in more.items():
        arrays.setdefault(k, v)
    for k, v in arrays.items():
        a = np.asarray(v)
        if a.dtype.kind in "fc" and not np.isfinite(a).all():
            raise ValueError(f"{path}: refusing to write non-finite values in {k!r}")
    return save_npz(path, **arrays)


def is_people_file(path) -> bool:
    try:
        with np.load(path, allow_pickle=False) as z:
            return "people_layout" in z.files
    except Exception:
        return False


def _single_person(path, z, files) -> list[MotionSequence]:
    """A single-person npz (no ``people_layout``) as a list of one sequence, with its derived arrays and frames."""
    from .npz import load_sequence_npz

    seq = load_sequence_npz(path)
    seq.meta.update(track=0, person=0, arrays={n: np.asarray(z[n]) for n in DERIVED if n in files})
    if "frames" in files:
        seq.meta["frames"] = np.asarray(z["frames"], np.int64)
    return [seq]


def _shared_camera(path, field):
    """Person ids (checked unique) and the shared camera: frames, R_w2c (F,3,3), t_w2c (F,3) m, K (F,3,3) px."""
    ids = field("person_ids", np.int64).reshape(-1)
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():  # one id per person: exports name their files by it (OUT_track<id>)
        raise InputError(
            f"{path}: field 'person_ids' holds id {int(uniq[counts > 1][0])} {int(counts.max())} times; "
            "each person needs its own id"
        )
    cf = field("camera_frames", np.int64).reshape(-1)
    R, t, K = (field(n) for n in ("camera_R_w2c", "camera_t_w2c", "camera_K"))
    if not (R.ndim == 3 and R.shape[1:] == (3, 3) and t.shape == (R.shape[0], 3) and len(K) == len(R) == cf.size):
        raise InputError(
            f"{path}: fields 'camera_R_w2c' {tuple(R.shape)}, 'camera_t_w2c' {tuple(t.shape)}, "
            f"'camera_K' {tuple(K.shape)} and 'camera_frames' ({cf.size}) do not match"
        )
    return ids, cf, R, t, K


def _person(path, z, files, field, k, tid, n_people, cf, R, t, K, fps, size) -> MotionSequence:
    """Person ``k`` (track id ``tid``) of a people file, on the shared camera's frames it covers; checked."""
    pre = f"person{k}."
    missing = [n for n in ("global_orient", "body_pose", "transl", "frames") if pre + n not in files]
    if missing:
        raise InputError(f"{path}: missing field {pre + missing[0]!r}")
    fr = field(pre + "frames", np.int64).reshape(-1)
    idx = np.searchsorted(cf, fr)
    if (idx >= cf.size).any() or not np.array_equal(cf[np.minimum(idx, cf.size - 1)], fr):
        raise InputError(f"{path}: field {pre + 'frames'!r} has frames the shared camera does not cover")

    def g(n):
        if pre + n not in files:
            return None
        if n == "family":
            return npz_get(z, path, pre + n)
        return field(pre + n)

    try:
        seq = MotionSequence(
            global_orient=g("global_orient"),
            body_pose=g("body_pose"),
            transl=g("transl"),
            R_w2c=R[idx],
            t_w2c=t[idx],
            K=K[idx],
            fps=fps,
            family=str(g("family")) if g("family") is not None else "smpl",
            betas=g("betas"),
            image_size=size,
            kp2d=g("kp2d"),
            kp2d_conf=g("kp2d_conf"),
            meta={
                "source": str(path),
                "format": "people",
                "track": int(tid),
                "person": k,
                "frames": fr,
                "people": n_people,
                "shared_camera": True,
                "arrays": {n: g(n) for n in DERIVED if g(n) is not None},
            },
        )
    except ValueError as e:
        raise InputError(f"{path}: person {k}: {e}") from None
    return check_sequence(seq, f"{path}: person {k}")


def load_people(path: Union[str, Path]) -> list[MotionSequence]:
    """Every person of an output: a multi-person npz gives P sequences, a single-person npz a list of one.

    Each sequence's ``meta`` has ``track`` (id), ``person`` (index), ``frames`` (video frame of
    each sample), ``source`` and ``arrays`` (``joints_world``/``coco17_world``/``feet_world``
    where the file has them); multi-person ones also ``people`` (P) and ``shared_camera`` True.
    Other inputs (HMR outputs) are read with :func:`htd_refine.io.readers.read_all_tracks`.
    """
    path = Path(path)
    if path.suffix.lower() != ".npz" or path.is_dir():
        from .readers import read_all_tracks

        return read_all_tracks(path)
    with open_npz(path) as z:
        files = set(z.files)
        if "people_layout" not in files:
            return _single_person(path, z, files)
        layout = str(npz_get(z, path, "people_layout"))
        if layout != LAYOUT:
            raise InputError(f"{path}: field 'people_layout' is {layout!r}, this version reads {LAYOUT!r}")

        def field(
            name, dtype=None
        ):  # numeric, finite, no objects/text (else an InputError naming it); stored dtype kept
            raw = npz_get(z, path, name)
            as_array(raw, path, name)
            return raw if dtype is None else raw.astype(dtype)

        ids, cf, R, t, K = _shared_camera(path, field)
        fps = check_fps(field("fps"), path)
        size = tuple(int(v) for v in field("image_size").reshape(-1)) if "image_size" in files else None
        out = []
        for k, tid in enumerate(ids):
            out.append(_person(path, z, files, field, k, tid, len(ids), cf, R, t, K, fps, size))
        return out
