"""The paper's Adam loop (Sec. 3.3, supp. D) of :func:`~htd_refine.optim.refine.refine`
(``solver.method="adam"``): learning rate 1e-3, linear warm-up over the first 10 iterations,
×0.1 at iteration 1,000 of 1,500 (:meth:`~htd_refine.optim.config.SolverConfig.lr_at`)."""
from __future__ import annotations

import torch

from ..core.progress import Progress
from .preprocess import PARAMS, Stage


def solve_adam(st: Stage):
    """(params, history rows, solver info (empty), camera corrections ε (T,3) or None); ``st.params`` are
    optimised in place. With ``st.refine_cam`` the per-frame camera corrections ε are parameters too,
    under the prior ``λ/T Σ ‖ε_t‖²`` (λ per axis, :class:`~htd_refine.optim.config.CameraConfig`)."""
    config, sc, T = st.config, st.config.solver, st.T
    params, names, nfix = st.params, st.names, st.nfix
    cam_weight = st.cam_weight
    cam_p = [torch.zeros(T, 3, dtype=st.dtype, device=st.device, requires_grad=True)] if st.refine_cam else []
    depth_w = config.camera.refine_depth_weight
    wz = cam_weight if depth_w is None else float(depth_w)
    cam_w = torch.tensor([cam_weight, cam_weight, wz], dtype=st.dtype, device=st.device)

    def objective(p):
        if not cam_p:
            return st.evaluate(p)
        total, terms = st.evaluate(p, t_w2c=st.t_w2c + cam_p[0])
        terms = {**terms, "cam": cam_p[0].square().sum() / T}
        return total + (cam_w * cam_p[0].square()).sum() / T, terms

    hist: list[torch.Tensor] = []
    opt = torch.optim.Adam([params[k] for k in PARAMS] + cam_p, lr=sc.lr_at(0))
    bar = Progress(config.progress, sc.iters, f"refine (adam) {T} frames")
    for it in range(sc.iters):
        lr = sc.lr_at(it)
        for g in opt.param_groups:
            g["lr"] = lr
        opt.zero_grad(set_to_none=True)
        total, terms = objective(params)
        total.backward()
        if nfix:  # zero gradient from the start: Adam never moves the pinned frames
            for k in PARAMS:
                params[k].grad[:nfix] = 0
            for c in cam_p:
                c.grad[:nfix] = 0
        opt.step()
        hist.append(torch.stack([total.detach()] + [terms[k].detach() for k in names]))
        bar.update(it, lambda: {k: float(v) for k, v in zip(["E"] + names, hist[-1])},
                   refresh=it % sc.log_every == 0 or it == sc.iters - 1)
    bar.close()
    return params, hist, {}, (cam_p[0].detach() if cam_p else None)
