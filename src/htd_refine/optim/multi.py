"""Several people refined together: one world, one shared camera, one scale, each person's own energy.

An HMR output with several tracks (TRAM, WHAM, Human3R) films all of them with one camera.
Refining track by track gives every person their own camera estimate (WHAM/GVHMR recover it
from each track's roots), their own camera smoothing and their own scale, so the people
drift apart in the world. :func:`refine_people` instead:

1. builds **one camera** over the union of the tracks' video frames
   (:func:`shared_camera`): a given camera (TRAM's ``camera.npy``, Human3R's ``cam2world``) is
   the same for every track and is taken as it is; cameras recovered per track from roots
   are averaged over the tracks that see a frame (quaternion mean of the rotations, mean of
   the centres). Each person is then re-expressed in that camera's world through their own
   in-camera motion (:func:`~htd_refine.io.camera_file.rebase_on_camera`); the 2D evidence is
   untouched. A person whose camera already is the shared one is left bit-identical;
2. applies **one camera policy** (``config.camera.smoothing``) to the shared camera;
3. calibrates **one scale** pooled over everyone (:func:`pooled_scale`): the people's
   sequences are laid end to end with hold-padding between them, so the robust estimator of
   :mod:`htd_refine.optim.scale` sees every person's windows and never a window spanning two
   people; the world (camera centres and every pelvis) is rescaled about the shared first
   camera centre;
4. refines each person with their **own energy** (:func:`~htd_refine.optim.refine.refine`,
   scale and camera steps off since they were done jointly). With the camera fixed, the
   joint energy is a sum of per-person terms with no shared variable, so optimising them one
   after another is the same optimisation as optimising them together.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np
import torch

from ..conventions import camera_centres
from ..cues.cues import Cues
from ..sequence import MotionSequence
from .camera import FROM_ROOTS, GIVEN, camera_smoothing_sigma, camera_source, parse_camera_smoothing, smooth_camera
from .refine import RefineConfig
from .scale import ScaleResult, estimate_scale


@dataclass
class SharedCamera:
    """One camera at the video frames ``frames (F,)``: R_w2c (F,3,3), t_w2c (F,3) m, K (F,3,3) px."""

    frames: np.ndarray
    R_w2c: np.ndarray
    t_w2c: np.ndarray
    K: np.ndarray
    source: str
    info: dict = field(default_factory=dict)

    def at(self, frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        idx = np.searchsorted(self.frames, np.asarray(frames, np.int64))
        return self.R_w2c[idx], self.t_w2c[idx], self.K[idx]

    @property
    def centres(self) -> np.ndarray:
        return -np.einsum("fji,fj->fi", self.R_w2c, self.t_w2c)


@dataclass
class MultiRefineResult:
    """What :func:`refine_people` returns: one :class:`RefineResult` per person, the shared camera, the pooled scale."""

    people: list
    camera: SharedCamera
    scale: float
    scale_info: dict
    camera_info: dict
    wall_time_s: float

    def report(self) -> dict:
        return {
            "people": [dict(track=r.sequence.meta.get("track", i), **r.report()) for i, r in enumerate(self.people)],
            "scale": self.scale,
            "scale_info": self.scale_info,
            "camera": self.camera_info,
            "wall_time_s": self.wall_time_s,
        }


def sample_frames(seq: MotionSequence) -> np.ndarray:
    fr = seq.meta.get("frames")
    if fr is None or len(fr) != seq.num_frames:
        return np.arange(seq.num_frames, dtype=np.int64)
    return np.asarray(fr, np.int64)


def shared_camera(seqs: Sequence[MotionSequence]) -> SharedCamera:
    """One camera over the union of the sequences' video frames (see the module docstring)."""
    from scipy.spatial.transform import Rotation  # lazy: scipy.spatial costs start-up time

    frames = np.unique(np.concatenate([sample_frames(s) for s in seqs]))
    F = frames.size
    sources = {camera_source(s) for s in seqs}
    q_sum = np.zeros((F, 4))
    c_sum = np.zeros((F, 3))
    n = np.zeros(F)
    K = np.zeros((F, 3, 3))
    R_first = np.full((F, 3, 3), np.nan)
    t_first = np.full((F, 3), np.nan)
    ref_q = None
    for s in seqs:  # longest first, as read_all_tracks orders them
        idx = np.searchsorted(frames, sample_frames(s))
        R = np.asarray(s.R_w2c, np.float64)
        t = np.asarray(s.t_w2c, np.float64)
        new = np.isnan(R_first[idx, 0, 0])
        R_first[idx[new]], t_first[idx[new]] = R[new], t[new]
        K[idx[new]] = np.asarray(s.K, np.float64)[new]
        q = Rotation.from_matrix(R).as_quat()
        ref_q = q[0] if ref_q is None else ref_q
        q = np.where((q @ ref_q)[:, None] < 0, -q, q)  # one hemisphere before averaging
        q_sum[idx] += q
        c_sum[idx] += camera_centres(R, t)
        n[idx] += 1
    if sources == {FROM_ROOTS} and len(seqs) > 1:
        # Each track recovered its own estimate of the one camera: average them.
        Rm = Rotation.from_quat(q_sum / np.linalg.norm(q_sum, axis=-1, keepdims=True)).as_matrix()
        C = c_sum / n[:, None]
        tm = -np.einsum("fij,fj->fi", Rm, C)
        how = f"mean of {len(seqs)} per-track estimates (recovered from roots)"
        return SharedCamera(frames, Rm, tm, K, FROM_ROOTS, {"how": how, "tracks_per_frame_max": int(n.max())})
    # A given camera is the same for every track: the first track that sees a frame provides it.
    src = sources.pop() if len(sources) == 1 else GIVEN
    return SharedCamera(frames, R_first, t_first, K, src, {"how": "the input's camera (the same for every track)"})


