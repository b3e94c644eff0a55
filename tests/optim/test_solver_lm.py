"""The converged solver (optim/solver_lm.py): Jacobians, the Gauss–Newton model, the banded solves, a known optimum."""
import numpy as np
import pytest
import torch

from htd_refine.body.base import BodyModel, BodyOutput
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.conventions import SMPL_PARENTS
from htd_refine.optim import RefineConfig, SolverConfig, refine
from htd_refine.optim.banded import solve_damped
from htd_refine.optim.energy import CueTensors, EnergyWeights
from htd_refine.optim.jacobian import point_jacobians
from htd_refine.optim.solver_lm import LMSettings, Problem, gn_system, lm_solve
from tests.helpers.solver import _problem
from tests.helpers.walks import exact_cues, make_walk


@pytest.mark.parametrize("family,D", [("smpl", 69), ("smplx", 63)])
def test_analytic_jacobian_matches_torch_func(family, D):
    body = SkeletonBody(family).double()
    g = torch.Generator().manual_seed(0)
    x = torch.randn(12, D + 6, dtype=torch.float64, generator=g) * 0.5
    x[:3] = 0.0  # zero rotations: the series branch of the left Jacobian
    x[3:5, :D] = 1e-5
    betas = torch.randn(body.num_betas, dtype=torch.float64, generator=g) if body.num_betas else None
    P1, A1 = point_jacobians(body, x, D, betas, "analytic")
    P2, A2 = point_jacobians(body, x, D, betas, "func")
    assert A1.shape == (12, 17 + 24 + 4, 3, D + 6)
    assert torch.allclose(P1, P2, atol=1e-12)
    assert torch.allclose(A1, A2, atol=1e-9)


@pytest.mark.parametrize("jerk", ["all", "coco17", "all+coco17"])
def test_model_energy_and_gradient_match_autograd(jerk):
    prob = _problem()
    prob.jerk = jerk
    x = prob.x_init + 0.01 * torch.randn_like(prob.x_init)
    E, g, Hb = gn_system(prob, x, chunk=7)  # chunks that split the stencils
    xr = x.clone().requires_grad_(True)
    Et, _ = prob.energy(xr)
    Et.backward()
    assert float(E) == pytest.approx(float(Et.detach()), rel=1e-12)
    assert torch.allclose(2 * g, xr.grad, rtol=1e-9, atol=1e-9 * float(xr.grad.abs().max()))
    assert torch.equal(Hb[-1, 1:], torch.zeros_like(Hb[-1, 1:]))  # nothing past the last frame


def _dense(Hb):
    T, _, n, _ = Hb.shape
    H = torch.zeros(T * n, T * n, dtype=Hb.dtype)
    for t in range(T):
        for d in range(4):
            if t + d < T:
                H[t * n:(t + 1) * n, (t + d) * n:(t + d + 1) * n] = Hb[t, d]
                if d:
                    H[(t + d) * n:(t + d + 1) * n, t * n:(t + 1) * n] = Hb[t, d].T
    return H


@pytest.mark.parametrize("T", [4, 7, 11])
def test_banded_solvers_match_dense(T):
    prob = _problem(T)
    _, g, Hb = gn_system(prob, prob.x_init)
    n = Hb.shape[-1]
    H = _dense(Hb) + 0.3 * torch.eye(T * n, dtype=torch.float64)
    ref = torch.linalg.solve(H, g.reshape(-1)).reshape(T, n)
    for method in ("banded", "blocktri"):
        got = solve_damped(Hb, 0.3, g, method)
        assert torch.allclose(got, ref, rtol=1e-8, atol=1e-10 * float(ref.abs().max())), method


class PointBody(BodyModel):
    """A test body whose points all translate with τ and ignore rotations: every term is quadratic in τ."""

    def __init__(self):
        super().__init__()
        g = torch.Generator().manual_seed(3)
        self.register_buffer("offsets", torch.randn(45, 3, generator=g, dtype=torch.float64) * 0.3)
        self.parents = SMPL_PARENTS

    def forward(self, global_orient, body_pose, transl, betas=None):
        T = transl.shape[0]
        pts = transl[:, None] + self.offsets + 0.0 * (global_orient.sum() + body_pose.sum())
        rot = torch.eye(3, dtype=transl.dtype).expand(T, 24, 3, 3)
        return BodyOutput(joints=pts[:, 17:41], coco17=pts[:, :17], feet=pts[:, 41:], rotmats=rot)

    def rest_joints(self, betas=None):
        return self.offsets[17:41]


