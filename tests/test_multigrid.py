"""The background-cell multigrid preconditioner (kernels/multigrid.py): its levels, its
Galerkin operator against P^T A P formed in numpy, the V-cycle's symmetry and definiteness
(what CG needs of a preconditioner), and CG with it against CG with Jacobi on the same PPE."""
import numpy as np
import pytest

from ppe_helpers import dense_matrix, step_to_ppe

DT = 2e-3


def test_level_dims_halve_to_the_coarsest():
    from kernels.multigrid import level_dims
    assert level_dims(216, 18, 64) == [(216, 18), (108, 9), (54, 5), (27, 3), (14, 2)]
    assert level_dims(5, 5, 64) == [(5, 5)]             # small enough: one level, solved exactly
    assert level_dims(1000, 1, 64)[-1] == (63, 1)       # a channel one cell high coarsens in x


@pytest.fixture(scope="module")
def mg_case(ti_debug):
    """A dam break at a coarse spacing, built to its PPE, with the multigrid preconditioner
    (debug mode: out-of-bounds field access raises)."""
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.dambreak import DamBreak
    sc = DamBreak()
    s = sc.resolve({"dx": 0.01})
    ps = sc.create_particles(s)
    sol = ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], cg_preconditioner="multigrid"))
    for _ in range(3):
        sol.step(DT)
    step_to_ppe(sol, DT)
    mg = sol.linear_solver.multigrid
    mg.build()
    A, unknown = dense_matrix(sol)
    return dict(sol=sol, mg=mg, A=A, unknown=unknown)


def stencil_to_dense(mg, level):
    """Level `level`'s 5 x 5 stencils as a dense matrix over its cells."""
    from kernels.multigrid import STENCIL_REACH, STENCIL_WIDTH
    nx, ny = mg.dims[level]
    st = mg.A[level].to_numpy()
    M = np.zeros((nx * ny, nx * ny))
    for c in range(nx * ny):
        cx, cy = c % nx, c // nx
        for k in np.flatnonzero(st[c]):
            ox, oy = k % STENCIL_WIDTH - STENCIL_REACH, k // STENCIL_WIDTH - STENCIL_REACH
            M[c, (cy + oy) * nx + cx + ox] += st[c, k]
    return M