def _camera_track(cam: SharedCamera):
    """The shared camera as a CameraTrajectory indexed by video frame (frames outside take the nearest)."""
    from ..io.camera_file import CameraTrajectory

    full = np.arange(int(cam.frames.max()) + 1)
    idx = np.clip(np.searchsorted(cam.frames, full), 0, cam.frames.size - 1)
    return CameraTrajectory(
        cam.R_w2c[idx], cam.t_w2c[idx], None, "shared camera of all tracks", "shared camera", "shared"
    )


def on_shared_camera(seq: MotionSequence, cam: SharedCamera, body) -> MotionSequence:
    """``seq`` re-expressed in the shared camera's world (bit-identical if its camera already is that one)."""
    from ..body.betas import rest_pelvis
    from ..io.camera_file import rebase_on_camera

    R, t, _ = cam.at(sample_frames(seq))
    if np.array_equal(R, np.asarray(seq.R_w2c, np.float64)) and np.array_equal(t, np.asarray(seq.t_w2c, np.float64)):
        return seq
    src = camera_source(seq)
    out = rebase_on_camera(seq, _camera_track(cam), rest_pelvis(body, seq.betas))
    return out.replace(meta={**out.meta, "camera": src})  # still the same kind of camera, for the policy


def _carrier(cam: SharedCamera, fps: float, source: str) -> MotionSequence:
    F = cam.frames.size
    z = np.zeros((F, 3))
    return MotionSequence(
        global_orient=z,
        body_pose=np.zeros((F, 63)),
        transl=z.copy(),
        R_w2c=cam.R_w2c,
        t_w2c=cam.t_w2c,
        K=cam.K,
        fps=fps,
        meta={"camera": source, "frames": cam.frames},
    )


