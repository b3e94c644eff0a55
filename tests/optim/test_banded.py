"""The banded algebra shared by the LM solver and the contact IK (optim/banded.py): assembly, solves, damping."""
import numpy as np
import pytest
import torch

from htd_refine.optim.banded import (
    Damping,
    add_jt,
    band_products,
    damped_step,
    diag_products,
    make_factor,
    pin_frames,
    scalar_band_products,
    solve_damped,
    stencil,
)

F64 = torch.float64


def dense(Hb: torch.Tensor) -> torch.Tensor:
    """The symmetric (T·n)² matrix of a block band Hb (T,4,n,n), Hb[t,d] = H_{t,t+d}."""
    T, _, n, _ = Hb.shape
    H = torch.zeros(T * n, T * n, dtype=Hb.dtype)
    for t in range(T):
        for d in range(4):
            if t + d < T:
                H[t * n:(t + 1) * n, (t + d) * n:(t + d + 1) * n] = Hb[t, d]
                if d:
                    H[(t + d) * n:(t + d + 1) * n, t * n:(t + 1) * n] = Hb[t, d].T
    return H


def random_band(T=11, n=5, seed=0) -> torch.Tensor:
    """A positive definite block band: JᵀJ of residuals over 4 consecutive frames, plus the identity."""
    g = torch.Generator().manual_seed(seed)
    Hb = torch.zeros(T, 4, n, n, dtype=F64)
    for t in range(T - 3):  # one residual block per 4-frame window
        J = torch.randn(3, 4 * n, dtype=F64, generator=g)
        blk = J.T @ J
        for i in range(4):
            for d in range(4 - i):
                Hb[t + i, d] += blk[i * n:(i + 1) * n, (i + d) * n:(i + d + 1) * n]
    Hb[:, 0] += torch.eye(n, dtype=F64)
    return Hb


@pytest.mark.parametrize("method", ["banded", "blocktri"])
@pytest.mark.parametrize("T", [4, 11])  # 11: a padded last super-block of the block-tridiagonal factor
def test_banded_solve_equals_dense_solve(method, T):
    Hb = random_band(T)
    n = Hb.shape[-1]
    rhs = torch.randn(T, n, dtype=F64, generator=torch.Generator().manual_seed(1))
    mu = 0.3
    want = torch.linalg.solve(dense(Hb) + mu * torch.eye(T * n, dtype=F64), rhs.reshape(-1)).reshape(T, n)
    got = solve_damped(Hb, mu, rhs, method)
    assert torch.allclose(got, want, atol=1e-10, rtol=1e-9)
    fac = make_factor(Hb, method)  # one factorisation, two damping values
    fac.factor(2.0)
    want2 = torch.linalg.solve(dense(Hb) + 2.0 * torch.eye(T * n, dtype=F64), rhs.reshape(-1)).reshape(T, n)
    assert torch.allclose(fac.solve(rhs), want2, atol=1e-10, rtol=1e-9)


def test_stencil_and_band_products_are_jt_w_j():
    """A finite-difference term of linear points Y_t = B_t x_t: the assembled (g, H) equal JᵀWr and JᵀWJ."""
    T, R, n = 9, 4, 3
    gen = torch.Generator().manual_seed(2)
    B = torch.randn(T, R, n, dtype=F64, generator=gen)
    x = torch.randn(T, n, dtype=F64, generator=gen)
    a = (-1.0, 3.0, -3.0, 1.0)
    Y = (B @ x[..., None])[..., 0]
    U = T - 3
    target = torch.randn(U, R, dtype=F64, generator=gen)
    res = sum(a[m] * Y[m:m + U] for m in range(4)) - target
    for scalar in (False, True):
        w = torch.rand(U, 1 if scalar else R, dtype=F64, generator=gen) + 0.5
        M = torch.zeros(T, 4, 1 if scalar else R, dtype=F64)
        adj = torch.zeros(T, R, dtype=F64)
        E = stencil(M, adj, 0, a, w, res)
        Hb = torch.zeros(T, 4, n, n, dtype=F64)
        (scalar_band_products(Hb, 0, B, M) if scalar else band_products(Hb, 0, B, M, 4))
        g = torch.zeros(T, n, dtype=F64)
        add_jt(g, 0, B, adj)
        # dense: J (U·R, T·n), row (u, r) = Σ_m a_m B_{u+m}[r]
        J = torch.zeros(U, R, T, n, dtype=F64)
        for m in range(4):
            for u in range(U):
                J[u, :, u + m] += a[m] * B[u + m]
        J = J.reshape(U * R, T * n)
        W = w.expand(U, R).reshape(-1)
        assert float(E) == pytest.approx(float((W * res.reshape(-1) ** 2).sum()), rel=1e-12)
        assert torch.allclose(g.reshape(-1), J.T @ (W * res.reshape(-1)), atol=1e-10)
        assert torch.allclose(dense(Hb), J.T @ (W[:, None] * J), atol=1e-10)


