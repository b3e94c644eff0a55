"""Streaming refinement with a bounded, exact latency: frames in, refined frames out, ``latency_s`` later.

:class:`StreamingRefiner` takes one HMR frame per :meth:`~StreamingRefiner.push` and returns the
refined frames that became final. With ``D = round(latency_s · fps)`` frames of latency, frame
``t`` comes out of the push of frame ``t + D`` — always, so the latency is exactly ``D / fps``
seconds (:meth:`~StreamingRefiner.flush` emits the last ``D`` frames at the end of the stream).

How (all through :func:`htd_refine.optim.refine.refine` and :class:`RefineConfig`):

* Every ``hop`` frames (default ``2D/3``, :func:`default_hop`) a **window** is refined: the last ``context`` frames
  already emitted (default 8), then every frame up to the newest. The emitted frames are
  **pinned** (``RefineConfig.streaming.fixed_frames``: held exactly, used as context by E_V, E_A and
  E_jerk), so the first new frame continues the emitted motion and a window seam adds no jitter.
  The frames emitted until the next solve come from this window's solution; each had between
  ``D − hop + 1`` and ``D`` frames of look-ahead when it was solved.
* **Warm start** (``RefineConfig.streaming.warm_start``): frames the previous window solved start there,
  new frames at their input moved by the correction the previous window made to its last frame
  (``carry_correction``); the energy's prior stays on the input.
* **Cues**: ``"pva"`` runs PVA-Net (:func:`htd_refine.cues.predict.predict_from_keypoints`) on
  the frames the latency allows (the newest ``model window`` frames, up to the newest frame) at
  every solve; ``"given"`` uses per-frame cues pushed with the frames (e.g. a cue file replayed,
  or the benchmark's simulated cues); ``"none"``: smoothness terms only.
* **Contacts** across windows: the contact lock runs forward from the window's first frame,
  a pinned, already-emitted frame, so a foot planted before the seam stays planted after it,
  and the IK never moves pinned frames (``PostprocConfig.fixed_frames``). The IK solves only the frames
  the window emits and :data:`IK_MARGIN` after them (``StreamingConfig.ik_frames``; every frame at the
  end of the stream): the later frames are solved again by the next window, which starts them at this
  window's refined values.
* **Scale calibration** needs velocity cues over a stretch of motion: it runs on the first window
  (frames ``0..D``), its world scale applied to every later frame (about the first camera centre, as
  :func:`htd_refine.optim.scale.apply_scale`), and once more (``recalibrate``) when ``SCALE_LONG_CLIP_S`` of
  frames have arrived, with the offline rules on all of them: the new scale reaches only frames not emitted
  yet, eased in over the ``D`` buffered frames with the body's path continuous (:mod:`.stream_rescale`).
  **Camera smoothing** (when the camera policy asks
  for it) is a Gaussian over the raw cameras up to the newest frame; a frame's camera is
  fixed when the frame is emitted.

Cost: one window solve (about ``context + D + 1`` frames) per ``hop`` frames; ``stats`` holds
wall and CPU seconds. With the converged solver (``SolverConfig(method="lm")``, the default
here) a 39-frame window takes a few tenths of a second on one core.
"""
from __future__ import annotations

import time
from dataclasses import replace
from typing import Optional

import numpy as np
import torch

from ..body.betas import betas_apply
from ..core.cue_gates import DEFAULT_CUE_GATE
from ..core.errors import InputError
from ..cues.cues import Cues
from ..sequence import MotionSequence
from .config import SolverConfig, StreamingConfig
from .refine import PARAMS, RefineConfig, refine
from .stream_rescale import LayoutRamp, probe_scale, recalibration_frames, with_input
from .stream_stats import StreamStats
from .stream_warm import carry_correction