def pooled_scale(seqs: Sequence[MotionSequence], cues: Sequence[Cues], body, config: RefineConfig) -> ScaleResult:
    """One scale for everyone: :func:`~htd_refine.optim.scale.estimate_scale` over the people laid end to end.

    Between two people come ``G`` frames holding the first one's last frame, then ``G`` holding
    the next one's first frame, all with confidence 0 (velocity and keypoints) and velocity 0.
    With ``G`` ≥ the velocity estimator's window plus its end averaging, no window spans two
    people, and windows that run into a hold compare the real displacement with the real
    predicted one; the keypoint-size estimate (a per-frame ratio) ignores the holds (confidence 0)
    and takes its median over every person's frames.
    """
    fps = float(seqs[0].fps)
    G = int(round(1.0 * fps) + 2 * round(0.25 * fps) + 2)
    f64 = dict(dtype=torch.float64)
    use_kp = all(c.kp2d is not None for c in cues)
    chunks = []
    for s, c in zip(seqs, cues):
        d = s.torch(dtype=body.dtype, device=body.device)
        from ..body import pose_sequence

        o = pose_sequence(body, s)  # no graph, in chunks (pose_sequence's betas rule is the one used here before)
        V = torch.as_tensor(c.vel, **f64)
        vc = torch.ones(V.shape[:2], **f64) if c.vel_conf is None else torch.as_tensor(c.vel_conf, **f64).clone()
        vc[0] = 0.0  # frame 0 has no velocity
        ch = {
            "J": o.coco17.cpu().to(**f64),
            "p": o.joints[:, 0].cpu().to(**f64),
            "R": d["R_w2c"].cpu().to(**f64),
            "t": d["t_w2c"].cpu().to(**f64),
            "K": d["K"].cpu().to(**f64),
            "V": V,
            "vc": vc,
        }
        if use_kp:
            ch["kp"] = torch.as_tensor(c.kp2d, **f64)
            ch["kc"] = torch.as_tensor(c.kp2d_conf if c.kp2d_conf is not None else np.ones(c.kp2d.shape[:2]), **f64)
        chunks.append(ch)

    def hold(ch, i):  # G copies of frame i, with nothing to trust
        h = {k: v[[i]].expand(G, *v.shape[1:]) for k, v in ch.items()}
        h["V"], h["vc"] = torch.zeros_like(h["V"]), torch.zeros_like(h["vc"])
        if use_kp:
            h["kc"] = torch.zeros_like(h["kc"])
        return h

    parts = [chunks[0]]
    for prev, nxt in zip(chunks[:-1], chunks[1:]):
        parts += [hold(prev, -1), hold(nxt, 0), nxt]
    cat = {k: torch.cat([p[k] for p in parts]) for k in chunks[0]}
    kw = dict(kp2d=cat["kp"], kp2d_conf=cat["kc"], K=cat["K"]) if use_kp else {}
    return estimate_scale(
        cat["J"], cat["p"], cat["R"], cat["t"], cat["V"], fps, cat["vc"], mode=config.scale.mode, **kw
    )


def apply_shared_scale(seqs: Sequence[MotionSequence], cam: SharedCamera, s: float, body, mode: str = "layout"):
    """Rescale the shared world by ``s`` about the first camera centre: cameras and (layout) every pelvis."""
    from ..body.betas import rest_pelvis

    if s == 1.0:
        return list(seqs), cam
    C = cam.centres
    C0 = C[0]
    Cn = C0 + s * (C - C0)
    cam2 = replace(cam, t_w2c=-np.einsum("fij,fj->fi", cam.R_w2c, Cn))
    out = []
    for seq in seqs:
        R, t, _ = cam2.at(sample_frames(seq))
        ch = {"t_w2c": t.astype(seq.t_w2c.dtype)}
        if mode == "layout":
            J0 = rest_pelvis(body, seq.betas)
            pel = np.asarray(seq.transl, np.float64) + J0
            ch["transl"] = (C0 + s * (pel - C0) - J0).astype(seq.transl.dtype)
        out.append(seq.replace(**ch))
    return out, cam2