@pytest.mark.slow
def test_galerkin_operators_are_pt_a_p(mg_case):
    # level 1 is P^T A P with P the aggregation by cell, each further level the same product
    # of the level above with 2 x 2 aggregation; no PPE entry fell outside the stencil
    mg, A, unknown = mg_case["mg"], mg_case["A"], mg_case["unknown"]
    assert mg.dropped[None] == 0
    agg = mg.agg.to_numpy()
    assert np.all(agg[unknown] >= 0) and np.all(agg[~unknown] == -1)
    nx, ny = mg.dims[0]
    P = np.zeros((A.shape[0], nx * ny))
    P[np.flatnonzero(unknown), agg[unknown]] = 1.0
    A1 = P.T @ A @ P
    M1 = stencil_to_dense(mg, 0)
    assert np.abs(M1 - A1).max() <= 1e-10 * np.abs(A1).max()
    assert len(mg.dims) >= 2
    for lv in range(1, len(mg.dims)):
        (fx, fy), (cx, cy) = mg.dims[lv - 1], mg.dims[lv]
        Q = np.zeros((fx * fy, cx * cy))
        for c in range(fx * fy):
            Q[c, ((c // fx) // 2) * cx + (c % fx) // 2] = 1.0
        fine = stencil_to_dense(mg, lv - 1)
        coarse = stencil_to_dense(mg, lv)
        assert np.abs(coarse - Q.T @ fine @ Q).max() <= 1e-10 * np.abs(fine).max()
        assert np.allclose(coarse, coarse.T, rtol=0, atol=1e-10 * np.abs(coarse).max())


@pytest.mark.slow
def test_coarsest_factor_solves_the_coarsest_level(mg_case):
    # the dense Cholesky factor L of the coarsest level: L L^T equals its operator on the
    # cells that hold water (empty cells carry the identity)
    mg = mg_case["mg"]
    Ac = stencil_to_dense(mg, len(mg.dims) - 1)
    wet = np.diag(Ac) > 0
    Lf = np.tril(mg.chol.to_numpy())
    LLt = Lf @ Lf.T
    assert wet.sum() >= 2
    sub = np.ix_(wet, wet)
    assert np.abs(LLt[sub] - Ac[sub]).max() <= 1e-9 * np.abs(Ac).max()


@pytest.mark.slow
def test_vcycle_is_symmetric_and_positive(mg_case, ti_debug):
    # CG needs M symmetric positive definite: x.(M y) = y.(M x) to round-off, x.(M x) > 0,
    # and M r vanishes off the unknowns
    import taichi as ti
    mg, unknown = mg_case["mg"], mg_case["unknown"]
    n = unknown.size
    rng = np.random.default_rng(7)
    fx, fy, mx, my = (ti.field(ti.f64, shape=n) for _ in range(4))
    for trial in range(3):
        x = rng.standard_normal(n) * unknown
        y = rng.standard_normal(n) * unknown
        fx.from_numpy(x)
        fy.from_numpy(y)
        mg.apply(fx, mx)
        mg.apply(fy, my)
        Mx, My = mx.to_numpy(), my.to_numpy()
        assert np.all(Mx[~unknown] == 0.0)
        assert abs(y @ Mx - x @ My) <= 1e-11 * np.linalg.norm(x) * np.linalg.norm(My)
        assert x @ Mx > 0.0
    # what the cells buy: the condition number of M A against Jacobi's D^-1 A (M formed
    # column by column on the unknowns; both spectra real and positive)
    A = mg_case["A"]
    idx = np.flatnonzero(unknown)
    Au = A[np.ix_(idx, idx)]
    Mu = np.zeros_like(Au)
    e = np.zeros(n)
    for c, i in enumerate(idx):
        e[:] = 0.0
        e[i] = 1.0
        fx.from_numpy(e)
        mg.apply(fx, mx)
        Mu[:, c] = mx.to_numpy()[idx]
    ev_mg = np.sort(np.linalg.eigvals(Mu @ Au).real)
    ev_j = np.sort(np.linalg.eigvalsh(Au / np.sqrt(np.outer(np.diag(Au), np.diag(Au)))))
    assert ev_mg[0] > 0 and ev_j[0] > 0
    kappa_mg, kappa_j = ev_mg[-1] / ev_mg[0], ev_j[-1] / ev_j[0]
    assert kappa_mg * 10 < kappa_j, (kappa_mg, kappa_j)


@pytest.mark.slow
def test_cg_with_multigrid_matches_jacobi_in_fewer_iterations(ti_debug):
    # the same PPE solved to 1e-8 with either preconditioner: the same pressure (to the
    # tolerance), the multigrid in a third of the iterations or fewer
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.dambreak import DamBreak
    sc = DamBreak()
    s = sc.resolve({})                                   # 800 fluid particles
    out = {}
    for pre in ["jacobi", "multigrid"]:
        ps = sc.create_particles(s)
        # one PPE (the paper scheme's single solve): the iteration counts are one lane's
        # (the three steps before it solved to 1e-6, so that both solvers reach the same PPE)
        sol = ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], cg_preconditioner=pre,
                                          density_error_correction="velocity", cg_tol=1e-6))
        for _ in range(3):
            sol.step(DT)
        step_to_ppe(sol, DT)
        sol.p.fill(0.0)                                  # cold start: the iteration counts compare
        it, res, ok = sol.solve_pressure(1e-8, 2000)
        assert ok and sol.true_residual() <= 2e-8
        unknown = sol.unknown.to_numpy() == 1
        out[pre] = (it, sol.p.to_numpy()[unknown])
    (it_j, p_j), (it_m, p_m) = out["jacobi"], out["multigrid"]
    assert p_j.shape == p_m.shape
    assert np.abs(p_m - p_j).max() <= 1e-5 * np.abs(p_j).max()
    assert it_m * 3 <= it_j, (it_m, it_j)
