"""A converged solver for the refinement energy: banded Gauss–Newton with Levenberg–Marquardt damping.

Why it is fast. Every term of :func:`~htd_refine.optim.energy.total_energy` is a sum of squared
residuals that depend on one frame's points (E_K, E_reg) or on a short window of frames
(E_V: 2, E_A: 3, E_jerk: 4), and frame t's points depend only on frame t's parameters
``x_t = [θ_t, Γ_t, τ_t]`` (n = D + 6 = 75 for a 69-wide ``body_pose``). So with the per-frame
point Jacobians ``A_t = ∂P_t/∂x_t`` (:mod:`htd_refine.optim.jacobian`) the Gauss–Newton matrix
``H = JᵀWJ`` is block-banded, n×n blocks with a block half-bandwidth of 3:

* camera terms (E_V, E_A): rows ``C_t = R_t A_t`` (COCO-17 in camera t),
  ``H_{t,t+d} += C_tᵀ diag(m_{t,d}) C_{t+d}`` with the per-joint weights ``m`` summed over the
  finite-difference stencils that cover frames t and t+d (confidences included);
* E_K: ``H_tt += Π_tᵀ diag(w) Π_t`` with ``Π_t = ∂π/∂X_c · C_t`` (f_ref / f_t scaled);
* E_jerk: ``H_{t,t+d} += m_{t,d} B_tᵀ B_{t+d}``, B_t the world Jacobian of the jerk points;
* E_reg: ``H_tt += λ_reg / T · I``, which makes H positive definite whatever the cues.

The system ``(H + μI) δ = −g`` (g = JᵀWr, half the energy gradient) is assembled in float64 and
solved with a banded Cholesky (:mod:`.banded`, shared with the contact IK of :mod:`.ik_gn`): LAPACK's
``pbtrf`` via :func:`scipy.linalg.cholesky_banded` on
the CPU, or a block-tridiagonal Cholesky in torch (3-frame super-blocks) on any device.
Cost per iteration ∝ T: Jacobians, assembly ≈ T·n²·(rows·offsets), factorisation ≈ T·n·(4n)².

Damping (Nielsen's rule): μ starts at ``mu0 · mean(diag H)``; a step is accepted only if the
true energy (:func:`total_energy` through the body, not the model) goes down; the gain ratio
ρ = actual / predicted decrease sets ``μ ← μ·max(1/3, 1 − (2ρ − 1)³)`` after a success and
``μ ← μ·ν, ν ← 2ν`` after a failure. Stop when an accepted step lowers the energy by less than
``ftol`` (relative), when ``‖∇E‖∞ < gtol``, or after ``max_iters`` Jacobian evaluations.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Optional

import torch

from ..core.progress import Progress
from .band_sparse import groups_for
from .banded import (
    Damping,
    add_jt,
    band_products,
    damped_step,
    diag_products,
    make_factor,
    pin_frames,
    scalar_band_products,
    stencil,
    zeros_buffer,
)
from .body_halves import body_forward
from .energy import REF_FOCAL_PX, CueTensors, EnergyWeights, total_energy
from .gn_halves import assemble
from .jacobian import point_jacobians, point_support
from .lm_memo import EnergyMemo

#: frames per chunk of the Jacobian / assembly pass (bounds the peak memory; ≈ 110 MB per 1,000 frames of float64)
CHUNK_FRAMES = 1000
MIN_DEPTH = 1e-3  # m, as htd_refine.conventions.project


@dataclass
class LMSettings:
    """Stopping and damping of :func:`lm_solve` (see the module docstring)."""

    max_iters: int = 25  # full (Jacobian + factorisation) iterations
    ftol: float = 1e-6  # stop when an accepted step lowers E by less than this fraction
    gtol: float = 1e-7  # stop when max |∂E/∂x| is below this
    mu0: float = 1e-5  # initial damping, relative to mean(diag H)
    max_rejects: int = 12  # consecutive rejected steps before giving up
    chord_steps: int = 4  # steps reusing a factorisation after each full iteration (0 = plain LM)
    chord_below: float = 0.5  # ... only once a full step lowered E by less than this fraction
    #: "blocktri" (default): block-tridiagonal Cholesky, any device, torch's threads (on the CPU through
    #: SciPy's BLAS/LAPACK, optim/blocktri_cpu.py; elsewhere in torch);
    #: "banded": LAPACK pbtrf through SciPy (CPU; uses OpenBLAS's own thread count)
    linear_solver: str = "blocktri"
    jacobian: str = "auto"  # "auto", "analytic" (SkeletonBody), "func" (torch.func)
    #: precision of the Gauss–Newton matrix and its factorisation; the residuals, the gradient
    #: and every energy that decides a step are float64 whatever this is
    matrix_dtype: str = "float32"
    #: intra-op threads while solving (None: torch's setting); 1 because the solve is many small
    #: ops in sequence, which more threads slow down on a shared CPU (see :class:`_one_thread`)
    threads: Optional[int] = 1

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class Problem:
    """The energy of :func:`~htd_refine.optim.refine.refine` over flat per-frame parameters.

    x (T, n) = ``[body_pose (D), global_orient (3), transl (3)]`` in world space; all tensors
    float64 on one device. ``jerk`` selects the points E_jerk is taken on
    (:data:`~htd_refine.optim.energy.JERK_POINT_SETS`).

    ``cam_weight > 0`` adds per-frame camera corrections (joint camera refinement of a camera
    recovered from roots): x grows by 3 columns ``ε_t`` (m, in camera t's frame), the camera
    becomes ``t_w2c + ε_t`` (camera-space points ``R_t P + t_t + ε_t``) and the energy gains
    ``cam_weight / T · Σ_t ‖ε_t‖²``. ε enters no world term, so the frame-to-frame shake that the
    camera-space cues hold but the camera lacks goes into ε (which costs ``cam_weight``) instead of
    the world motion (which costs E_jerk); x_init's ε columns are the prior's centre (zeros).
    """

    body: object
    D: int
    betas: Optional[torch.Tensor]
    x_init: torch.Tensor
    R_w2c: torch.Tensor
    t_w2c: torch.Tensor
    K: torch.Tensor
    fps: float
    cues: CueTensors
    weights: EnergyWeights
    jerk: str = "all"
    #: streaming: the first ``fixed_frames`` frames are constants (zero step); ``x_start``: where
    #: the iterations start (warm start; None = ``x_init``, which the prior term keeps anchoring)
    fixed_frames: int = 0
    x_start: Optional[torch.Tensor] = None
    #: weight of the camera-correction prior; 0 = no camera columns (see the class docstring)
    cam_weight: float = 0.0
    #: its weight on ε's depth component (camera z); None = ``cam_weight``
    cam_weight_depth: Optional[float] = None
    #: the soft contact term (:class:`~htd_refine.optim.energy_contact.ContactTerm`; None = off)
    contact: Optional[object] = None
    reg_cols: Optional[torch.Tensor] = None  #: E_reg's per-column factors (n_body,) (round 11's trial; None = 1)

    @property
    def T(self) -> int:
        return self.x_init.shape[0]

    @property
    def n_body(self) -> int:
        return self.D + 6

    def split(self, x: torch.Tensor) -> dict:
        D = self.D
        return {"body_pose": x[:, :D], "global_orient": x[:, D:D + 3], "transl": x[:, D + 3:D + 6]}

    def camera_correction(self, x: torch.Tensor) -> Optional[torch.Tensor]:
        """ε (T,3) of x (m, camera frame), or None without camera columns."""
        return x[:, self.n_body:self.n_body + 3] if self.cam_weight > 0 else None

    def t_eff(self, x: torch.Tensor) -> torch.Tensor:
        """The camera translation the camera-space terms see at x (``t_w2c + ε``)."""
        eps = self.camera_correction(x)
        return self.t_w2c if eps is None else self.t_w2c + eps

    def energy(self, x: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """The true energy (through the body), (total, terms)."""
        from .energy import jerk_points

        p = self.split(x)
        o = body_forward(self.body, p["global_orient"], p["body_pose"], p["transl"], self.betas)  # two halves
        r = None if self.reg_cols is None else self.reg_cols.sqrt()  # E_reg of √w·x against √w·x̆: exactly
        p_reg = p if r is None else self.split(x[:, :self.n_body] * r)
        x_reg = self.x_init if r is None else self.x_init[:, :self.n_body] * r
        total, terms = total_energy(o.coco17, p_reg, self.split(x_reg), self.R_w2c, self.t_eff(x), self.K, self.fps,
                                    self.cues, self.weights, jerk_world=jerk_points(o, self.jerk))
        if self.contact is not None:
            from .energy_contact import contact_energy

            tc, cterms = contact_energy(self.contact, o.feet, self.fps)
            total = total + tc
            terms.update(cterms)
        eps = self.camera_correction(x)
        if eps is not None:
            terms["cam"] = (eps * eps).sum() / self.T
            total = total + ((self.cam_weights() * eps * eps).sum() / self.T)
        return total, terms

    def cam_weights(self) -> torch.Tensor:
        """Prior weights (3,) of ε's x, y, z (camera frame)."""
        wz = self.cam_weight if self.cam_weight_depth is None else self.cam_weight_depth
        return self.x_init.new_tensor([self.cam_weight, self.cam_weight, wz])

    def system(self, x: torch.Tensor, jacobian: str = "auto", matrix_dtype=None):
        """(E, g, Hb) of :func:`gn_system`; every problem :func:`lm_solve` takes has this and ``energy``."""
        return gn_system(self, x, jacobian=jacobian, matrix_dtype=matrix_dtype)

    def jerk_index(self, J: int) -> torch.Tensor:
        coco, joints, feet = list(range(17)), list(range(17, 17 + J)), list(range(17 + J, 21 + J))
        idx = {"all": joints + feet, "all+coco17": joints + feet + coco, "coco17": coco}[self.jerk]
        return torch.tensor(idx, device=self.x_init.device)


# ---------------------------------------------------------------------------------------
# Gauss–Newton system
# ---------------------------------------------------------------------------------------
def gn_system(prob: Problem, x: torch.Tensor, chunk: int = CHUNK_FRAMES, jacobian: str = "auto",
              matrix_dtype: Optional[torch.dtype] = None):
    """(E, g, Hb) at x: energy from the residuals (equals :meth:`Problem.energy`), g = JᵀWr (T,n)
    (half the gradient), Hb (T,4,n,n) with ``Hb[t,d] = H_{t,t+d}`` (zero past the end).

    E and g are computed in x's dtype; the matrix products (most of the cost) in
    ``matrix_dtype`` (default: x's). Frames are processed in chunks of ``chunk`` (peak memory);
    each term adds to E in the same order whatever the chunking.
    """
    mdt = matrix_dtype or x.dtype
    T, n = x.shape
    w, c = prob.weights, prob.cues
    g = x.new_zeros(T, n)
    Hb = zeros_buffer(prob, "_Hb", (T, 4, n, n), mdt, x.device)
    E = x.new_zeros(())
    use_v = c.vel is not None and bool(w.vel)
    use_a = c.acc is not None and bool(w.acc)
    use_k = c.kp2d is not None and bool(w.kp2d)
    use_j = bool(w.jerk)
    nb = prob.n_body
    sup = point_support(prob.body, prob.D, jacobian, x.device)  # A's zero structure (None: dense products)

    def add(s, e, E, g, Hb):
        f = min(T, e + 3)  # residuals starting in [s, e) reach up to frame e+2
        P, A = point_jacobians(prob.body, x[s:f, :nb], prob.D, prob.betas, jacobian)
        if n > nb:  # camera columns: no world point depends on them
            A = torch.cat((A, A.new_zeros(*A.shape[:-1], n - nb)), -1)
        if use_v or use_a or use_k:
            Xc, C = _camera_points(prob, x, s, f, P, A)
        if use_v or use_a:
            E = _camera_differences(prob, x, E, g, Hb, s, e, Xc, C, use_v, use_a, support=sup)
        if use_k:
            E = _keypoint_term(prob, x, E, g, Hb, s, e, Xc, C, support=sup)
        if use_j and T > 3:
            E = _jerk_term(prob, x, E, g, Hb, s, e, P, A, support=sup)
        if prob.contact is not None:
            from .energy_contact import add_contact_system

            E = add_contact_system(prob.contact, x, E, g, Hb, s, e, P, A, prob.fps)
        return E

    E = assemble(T, chunk, add, E, g, Hb)  # the chunks in turn, or two halves in two threads (gn_halves)
    return _priors(prob, x, E, g, Hb)


def _camera_points(prob: Problem, x: torch.Tensor, s: int, f: int, P: torch.Tensor, A: torch.Tensor):
    """COCO-17 in camera t (Xc (F,17,3), m) and their Jacobians C (F,17,3,n) for frames s..f−1."""
    n, nb = x.shape[1], prob.n_body
    R, tt = prob.R_w2c[s:f], prob.t_eff(x)[s:f]
    Xc = torch.einsum("tij,tnj->tni", R, P[:, :17]) + tt[:, None]
    C = torch.einsum("tij,tnjk->tnik", R, A[:, :17])  # (F,17,3,n)
    if n > nb:  # ∂(R P + t + ε)/∂ε = I
        C[..., nb:nb + 3] = torch.eye(3, dtype=x.dtype, device=x.device)
    return Xc, C


def _camera_differences(prob: Problem, x, E, g, Hb, s: int, e: int, Xc, C, use_v: bool, use_a: bool, support=None):
    """E_V and E_A (camera-space velocity / acceleration of COCO-17) of the chunk's residuals; returns E."""
    T, n = x.shape
    w, c = prob.weights, prob.cues
    F = Xc.shape[0]
    Y = Xc.reshape(F, 51)
    M = x.new_zeros(F, 4, 51)
    adj = x.new_zeros(F, 51)
    if use_v:  # residual u = 1..T−1 on frames (u−1, u); local starts s..e−1 (≤ T−2)
        u_hi = min(e, T - 1)
        if u_hi > s:
            fps = prob.fps
            res = (Y[1:u_hi - s + 1] - Y[:u_hi - s]) * fps - c.vel[s + 1:u_hi + 1].reshape(-1, 51)
            cw = None if c.vel_conf is None else c.vel_conf[s + 1:u_hi + 1].repeat_interleave(3, -1)
            wt = (w.vel / (T - 1)) * (torch.ones_like(res) if cw is None else cw)
            E = E + stencil(M, adj, 0, (-fps, fps), wt, res)
    if use_a:  # residual u = 1..T−2 on frames (u−1, u, u+1); starts s..min(e, T−2)−1
        u_hi = min(e, T - 2)
        if u_hi > s:
            f2 = prob.fps ** 2
            U = u_hi - s
            res = (Y[2:U + 2] - 2 * Y[1:U + 1] + Y[:U]) * f2 - c.acc[s + 1:u_hi + 1].reshape(-1, 51)
            cw = None if c.acc_conf is None else c.acc_conf[s + 1:u_hi + 1].repeat_interleave(3, -1)
            wt = (w.acc / (T - 2)) * (torch.ones_like(res) if cw is None else cw)
            E = E + stencil(M, adj, 0, (f2, -2 * f2, f2), wt, res)
    Cf = C.reshape(F, 51, n)
    band_products(Hb, s, Cf, M, 3, groups=groups_for(support, range(17), 3, n))
    add_jt(g, s, Cf, adj)
    return E


def _keypoint_term(prob: Problem, x, E, g, Hb, s: int, e: int, Xc, C, support=None):
    """E_K (reprojection of COCO-17, f_ref / f_t scaled px) of frames s..e−1; returns E."""
    T, n = x.shape
    w, c = prob.weights, prob.cues
    dt, dev = x.dtype, x.device
    K = prob.K.expand(T, 3, 3) if prob.K.dim() == 2 else prob.K
    Fk = e - s
    Z = Xc[:Fk, :, 2]
    z = Z.clamp(min=MIN_DEPTH)
    live = (Z >= MIN_DEPTH).to(dt)
    fx, fy, cx, cy = K[s:e, 0, 0, None], K[s:e, 1, 1, None], K[s:e, 0, 2, None], K[s:e, 1, 2, None]
    sc = (REF_FOCAL_PX / (0.5 * (K[s:e, 0, 0] + K[s:e, 1, 1])))[:, None]
    X, Yy = Xc[:Fk, :, 0], Xc[:Fk, :, 1]
    res = torch.stack(((X / z * fx + cx - c.kp2d[s:e, :, 0]) * sc, (Yy / z * fy + cy - c.kp2d[s:e, :, 1]) * sc), -1)
    dpi = x.new_zeros(Fk, 17, 2, 3)
    dpi[:, :, 0, 0] = fx / z * sc
    dpi[:, :, 0, 2] = -fx * X / z**2 * sc * live
    dpi[:, :, 1, 1] = fy / z * sc
    dpi[:, :, 1, 2] = -fy * Yy / z**2 * sc * live
    Pi = (dpi @ C[:Fk]).reshape(Fk, 34, n)
    cw = None if c.kp2d_conf is None else c.kp2d_conf[s:e].repeat_interleave(2, -1)
    wt = (w.kp2d / T) * (torch.ones(Fk, 34, dtype=dt, device=dev) if cw is None else cw)
    r2 = res.reshape(Fk, 34)
    E = E + (wt * r2 * r2).sum()
    add_jt(g, s, Pi, wt * r2)
    diag_products(Hb, s, Pi, wt, groups=groups_for(support, range(17), 2, n))
    return E


def _rows(X: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``X[:, idx]`` (points on dim 1); a view where idx is a run of consecutive points (the default jerk set,
    the skeleton joints and feet): the same values without copying 50 MB of Jacobian per 1,000 frames."""
    i0, k = int(idx[0]), idx.numel()
    if bool((idx == torch.arange(i0, i0 + k, device=idx.device)).all()):
        return X[:, i0:i0 + k]
    return X[:, idx]


def _jerk_term(prob: Problem, x, E, g, Hb, s: int, e: int, P, A, support=None):
    """E_jerk (third difference of the world points) of residuals u = s..min(e, T−3)−1 on frames u..u+3; returns E."""
    T, n = x.shape
    F = P.shape[0]
    idx = prob.jerk_index(P.shape[1] - 21)
    B, Yj = _rows(A, idx).reshape(F, -1, n), _rows(P, idx).reshape(F, -1)
    u_hi = min(e, T - 3)
    if u_hi > s:
        U = u_hi - s
        res = Yj[3:U + 3] - 3 * Yj[2:U + 2] + 3 * Yj[1:U + 1] - Yj[:U]
        M = x.new_zeros(F, 4, 1)
        adj = x.new_zeros(F, Yj.shape[1])
        wt = x.new_full((U, 1), prob.weights.jerk / (T - 3))
        E = E + stencil(M, adj, 0, (-1.0, 3.0, -3.0, 1.0), wt, res)
        scalar_band_products(Hb, s, B, M, groups=groups_for(support, idx.tolist(), 3, n, extra=False))
        add_jt(g, s, B, adj)
    return E


def _priors(prob: Problem, x, E, g, Hb):
    """E_reg (the pull to x_init) and the camera-correction prior, which make H positive definite; (E, g, Hb)."""
    T = x.shape[0]
    n, nb = x.shape[1], prob.n_body
    mdt, dt, dev = Hb.dtype, x.dtype, x.device
    w = prob.weights
    if w.reg:
        wr = w.reg / T
        dx = x[:, :nb] - prob.x_init[:, :nb]
        if prob.reg_cols is None:
            E = E + wr * (dx * dx).sum()
            g[:, :nb] += wr * dx
            Hb[:, 0, :nb, :nb] += wr * torch.eye(nb, dtype=mdt, device=dev)
        else:  # per-column factors (issue 21 round 11's trial, :mod:`.reg_target`)
            wv = wr * prob.reg_cols.to(dt)
            E, g[:, :nb] = E + (wv * dx * dx).sum(), g[:, :nb] + wv * dx
            Hb[:, 0, :nb, :nb] += torch.diag(wv).to(mdt)
    if n > nb:  # camera-correction prior (ε's centre is zero)
        wc = prob.cam_weights().to(dt) / T
        eps = x[:, nb:]
        E = E + (wc * eps * eps).sum()
        g[:, nb:] += wc * eps
        Hb[:, 0, nb:, nb:] += torch.diag(wc).to(mdt)
    return E, g, Hb


class _one_thread:
    """Run a block with ``threads`` intra-op threads (None: leave torch's setting).

    The solver is thousands of small ops in sequence (225×225 blocks, per-chunk products): with
    more intra-op threads each op synchronises them, which measured 10× slower on the shared
    2-core machine (300 frames: 1.2 s with 1 thread, 12.9 s with 2, load ≈ 2)."""

    def __init__(self, threads: Optional[int] = 1):
        self.threads = threads

    def __enter__(self):
        self.n = torch.get_num_threads()
        if self.threads is not None and self.threads != self.n:
            torch.set_num_threads(self.threads)

    def __exit__(self, *exc):
        if self.threads is not None and self.threads != self.n:
            torch.set_num_threads(self.n)


# ---------------------------------------------------------------------------------------
# The LM loop
# ---------------------------------------------------------------------------------------
def lm_solve(prob: Problem, settings: LMSettings = LMSettings(), progress: bool = False,
             on_accept: Optional[Callable[[torch.Tensor], None]] = None,
             memo: Optional[EnergyMemo] = None) -> tuple[torch.Tensor, dict]:
    """See :func:`_lm_solve`; runs with ``settings.threads`` intra-op threads. ``memo``: the
    :class:`~.lm_memo.EnergyMemo` of the trial points (pass one to read the last point's terms or
    gradient afterwards without another forward pass)."""
    memo = memo if memo is not None else EnergyMemo(prob, settings.chord_steps > 0)
    with _one_thread(settings.threads):
        return _lm_solve(prob, settings, progress, on_accept, memo)


class _Accepted:
    """The record of accepted steps: history rows, the progress bar, the ``on_accept`` callback."""

    def __init__(self, bar: Progress, damping: Damping, on_accept):
        self.hist: list[dict] = []
        self.bar, self.damping, self.on_accept = bar, damping, on_accept

    def __call__(self, x_new, E_new, gmax, kind, rejects, t_it):
        mu = self.damping.mu  # the damping after this step's update
        self.hist.append({"energy": E_new, "grad_max": gmax, "mu": mu, "kind": kind, "rejected": rejects,
                          "seconds": time.perf_counter() - t_it})
        self.bar.update(len(self.hist), {"E": E_new, "|g|": gmax, "lambda": mu})
        if self.on_accept is not None:
            self.on_accept(x_new)


def _lm_solve(prob: Problem, settings: LMSettings, progress: bool,
              on_accept: Optional[Callable[[torch.Tensor], None]], memo: EnergyMemo) -> tuple[torch.Tensor, dict]:
    """Minimise ``prob.energy`` from ``prob.x_init``; returns (x (T,n), info).

    Each *full* iteration builds the Gauss–Newton system at x, factors ``H + μI`` and takes
    the damped step (refactoring with a larger μ after a rejected step). It is followed by up
    to ``chord_steps`` *chord* steps (:func:`_chord_steps`). Stops when the predicted decrease of the
    next step, or the decrease of an accepted step, is below ``ftol·E`` (relative), when
    ``‖∂E/∂x‖∞ < gtol``, or after ``max_iters`` full iterations.

    info: ``history`` (one dict per accepted step: energy after it, ‖∂E/∂x‖∞ before it, μ,
    ``kind`` full|chord, rejected trial steps, seconds), ``iters`` (accepted steps),
    ``full_iters`` (factorisations' iterations), ``stop`` ("ftol", "gtol", "max_iters",
    "no_decrease"), ``energy_initial`` / ``energy_final``. ``on_accept(x)`` is called with
    every accepted state.
    """
    x = (prob.x_init if prob.x_start is None else prob.x_start).clone()
    E = memo.value(x, graph=False)
    E0 = E
    stop = "max_iters"
    damping = Damping(settings.mu0)
    bar = Progress(progress, settings.max_iters, f"refine (lm) {prob.T} frames")
    accept = _Accepted(bar, damping, on_accept)
    t0 = time.perf_counter()
    full = 0
    fac = None
    while full < settings.max_iters:
        full += 1
        t_it = time.perf_counter()
        memo.forget()  # no autograd graph alive beside the Jacobians, nor a factor make_factor does not recycle:
        reuse, fac = (fac if getattr(fac, "recyclable", False) else None), None  # (issue 22: BlockTriFactor.recyclable)
        _, g, Hb = prob.system(x, jacobian=settings.jacobian, matrix_dtype=getattr(torch, settings.matrix_dtype))
        if prob.fixed_frames:  # pinned frames: identity rows, no coupling, zero gradient -> zero step
            pin_frames(g, Hb, prob.fixed_frames)
        gmax = 2.0 * float(g.abs().max())  # ∂E/∂x = 2 JᵀWr
        if gmax < settings.gtol:
            stop = "gtol"
            break
        damping.start(Hb)
        fac = make_factor(Hb, settings.linear_solver, reuse=reuse)
        del Hb, reuse
        x_new, E_new, rejects = damped_step(fac, g, x, E, memo.value, damping, settings.max_rejects)
        if rejects >= settings.max_rejects:
            stop = "no_decrease"
            break
        rel = (E - E_new) / max(abs(E), 1e-300)
        x, E = x_new, E_new
        accept(x, E, gmax, "full", rejects, t_it)
        if rel < settings.ftol:
            stop = "ftol"
            break
        x, E, chord_stop = _chord_steps(prob, settings, fac, damping, x, E, rel, accept, memo)
        if chord_stop:
            stop = chord_stop
            break
    bar.close()
    info = {"history": accept.hist, "iters": len(accept.hist), "full_iters": full, "stop": stop,
            "energy_initial": E0, "energy_final": E, "seconds": time.perf_counter() - t0}
    return x, info


def _chord_steps(prob, settings: LMSettings, fac, damping: Damping, x, E: float, rel: float, accept,
                 memo: EnergyMemo):
    """Up to ``chord_steps`` steps that reuse the last factorisation (and μ) with the exact gradient at the
    new x (one forward + backward of the body, no new Jacobian or factorisation); a step is kept only if
    the true energy goes down. Returns (x, E, stop reason or None to go on with a full iteration)."""
    # Far from the optimum (a large relative decrease) the Jacobian changes too much for
    # the old factorisation to be a good model: go straight to the next full iteration.
    for _ in range(settings.chord_steps if rel < settings.chord_below else 0):
        t_it = time.perf_counter()
        gh = 0.5 * memo.grad(x)  # from the forward pass that accepted x (bit-identical to lm_memo.true_grad)
        if prob.fixed_frames:
            gh[:prob.fixed_frames] = 0
        gmax = 2.0 * float(gh.abs().max())
        if gmax < settings.gtol:
            return x, E, "gtol"
        delta = fac.solve(-gh.to(fac.dtype)).to(x.dtype)
        pred = damping.predicted(gh, delta)
        if pred < settings.ftol * abs(E):
            return x, E, "ftol"
        x_new = x + delta
        E_new = memo.value(x_new)
        if not (math.isfinite(E_new) and E_new < E):
            break  # the old model no longer fits: a full iteration
        rel = (E - E_new) / max(abs(E), 1e-300)
        x, E = x_new, E_new
        accept(x, E, gmax, "chord", 0, t_it)
        if rel < settings.ftol:
            return x, E, "ftol"
    return x, E, None