CAMERA = ("R_w2c", "t_w2c", "K")
FRAME_KEYS = PARAMS + CAMERA
CUE_KEYS = ("kp2d", "kp2d_conf", "vel", "acc", "vel_conf", "acc_conf")
#: (Cues field, key of a pushed frame): a frame's own cue values; its 2D keypoints are the input's ``kp2d``
CUE_FRAME_FIELDS = tuple((k, "cue_" + k if k.startswith("kp2d") else k) for k in CUE_KEYS)
#: relative-decrease stopping tolerance of each window's LM, at least (the config's ``lm.ftol`` if larger),
#: and of its contact IK's
WINDOW_FTOL = 1e-5
#: frames after the last one a window emits that its contact IK still solves (E_smooth's 4-frame stencil
#: and the lock's look-ahead; the IK's later frames are solved again by the next window)
IK_MARGIN = 6


def default_hop(D: int) -> int:
    """Frames between window solves for a latency of D frames: 2D/3 (20 at 1 s and 30 fps).

    Against D/2 with window_ftol 1e-6 (the earlier defaults), on the dev pool with PVA-Net per window
    (2 clips x 2 scenes x TRAM-/GVHMR-like, one thread, interleaved): 9.6 vs 14.0 ms CPU per frame,
    WA-MPJPE 57.63 vs 57.57 mm, FS 9.13 vs 9.14 mm, MPJAE and jitter equal to 0.01.
    """
    return max(1, int(round(2 * D / 3)))


def default_stream_config() -> RefineConfig:
    return RefineConfig(solver=SolverConfig(method="lm"), progress=False)