def test_diag_products_and_pinned_frames():
    T, R, n = 6, 4, 3
    gen = torch.Generator().manual_seed(3)
    B = torch.randn(T, R, n, dtype=F64, generator=gen)
    w = torch.rand(T, R, dtype=F64, generator=gen)
    Hb = torch.zeros(T, 4, n, n, dtype=F64)
    diag_products(Hb, 0, B, w)
    assert torch.allclose(Hb[:, 0], torch.einsum("tri,tr,trj->tij", B, w, B))
    assert not Hb[:, 1:].any()
    Hb = random_band(T, n)
    g = torch.randn(T, n, dtype=F64, generator=gen)
    pin_frames(g, Hb, 2)
    step = solve_damped(Hb, 0.1, -g)
    assert not step[:2].any() and step[2:].abs().max() > 0  # pinned frames do not move, the others do


def test_damping_follows_nielsen():
    Hb = random_band(5, 2)
    d = Damping(1e-3)
    d.start(Hb)
    mu0 = 1e-3 * float(torch.diagonal(Hb[:, 0], dim1=-2, dim2=-1).mean())
    assert d.mu == pytest.approx(mu0)
    d.start(Hb * 10)  # only once
    assert d.mu == pytest.approx(mu0)
    d.reject()
    d.reject()
    assert d.mu == pytest.approx(mu0 * 2 * 4) and d.nu == 8.0
    d.accept(1.0)  # a perfect model: μ/3, ν back to 2
    assert d.mu == pytest.approx(mu0 * 8 / 3) and d.nu == 2.0
    d.accept(0.5)  # ρ = 1/2: 1 − (2ρ − 1)³ = 1, μ unchanged
    assert d.mu == pytest.approx(mu0 * 8 / 3)
    delta, g = torch.ones(3, dtype=F64), -torch.full((3,), 2.0, dtype=F64)
    assert d.predicted(g, delta) == pytest.approx(6.0 + d.mu * 3.0)


def _quadratic(T=8, n=3, seed=4):
    """E(x) = ‖x − x*‖²_H (H block-banded): Gauss–Newton's model is exact."""
    Hb = random_band(T, n, seed)
    H = dense(Hb)
    xs = torch.randn(T, n, dtype=F64, generator=torch.Generator().manual_seed(seed + 1))

    def energy(x):
        r = (x - xs).reshape(-1)
        return r @ H @ r

    return Hb, H, xs, energy


def test_damped_step_accepts_a_decrease_and_lowers_the_damping():
    Hb, H, xs, energy = _quadratic()
    x = torch.zeros_like(xs)
    g = (H @ (x - xs).reshape(-1)).reshape(xs.shape)  # half the gradient
    d = Damping(1e-6)
    d.start(Hb)
    mu = d.mu
    x_new, E_new, rejects = damped_step(make_factor(Hb), g, x, float(energy(x)), energy, d, 12)
    assert rejects == 0 and E_new < 1e-6 * float(energy(x))  # ≈ the exact minimiser with a tiny μ
    assert torch.allclose(x_new, xs, atol=1e-4)
    assert d.mu == pytest.approx(mu / 3)  # ρ ≈ 1