def test_reaches_closed_form_optimum_when_the_energy_is_quadratic_in_tau():
    """E_V + E_A + E_jerk + E_reg on a body that only translates: the optimum solves one linear system."""
    T, fps = 16, 30.0
    gen = torch.Generator().manual_seed(1)
    f64 = dict(dtype=torch.float64)
    v = torch.randn(T, 3, generator=gen, **f64)  # m/s, the same for every joint
    a = torch.randn(T, 3, generator=gen, **f64) * 5  # m/s²
    x0 = torch.randn(T, 75, generator=gen, **f64) * 0.1
    w = EnergyWeights(kp2d=0.0)
    prob = Problem(PointBody(), 69, None, x0, torch.eye(3, **f64).expand(T, 3, 3), torch.zeros(T, 3, **f64),
                   torch.eye(3, **f64), fps,
                   CueTensors(vel=v[:, None].expand(T, 17, 3), acc=a[:, None].expand(T, 17, 3)), w, "all")

    def diff(k):  # k-th forward difference operator (T−k, T)
        Dm = torch.eye(T, **f64)
        for _ in range(k):
            Dm = Dm[1:] - Dm[:-1]
        return Dm

    D1, D2, D3 = diff(1) * fps, diff(2) * fps**2, diff(3)
    lr, lv, la, lj = w.reg / T, w.vel / (T - 1), w.acc / (T - 2), w.jerk / (T - 3)
    # Σ over the points of each term (17 COCO for V/A, 24 + 4 for jerk) scales it by the point count.
    A = lr * torch.eye(T, **f64) + 17 * lv * D1.T @ D1 + 17 * la * D2.T @ D2 + 28 * lj * D3.T @ D3
    b = lr * x0[:, 72:] + 17 * lv * D1.T @ v[1:] + 17 * la * D2.T @ a[1:-1]
    tau = torch.linalg.solve(A, b)
    x, info = lm_solve(prob, LMSettings(max_iters=10, ftol=1e-15, gtol=1e-10, jacobian="func"))
    assert torch.allclose(x[:, 72:], tau, atol=1e-9)
    assert torch.allclose(x[:, :72], x0[:, :72], atol=1e-12)  # rotations only feel E_reg
    assert info["iters"] <= 3  # a quadratic: one Gauss–Newton step (plus damping) reaches it


def test_refine_lm_matches_or_beats_adam_energy():
    body = SkeletonBody("smpl")
    clean = make_walk(40)
    noisy = make_walk(40, pose_noise=0.03, root_noise=0.015, orient_noise=0.02)
    cues = exact_cues(body, clean)
    lm = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(method="lm"), postproc=False, progress=False))
    adam = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(iters=300), postproc=False, progress=False))
    assert lm.final_before_postproc["total"] <= adam.final_before_postproc["total"] * (1 + 1e-4)
    assert lm.solver["stop"] in ("ftol", "gtol") and 1 <= lm.iters <= 10
    h = lm.history
    assert len(h["total"]) == lm.iters + 1 == len(h["grad_max"]) == len(h["lambda"])
    assert all(a >= b for a, b in zip(h["total"], h["total"][1:]))  # accepted steps only go down
    assert h["grad_max"][-1] < 1e-2 * h["grad_max"][0]
    assert lm.sequence.body_pose.dtype == np.float32


@pytest.mark.parametrize("family", ["smpl", "smplx"])
def test_lm_on_an_smpl_body_uses_torch_func_and_converges(tmp_path, family):
    """The SMPL family goes through the torch.func Jacobians; SMPL-X has 22 joints and a 63-wide pose."""
    from htd_refine.body.smpl import SMPLBody
    from tests.helpers.smpl_makers import synthetic_model_arrays

    arr = synthetic_model_arrays(family, num_vertices=120, num_shape=10, seed=2)
    np.savez(tmp_path / "m.npz", **arr)
    body = SMPLBody(tmp_path / "m.npz", family=family, foot_vertex_ids=(0, 1, 2, 3), face_vertex_ids=(4, 5, 6, 7, 8))
    T, D = 16, 69 if family == "smpl" else 63
    clean = make_walk(T, family=family)
    clean = clean.replace(body_pose=clean.body_pose[:, :D])
    noisy = make_walk(T, family=family, root_noise=0.01, pose_noise=0.02)
    noisy = noisy.replace(body_pose=noisy.body_pose[:, :D])
    cues = exact_cues(body, clean)
    res = refine(noisy, body, cues, RefineConfig(solver=SolverConfig(method="lm"), postproc=True, progress=False))
    assert res.solver["stop"] in ("ftol", "gtol") and res.sequence.body_pose.shape == (T, D)
    assert res.final_before_postproc["total"] < 0.2 * res.initial["total"]
    # at the optimum: the gradient (autograd, float64) is small against the initial one
    assert res.history["grad_max"][-1] < 1e-3 * res.history["grad_max"][0]


def test_jerk_rows_are_a_view_for_consecutive_points_and_equal_the_indexed_rows():
    from htd_refine.optim.gn_terms import _rows

    A = torch.randn(5, 45, 3, 7, dtype=torch.float64)
    cases = ((list(range(17, 45)), True), (list(range(17)), True), (list(range(17, 45)) + list(range(17)), False))
    for idx, view in cases:
        i = torch.tensor(idx)
        R = _rows(A, i)
        assert torch.equal(R, A[:, i])
        assert (R.data_ptr() == A[:, idx[0]].data_ptr() and R._base is A) == view
        assert torch.equal(R.reshape(5, -1, 7), A[:, i].reshape(5, -1, 7))
