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

The system ``(H + μI) δ = −g`` (g = JᵀWr, half the energy gradient) is assembled (:mod:`.gn_terms`) in float64 and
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
from .banded import Damping, damped_step, make_factor, pin_frames
from .body_halves import body_forward
from .energy import CueTensors, EnergyWeights, total_energy
from .gn_terms import gn_system
from .lm_memo import EnergyMemo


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