class StreamingRefiner:
    """Bounded-latency refinement of one person (see the module docstring).

    body: the body model (its family's parameter conventions). fps: frame rate (Hz).
    latency_s: seconds between a frame's arrival and its refined output (``round(latency_s·fps)`` frames).
    hop: frames between window solves (default ``2D/3``, :func:`default_hop`); context: pinned frames per window.
    config: :class:`RefineConfig` of each window (default: the "lm" solver, no progress bar);
        ``streaming``, ``scale.calibration`` and ``camera.smoothing`` are set per window.
    cues: "pva" | "given" | "none" (see the module docstring); pva_model: checkpoint (default shipped).
    cue_gate: the gates on the window's PVA-Net cues, as ``refine --cue-gate`` (default "calibrated", as offline;
        :func:`htd_refine.cues.gate.gate_cues` on each PVA-Net window, its init joints and the solve's camera).
    window_ftol: each window's LM stops once a step lowers its energy by less than this fraction
        (or the config's ``solver.lm.ftol`` if larger; offline refinement stops at 1e-6): windows are
        warm-started, so 1e-5 costs no accuracy measurable on the dev pool and ~7 % of the time. The
        window's contact IK stops at the same tolerance (1e-6 at least; offline: 1e-6).
    carry_correction: new frames start at their input plus the previous window's last correction
        (:mod:`.stream_warm`), not at the bare input.
    recalibrate: calibrate the scale again once ``SCALE_LONG_CLIP_S`` of frames have arrived (:mod:`.stream_rescale`;
        the first window's 1 s is too short for the offline rules to accept a scale).
    betas: (S,) shape, fixed; family: parameter convention of the frames; meta: the input's meta
        (camera source for the camera policy). image_size: (w, h) px.
    """

    def __init__(
        self,
        body,
        fps: float,
        latency_s: float = 1.0,
        *,
        hop: Optional[int] = None,
        context: int = 8,
        config: Optional[RefineConfig] = None,
        cues: str = "pva",
        pva_model=None,
        betas=None,
        family: Optional[str] = None,
        meta: Optional[dict] = None,
        image_size=None,
        window_ftol: float = WINDOW_FTOL,
        cue_gate: str = DEFAULT_CUE_GATE,
        carry_correction: bool = True,
        recalibrate: bool = True,
    ):
        if cues not in ("pva", "given", "none"):
            raise ValueError(f"cues must be 'pva', 'given' or 'none', got {cues!r}")
        self.body, self.fps = body, float(fps)
        lat = float(latency_s)
        if not (np.isfinite(lat) and round(lat * self.fps) >= 3):  # InputError: exit 2 on the command line
            raise InputError(
                f"--latency {latency_s:g} s at {self.fps:g} fps is "
                + (f"{int(round(lat * self.fps))} frames" if np.isfinite(lat) else "not a number of seconds")
                + f"; streaming needs at least 3 frames ({3 / self.fps:.3g} s or more)"
            )
        self.D = int(round(lat * self.fps))
        self.hop = int(hop) if hop else default_hop(self.D)
        if not 1 <= self.hop <= self.D:
            raise ValueError(f"hop must be in 1..{self.D} frames, got {self.hop}")
        self.context = max(3, int(context))  # E_jerk spans 4 frames: 3 pinned frames of context at least
        self.config = config or default_stream_config()
        self.cue_mode, self.pva_model, self.cue_gate = cues, pva_model, cue_gate
        self.window_ftol = float(window_ftol)
        self.carry_correction = bool(carry_correction)
        self.betas = None if betas is None else np.asarray(betas)
        self.family = family or getattr(body, "family", "smpl")
        self.meta = dict(meta or {})
        self.image_size = image_size
        self.stats = StreamStats(self.D, self.hop, self.context)
        self._raw: list[dict] = []  # pushed frames (scaled once the scale is known); index = frame - base
        self._base = 0
        self._out: dict[int, dict] = {}  # emitted frames still needed as context
        self._sol: dict[int, dict] = {}  # the latest window solution, per frame
        self._n = 0  # frames pushed
        self._n_out = 0  # frames emitted
        self._scale: Optional[float] = None
        self._C0 = None
        self._sigma: Optional[float] = None
        self._pva_window = None
        self._needs_init = False
        self._needs_cam = False
        self._cam_aware = False
        self._calib_cues = None  # (b, Cues) of the scale calibration's frames 0..b
        self._ramp: Optional[LayoutRamp] = None  # the second calibration's layout map of later frames
        self._recal_at = recalibration_frames(self.fps) if recalibrate else None  # frames pushed when it runs

    # -- public ------------------------------------------------------------------------
    @property
    def latency_frames(self) -> int:
        return self.D

    def push(self, frame: dict) -> list[dict]:
        """Add the next frame; returns the refined frames that became final (0 or 1 while streaming).

        frame: ``global_orient (3,)``, ``body_pose (63|69,)``, ``transl (3,)`` world, ``R_w2c (3,3)``,
        ``t_w2c (3,)``, ``K (3,3)``; for cues "pva": ``kp2d (17,2)`` px and ``kp2d_conf (17,)``; for
        "given": any of ``cue_kp2d``, ``cue_kp2d_conf``, ``vel``, ``acc``, ``vel_conf``, ``acc_conf``.
        Returned frames: the same keys (refined parameters, the camera used) and ``frame`` (index).
        """
        f = {k: np.asarray(frame[k], np.float64) for k in FRAME_KEYS}
        for k in (
            ("kp2d", "kp2d_conf")
            + tuple(f"cue_{c}" for c in ("kp2d", "kp2d_conf"))
            + ("vel", "acc", "vel_conf", "acc_conf")
        ):
            if frame.get(k) is not None:
                f[k] = np.asarray(frame[k], np.float64)
        if self._scale is not None and self._scale != 1.0:
            f = self._scale_frame(with_input(f))
        if self._ramp is not None:
            f = self._ramp.map_frame(with_input(f), self._J0)
        self._raw.append(f)
        self._n += 1
        self.stats.frames_in = self._n
        if self._n == self._recal_at and self._scale is not None:  # its cost counts as compute (StreamStats)
            c0, w0 = time.thread_time(), time.perf_counter()
            self._recalibrate()
            self.stats.rescale_s = (time.thread_time() - c0, time.perf_counter() - w0)
        t = self._n - 1 - self.D  # the frame due now
        if t < 0:
            return []
        if t % self.hop == 0 or t not in self._sol:
            self._solve(t, self._n - 1)
        return [self._emit(t)]

    def flush(self) -> list[dict]:
        """End of stream: refine and return every frame not emitted yet."""
        if self._n_out >= self._n:
            return []
        t = self._n_out
        if self._n >= 4:
            self._solve(t, self._n - 1, final=True)
        out = []
        for i in range(t, self._n):
            if i not in self._sol:  # a stream of < 4 frames cannot be refined: pass it through
                self._sol[i] = {k: self._frame(i)[k] for k in FRAME_KEYS}
            out.append(self._emit(i))
        return out

    # -- internals ---------------------------------------------------------------------
    def _frame(self, i: int) -> dict:
        return self._raw[i - self._base]

    def _emit(self, t: int) -> dict:
        f = {k: np.array(self._sol[t][k]) for k in FRAME_KEYS}
        f["frame"] = t
        self._out[t] = f
        self._n_out = t + 1
        self.stats.emitted_after.append(self._n)
        # forget what no later window can need: emitted frames older than the context, raw
        # frames older than the PVA window / camera smoothing margin
        for k in [k for k in self._out if k < t + 1 - self.context]:
            del self._out[k]
        keep_from = max(0, min(t + 1 - self.context, self._n - self._history_frames()))
        if self._recal_at is not None:  # the second calibration needs every frame from 0
            keep_from = 0
        while self._base < keep_from and self._raw:
            self._raw.pop(0)
            self._base += 1
        return f

    def _history_frames(self) -> int:
        pva = self._pva_window or 0
        sig = int(np.ceil(4 * (self._sigma or 0)))
        return max(pva, self.context + self.D + 1 + sig) + 1

    def _scale_frame(self, f: dict) -> dict:
        """``apply_scale``'s "layout" rule on one frame: camera centres and pelvis about the first camera centre."""
        s = self._scale
        if s == 1.0:
            return f
        R = f["R_w2c"]
        C = -R.T @ f["t_w2c"]
        f = dict(f, t_w2c=-R @ (self._C0 + s * (C - self._C0)))
        if self.config.scale.mode == "layout":
            pel = f["transl"] + self._J0
            f["transl"] = self._C0 + s * (pel - self._C0) - self._J0
        return f

    def _window_seq(self, a: int, b: int, k: int) -> MotionSequence:
        """Frames a..b: the k first are the emitted ones (pinned), the rest the (scaled) input."""
        rows = [self._out[i] if i < a + k else self._frame(i) for i in range(a, b + 1)]
        arr = {key: np.stack([r[key] for r in rows]) for key in FRAME_KEYS}
        if self._sigma and self._sigma > 0:  # camera low-pass over the raw history up to the newest frame
            from .camera import smooth_camera

            lo = max(self._base, a - int(np.ceil(4 * self._sigma)))
            hist = [self._frame(i) for i in range(lo, b + 1)]
            hs = self._seq({key: np.stack([r[key] for r in hist]) for key in FRAME_KEYS})
            sm = smooth_camera(hs, self._sigma)
            for key in ("R_w2c", "t_w2c"):
                v = np.asarray(getattr(sm, key))[a - lo :]
                arr[key] = np.concatenate((arr[key][:k], v[k:]))
        return self._seq(arr)

    def _seq(self, arr: dict) -> MotionSequence:
        return MotionSequence(
            global_orient=arr["global_orient"].astype(np.float32),
            body_pose=arr["body_pose"].astype(np.float32),
            transl=arr["transl"].astype(np.float32),
            R_w2c=arr["R_w2c"].astype(np.float32),
            t_w2c=arr["t_w2c"].astype(np.float32),
            K=arr["K"].astype(np.float32),
            fps=self.fps,
            family=self.family,
            betas=self.betas,
            image_size=self.image_size,
            meta=dict(self.meta),
        )

    def _window_cues(self, a: int, b: int) -> Cues:
        T = b - a + 1
        if self.cue_mode == "none":
            return Cues(fps=self.fps)
        if self.cue_mode == "given":
            kw = {}
            for name, key in CUE_FRAME_FIELDS:
                if all(key in self._frame(i) for i in range(a, b + 1)):
                    kw[name] = np.stack([self._frame(i)[key] for i in range(a, b + 1)]).astype(np.float32)
            return Cues(fps=self.fps, **kw, meta={"source": "streamed cues"})
        # PVA-Net on the newest frames the latency allows (up to frame b)
        from ..cues.predict import _load, predict_from_keypoints, resolve_model_path, uses_camera

        if self._pva_window is None:
            model, extra = _load(resolve_model_path(self.pva_model), "cpu")
            self._pva_window = int(extra.get("window", 120))
            self._needs_init = model.config.init_feat_dim > 0
            self._needs_cam = getattr(model.config, "cam_feat_dim", 0) > 0
            self._cam_aware = uses_camera(model.config)
        lo = max(self._base, b + 1 - max(self._pva_window, T))
        fr = [self._frame(i) for i in range(lo, b + 1)]
        if not all("kp2d" in r for r in fr):
            raise ValueError("cues='pva' needs 'kp2d' (and 'kp2d_conf') in every pushed frame")
        kp = np.stack([r["kp2d"] for r in fr]).astype(np.float32)
        conf = np.stack([r.get("kp2d_conf", np.ones(17)) for r in fr]).astype(np.float32)
        K = np.stack([r["K"] for r in fr]).astype(np.float32)
        t0 = time.perf_counter()
        cam = {}
        if self._needs_cam:  # the raw (unscaled) camera, as the init joints use (issue 27's camera stream)
            cam = {
                "R_w2c": np.stack([r.get("_R_w2c0", r["R_w2c"]) for r in fr]).astype(np.float64),
                "t_w2c": np.stack([r.get("_t_w2c0", r["t_w2c"]) for r in fr]).astype(np.float64),
            }
        c = predict_from_keypoints(
            kp,
            conf,
            K,
            self.fps,
            model_path=self.pva_model,
            source="stream",
            init_joints_cam=self._init_joints(lo, b) if self._needs_init else None,
            **cam,
        )
        if self.cue_gate != "off" and self._needs_init:  # the same gates as offline (predict_cues), on this window
            c = self._gate(c, self._init_joints(lo, b), fr, kp, conf, K)
        self.stats.pva_wall_s += time.perf_counter() - t0
        s = a - lo
        pick = {k: (None if getattr(c, k) is None else np.asarray(getattr(c, k))[s : s + T]) for k in CUE_KEYS}
        return Cues(fps=self.fps, meta={"source": "PVA-Net on the stream", "kind": "pva"}, **pick)

    def _gate(self, c: Cues, init: np.ndarray, fr: list, kp, conf, K) -> Cues:
        """PVA-Net cues ``c`` of frames ``fr`` with ``cue_gate`` applied as offline (``predict_cues``): the init
        joints in the camera the solve uses (the raw, unscaled one, low-passed by the camera policy's σ)."""
        from ..conventions import world_to_camera
        from ..cues.gate import gate_cues
        from .camera import smooth_camera

        R = np.stack([r.get("_R_w2c0", r["R_w2c"]) for r in fr]).astype(np.float64)
        t = np.stack([r.get("_t_w2c0", r["t_w2c"]) for r in fr]).astype(np.float64)
        X = init
        if self._sigma and self._sigma > 0 and len(fr) >= 3:
            sm = smooth_camera(self._seq({**{k: np.stack([r[k] for r in fr]) for k in FRAME_KEYS}, "R_w2c": R,
                                          "t_w2c": t}), self._sigma)
            Rs, ts = np.asarray(sm.R_w2c, np.float64), np.asarray(sm.t_w2c, np.float64)
            X = world_to_camera(np.einsum("tji,tnj->tni", R, init - t[:, None]), Rs, ts)
            R, t = Rs, ts
        return gate_cues(c, self.cue_gate, X, R, t, self.fps, kp2d=kp, kp2d_conf=conf, K=K,
                         camera_aware=self._cam_aware)

    def _init_joints(self, lo: int, b: int) -> np.ndarray:
        """The window's own initialisation in camera space, (b−lo+1, 17, 3) m: PVA-Net's second input.

        As :func:`htd_refine.cues.predict.init_joints_from_sequence` on the whole input: forward
        kinematics of each pushed frame's (unscaled) world parameters, then its raw camera. Each
        frame is posed once (when it is first needed) and kept with the frame.
        """
        todo = [i for i in range(lo, b + 1) if "_init_cam" not in self._frame(i)]
        if todo:
            from ..cues.predict import init_joints_from_sequence

            rows = [self._frame(i) for i in todo]
            arr = {k: np.stack([r.get("_" + k + "0", r[k]) for r in rows]) for k in FRAME_KEYS}
            cam = init_joints_from_sequence(self._seq(arr), self.body)
            for r, c in zip(rows, cam):
                r["_init_cam"] = c
        return np.stack([self._frame(i)["_init_cam"] for i in range(lo, b + 1)])

    def _warm_start(self, a: int, b: int, t: int) -> dict:
        """The window's LM start: emitted frames, then the previous solve's frames, then the new frames at
        their input moved by the correction the previous solve made to its last frame (``carry_correction``;
        :func:`.stream_warm.carry_correction`)."""
        warm = {
            key: np.stack(
                [(self._out[i] if i < t else self._sol.get(i) or self._frame(i))[key] for i in range(a, b + 1)]
            )
            for key in PARAMS
        }
        last = max(self._sol) if self._sol else -1
        if self.carry_correction and a <= last < b:
            warm = carry_correction(warm, self._frame(last), self._sol[last], last + 1 - a)
        return warm

    def _calibrate(self, b: int) -> None:
        """Scale (once, on frames 0..b) and the camera-smoothing σ; rescales the buffered frames."""
        from .camera import camera_smoothing_sigma

        base = self._seq({key: np.stack([self._frame(i)[key] for i in range(0, b + 1)]) for key in FRAME_KEYS})
        self._sigma = camera_smoothing_sigma(self.config.camera.smoothing, base)
        self._C0 = -self._frame(0)["R_w2c"].T @ self._frame(0)["t_w2c"]
        betas = None  # same rule as refine(): more coefficients than the body has -> its mean shape
        if betas_apply(self.body, None if self.betas is None else np.asarray(self.betas)):
            betas = torch.as_tensor(self.betas, dtype=self.body.dtype).reshape(-1)
        self._J0 = self.body.rest_pelvis(betas).detach().cpu().double().numpy()
        self._scale = 1.0
        if not (self.config.scale.calibration and self.cue_mode != "none") or self.config.scale.mode != "layout" or (
            self._recal_at is not None and b + 1 >= self._recal_at  # the first window is long enough already
        ):
            self._recal_at = None
        if self.config.scale.calibration and self.cue_mode != "none":
            cues = self._window_cues(0, b)
            self._calib_cues = (b, cues)  # the first window is frames 0..b too: its solve reuses these cues
            if cues.vel is not None:
                self._scale = probe_scale(base, self.body, cues, self.config, refine)[0]
        self.stats.scale = self.stats.scale_first_window = self._scale
        if self._scale != 1.0:  # the unscaled input is kept for PVA-Net's init stream (as offline: cues before scale)
            self._raw = [self._scale_frame(with_input(f)) for f in self._raw]

    def _recalibrate(self) -> None:
        """The second calibration (:mod:`.stream_rescale`) on the unscaled frames 0..n−1; its scale reaches the
        frames not emitted yet through a :class:`LayoutRamp`, continuous with the last emitted frame; the frame
        due now is solved again in the new layout."""
        b, e = self._n - 1, self._n_out - 1
        self._recal_at = None
        rows = [self._frame(i) for i in range(0, b + 1)]
        cues = self._window_cues(0, b)
        if cues.vel is None:
            return
        arr = {key: np.stack([r.get("_" + key + "0", r[key]) for r in rows]) for key in FRAME_KEYS}
        s, info = probe_scale(self._seq(arr), self.body, cues, self.config, refine)
        self.stats.rescale = {"scale": s, "frame": e + 1, "ramp_frames": self.D, "calibrated_on_frames": b + 1,
                              "reason": str(info.get("reason", ""))}
        ratio = s / self._scale
        if abs(ratio - 1.0) < 1e-9:
            return
        self._ramp = LayoutRamp.at_switch(e + 1, self.D, ratio, self._frame(e), self._out[e], self._J0)
        self.stats.rescale["ramp_start_ratio"] = self._ramp.ratio0
        for i in range(e + 1, b + 1):
            f = self._frame(i)
            g = self._ramp.map_frame(with_input(f), self._J0)
            self._raw[i - self._base] = g
        self._sol = {}  # solved in the old layout: the frame due now is solved again (push)
        self.stats.scale = s

    def _solve(self, t: int, b: int, final: bool = False) -> None:
        """Refine the window [t−k, b] with its k = min(context, t) emitted frames pinned; ``final``: every
        frame up to b is emitted from this solve (the end of the stream)."""
        c0, w0 = time.thread_time(), time.perf_counter()
        if self._scale is None:
            self._calibrate(b)
        k = min(self.context, t)
        a = t - k
        seq = self._window_seq(a, b, k)
        cached, self._calib_cues = self._calib_cues, None
        cues = cached[1] if cached is not None and a == 0 and cached[0] == b else self._window_cues(a, b)
        warm = self._warm_start(a, b, t)
        # camera_refine off: a window's camera corrections would not carry over to the pinned
        # context frames of the next window (solved with the corrected camera, held with the raw one)
        # a warm-started window starts near its optimum: its LM stops at a relative decrease of
        # window_ftol (benchmarks/streaming.py --window-ftol)
        sc = self.config.solver
        lm = replace(sc.lm, ftol=max(sc.lm.ftol, self.window_ftol))
        ik_end = t + self.hop + IK_MARGIN  # frames the contact IK solves: [a, ik_end)
        cfg = replace(
            self.config,
            streaming=StreamingConfig(fixed_frames=k, warm_start=warm, ik_ftol=max(1e-6, self.window_ftol),
                                      report_energies=False,
                                      ik_frames=None if final or ik_end > b else ik_end - a),
            scale=replace(self.config.scale, calibration=False),
            camera=replace(self.config.camera, smoothing=0.0, refine="off"),
            progress=False,
            solver=replace(sc, lm=lm),
        )
        res = refine(seq, self.body, cues, cfg)
        rs = res.sequence
        self._sol = {
            i: {key: np.asarray(getattr(rs, key))[i - a].astype(np.float64) for key in FRAME_KEYS}
            for i in range(t, b + 1)
        }
        self.stats.solves += 1
        self.stats.seams.append(t)
        self.stats.window_frames.append(b - a + 1)
        self.stats.lm_steps.append(int((res.solver or {}).get("iters", 0)))
        self.stats.solve_cpu_s.append(time.thread_time() - c0)
        self.stats.solve_wall_s.append(time.perf_counter() - w0)


# ---------------------------------------------------------------------------------------
# replaying a whole sequence (``refine --stream``, benchmarks, tests)
# ---------------------------------------------------------------------------------------


__all__ = ["StreamingRefiner", "StreamStats", "default_stream_config", "default_hop", "WINDOW_FTOL"]