def test_damped_step_damps_more_after_a_rejection_and_gives_up():
    Hb, H, xs, energy = _quadratic()
    x = torch.zeros_like(xs)
    g = (H @ (x - xs).reshape(-1)).reshape(xs.shape)
    calls = []

    def picky(z):  # the first trial (an undamped step) is refused: E looks higher there
        calls.append(1)
        return energy(z) + (1e9 if len(calls) == 1 else 0.0)

    d = Damping(1e-6)
    d.start(Hb)
    mu = d.mu
    x_new, E_new, rejects = damped_step(make_factor(Hb), g, x, float(energy(x)), picky, d, 12)
    assert rejects == 1 and x_new is not None and E_new < float(energy(x))
    assert d.mu == pytest.approx(mu * 2 / 3, rel=1e-3) and d.nu == 2.0  # ×2, then ÷3 (ρ ≈ 1)
    d2 = Damping(1e-6)
    d2.start(Hb)
    never = damped_step(make_factor(Hb), g, x, float(energy(x)), lambda z: torch.tensor(np.inf), d2, 3)
    assert never[0] is None and never[2] == 3 and d2.mu == pytest.approx(mu * 2 * 4 * 8)


@pytest.mark.parametrize("T", [3, 10, 11, 12])  # 10, 11: one or two padding frames in the last super-block
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_blocktri_cpu_and_torch_loops_agree_with_the_dense_solve(T, dtype):
    """The SciPy BLAS/LAPACK factor (optim/blocktri_cpu.py: U's zero blocks skipped, Hb read in place) and the
    torch loop (any other device) solve the same system; a second μ refactors from the unchanged band."""
    from htd_refine.optim.banded import BlockTriFactor

    Hb = random_band(T, n=4, seed=T)
    n = Hb.shape[-1]
    rhs = torch.randn(T, n, dtype=F64, generator=torch.Generator().manual_seed(3))
    tol = 1e-10 if dtype == F64 else 2e-4
    for mu in (0.3, 2.0):
        want = torch.linalg.solve(dense(Hb) + mu * torch.eye(T * n, dtype=F64), rhs.reshape(-1)).reshape(T, n)
        for backend in ("cpu", "torch"):
            f = BlockTriFactor(Hb.to(dtype), backend=backend)
            assert (f._cpu is not None) == (backend == "cpu")
            f.factor(mu)
            got = f.solve(rhs.to(dtype))
            assert got.dtype == dtype and got.shape == (T, n)
            assert float((got.double() - want).abs().max() / want.abs().max()) < tol, (backend, mu)


def test_blocktri_cpu_not_positive_definite_raises_for_damped_step():
    """A pivot block that is not positive definite raises the LinAlgError damped_step catches (then damps more)."""
    from htd_refine.optim.banded import BlockTriFactor

    Hb = random_band(9, n=3)
    Hb[4, 0] -= 1e3 * torch.eye(3, dtype=F64)
    f = BlockTriFactor(Hb)
    with pytest.raises(np.linalg.LinAlgError):
        f.factor(0.0)
    f.factor(1e4)  # enough damping: factors
    assert torch.isfinite(f.solve(torch.ones(9, 3, dtype=F64))).all()


def test_cpu_factor_runs_scipy_openblas_with_torchs_thread_count():
    """OpenBLAS defaults to one thread per core, 10x the CPU time on these small blocks: the factor and the
    solve run with torch's thread count and restore OpenBLAS's own afterwards."""
    from htd_refine.core import lapack
    from htd_refine.optim.banded import BlockTriFactor

    api = lapack._openblas_threads_api()
    if api is None:
        pytest.skip("SciPy's BLAS is not a bundled OpenBLAS here (no thread-count API found)")
    get, put = api
    before = get()
    put(2)
    seen = []
    real = lapack.blas_threads.__enter__

    def spy(self):
        out = real(self)
        seen.append(get())
        return out

    try:
        lapack.blas_threads.__enter__ = spy
        n0 = torch.get_num_threads()
        torch.set_num_threads(1)
        f = BlockTriFactor(random_band(9, n=3))
        f.factor(0.5)
        f.solve(torch.ones(9, 3, dtype=F64))
        assert seen == [1, 1] and get() == 2
    finally:
        lapack.blas_threads.__enter__ = real
        torch.set_num_threads(n0)
        put(before)