def _camera_policy(seqs: list, cam: SharedCamera, fps: float, config: RefineConfig):
    """Step 2 of :func:`refine_people`: the shared camera smoothed once for everyone.

    Returns ``(seqs, cam, sigma, camera_info)`` (sigma in frames; seqs and cam resampled when it is > 0)."""
    carrier = _carrier(cam, fps, cam.source)
    runs = config.solver.iters > 0 or config.postproc
    sigma = camera_smoothing_sigma(config.camera.smoothing, carrier) if runs else 0.0
    camera_info = {
        "camera_source": cam.source,
        "camera_smoothing": str(parse_camera_smoothing(config.camera.smoothing)),
        "camera_smoothing_sigma_frames": float(sigma),
        "shared": cam.info,
        "frames": int(cam.frames.size),
    }
    if sigma > 0:
        sm = smooth_camera(carrier, sigma)
        cam = replace(cam, R_w2c=np.asarray(sm.R_w2c, np.float64), t_w2c=np.asarray(sm.t_w2c, np.float64))
        new = []
        for s in seqs:
            R, t, _ = cam.at(sample_frames(s))
            new.append(s.replace(R_w2c=R.astype(s.R_w2c.dtype), t_w2c=t.astype(s.t_w2c.dtype)))
        seqs = new
    return seqs, cam, sigma, camera_info


def refine_people(
    seqs: Sequence[MotionSequence],
    body,
    cues: Optional[Sequence[Optional[Cues]]] = None,
    config: Optional[RefineConfig] = None,
    log=lambda s: None,
    window="auto",
) -> MultiRefineResult:
    """Refine every person of one video together (see the module docstring). ``body`` is shared (betas per person).

    ``window``: each person's solve in windows (:func:`htd_refine.optim.windowed.refine_windowed`)."""
    from .windowed import refine_windowed

    config = config or RefineConfig()
    t0 = time.perf_counter()
    seqs = list(seqs)
    if not seqs:
        raise ValueError("refine_people needs at least one sequence")
    fps = float(seqs[0].fps)
    for s in seqs[1:]:
        if abs(float(s.fps) - fps) > 1e-6 * fps:
            raise ValueError(f"{s.meta.get('source', 'sequence')}: {s.fps} fps, the first track has {fps}")
    cues = [c if c is not None else Cues(fps=s.fps) for s, c in zip(seqs, cues or [None] * len(seqs))]
    body = body.to(
        device=torch.device(config.device) if config.device is not None else body.device,
        dtype=config.dtype or body.dtype,
    )

    # 1. one camera
    cam = shared_camera(seqs)
    seqs = [on_shared_camera(s, cam, body) for s in seqs]
    # 2. one camera policy
    seqs, cam, sigma, camera_info = _camera_policy(seqs, cam, fps, config)
    # 3. one scale, pooled over people
    scale = ScaleResult(mode=config.scale.mode, reason="disabled")
    if config.scale.calibration:
        if all(c.vel is not None for c in cues):
            scale = pooled_scale(seqs, cues, body, config)
            seqs, cam = apply_shared_scale(seqs, cam, scale.scale, body, config.scale.mode)
        else:
            scale.reason = "not every person has velocity cues"
    log(
        f"shared camera ({cam.info.get('how')}), camera smoothing sigma {sigma:g} frames, scale {scale.scale:.4f}"
        + (f" ({scale.reason})" if scale.reason else "")
    )
    # 4. each person's own energy, on the shared camera and scale
    # camera_refine off: the people share one camera; per-person corrections would split it
    per = replace(
        config,
        scale=replace(config.scale, calibration=False),
        camera=replace(config.camera, smoothing=0.0, refine="off"),
    )
    results = []
    for i, (s, c) in enumerate(zip(seqs, cues)):
        log(f"person {s.meta.get('track', i)}: {s.num_frames} frames")
        r = refine_windowed(s, body, c, per, window=window)
        r.camera = {**camera_info, "person_camera": r.camera}
        r.scale, r.scale_info = scale.scale, {**scale.as_dict(), "pooled_over": len(seqs)}
        results.append(r)
    return MultiRefineResult(
        people=results,
        camera=cam,
        scale=scale.scale,
        scale_info=scale.as_dict(),
        camera_info=camera_info,
        wall_time_s=time.perf_counter() - t0,
    )
