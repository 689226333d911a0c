"""The ISPH solver's discrete operators: neighbour search, PPE matrix, conjugate gradients."""
import numpy as np
import pytest

from kernels.particles import DUMMY, FLUID, WALL, ParticleSet
from kernels.sph_kernel import dwdr_numpy
from ppe_helpers import dense_matrix, step_to_ppe

DT = 0.002


# ---------------------------------------------------------------- neighbour search
def random_particle_set(rng, n=500, dx=0.01, domain=(0.0, 0.2, 0.0, 0.25)):
    """n particles uniformly in the domain (about one per dx^2), kinds mixed, a few on its
    edges and corners; dummies name a random wall particle."""
    xmin, xmax, ymin, ymax = domain
    x = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    x[:6] = [[xmin, ymin], [xmax, ymax], [xmin, ymax], [xmax, ymin],
             [0.5 * (xmin + xmax), ymax], [xmax, 0.5 * (ymin + ymax)]]
    kind = rng.choice([FLUID, WALL, DUMMY], size=n, p=[0.6, 0.25, 0.15]).astype(np.int32)
    walls = np.flatnonzero(kind == WALL)
    wall_of = np.full(n, -1, dtype=np.int32)
    dummies = np.flatnonzero(kind == DUMMY)
    wall_of[dummies] = rng.choice(walls, size=len(dummies))
    return ParticleSet(x=x, v=np.zeros_like(x), kind=kind, wall_of=wall_of, dx=dx,
                       domain=domain)


def brute_force_neighbours(x, r_list, alive):
    """Sets of j != i with |x_i - x_j| < r_list (both alive), and the pairs too close to
    r_list to call (rounding may put them on either side)."""
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    rl2 = r_list ** 2
    both = alive[:, None] & alive[None, :]
    inside = (d2 < rl2) & both
    np.fill_diagonal(inside, False)
    ambiguous = np.abs(d2 - rl2) < 1e-9 * rl2
    return inside, ambiguous


def solver_neighbour_sets(sol):
    cnt = sol.grid.nbr_count.to_numpy()
    nbr = sol.grid.nbr.to_numpy()
    lists = [nbr[i, :cnt[i]] for i in range(sol.N)]
    for i, l in enumerate(lists):               # no duplicates, no self, valid indices
        assert len(set(l.tolist())) == len(l), f"duplicate neighbour of {i}"
        assert i not in set(l.tolist())
        assert np.all((l >= 0) & (l < sol.N))
    return lists


def assert_same_neighbours(sol, x, alive):
    inside, ambiguous = brute_force_neighbours(x, sol.r_list, alive)
    lists = solver_neighbour_sets(sol)
    bad = []
    for i in range(sol.N):
        got = np.zeros(sol.N, bool)
        got[lists[i]] = True
        diff = (got != inside[i]) & ~ambiguous[i]
        if diff.any():
            bad.append((i, np.flatnonzero(diff)[:5].tolist()))
    assert not bad, f"{len(bad)} particles with wrong neighbours, e.g. {bad[:5]}"
    return inside


@pytest.fixture(scope="module")
def nbr_solver(ti_debug):
    from kernels.solver import ISPHSolver, SolverParams
    rng = np.random.default_rng(12345)
    ps = random_particle_set(rng)
    return ISPHSolver(ps, SolverParams(max_neighbours=128)), rng


def test_neighbour_search_equals_brute_force(nbr_solver):
    # Invariant: the grid search returns exactly {j != i : |x_i - x_j| < r_list} for every particle
    sol, _ = nbr_solver
    x = sol.particles.x
    sol.build_neighbours(sol.x)
    inside = assert_same_neighbours(sol, x, np.ones(sol.N, bool))
    assert inside.sum(1).mean() > 15           # a real test: ~28 neighbours on average
    # the relation is symmetric
    cnt, nbr = sol.grid.nbr_count.to_numpy(), sol.grid.nbr.to_numpy()
    m = np.zeros((sol.N, sol.N), bool)
    for i in range(sol.N):
        m[i, nbr[i, :cnt[i]]] = True
    assert np.array_equal(m, m.T)


def test_neighbour_search_rebuild_clustered_and_dead(nbr_solver):
    # Invariant: rebuilding on other positions (the xs field), with a dense cluster and dead particles, stays exact
    sol, rng = nbr_solver
    xmin, xmax, ymin, ymax = sol.domain
    n = sol.N
    x2 = np.column_stack([rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)])
    # 60 particles packed into a 4 dx square spanning several grid cells
    x2[:60] = [0.1, 0.1] + rng.uniform(-0.02, 0.02, (60, 2))
    x2[60:64] = [[xmin, ymin], [xmax, ymax], [xmin, ymax], [xmax, ymin]]
    alive = np.ones(n, bool)
    alive[rng.choice(n, 40, replace=False)] = False
    sol.xs.from_numpy(x2)
    sol.alive.from_numpy(alive.astype(np.int32))
    try:
        sol.build_neighbours(sol.xs)
        assert_same_neighbours(sol, x2, alive)
        cnt = sol.grid.nbr_count.to_numpy()
        assert np.all(cnt[~alive] == 0)
        assert cnt.max() > 50                  # the cluster really is dense
    finally:
        sol.alive.from_numpy(np.ones(n, dtype=np.int32))
        sol.xs.from_numpy(sol.particles.x)


def test_neighbour_overflow_raises(ti_debug):
    # Invariant: more neighbours than max_neighbours is an error, never a silently truncated list
    from kernels.solver import ISPHSolver, SolverError, SolverParams
    rng = np.random.default_rng(7)
    ps = random_particle_set(rng, n=200)
    ps.x[:40] = [0.1, 0.1] + rng.uniform(-0.005, 0.005, (40, 2))
    sol = ISPHSolver(ps, SolverParams(max_neighbours=16))
    with pytest.raises(SolverError, match="overflow"):
        sol.build_neighbours(sol.x)


# ---------------------------------------------------------------- the PPE of one step
@pytest.fixture(scope="module")
def ppe(ti_debug):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": 0.05})
    ps = sc.create_particles(s)
    # Jacobi: the CG bound below is Jacobi's (the multigrid has tests/test_multigrid.py); one
    # PPE with p = 0 on the free surface (the paper scheme's solve: the laws below are its)
    sol = ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], cg_preconditioner="jacobi",
                                      density_error_correction="velocity",
                                      free_surface_pressure="zero"))
    step_to_ppe(sol, DT)          # raises SolverError on a PPE row overflow
    A, unknown = dense_matrix(sol)
    idx = np.flatnonzero(unknown)
    return dict(sol=sol, A=A, unknown=unknown, idx=idx, Au=A[np.ix_(idx, idx)],
                b=sol.ppe.rhs.to_numpy()[idx], xs=sol.xs.to_numpy(),
                rho_star=sol.rho_star.to_numpy(), kind=sol.kind.to_numpy(),
                free_surface=sol.free_surface.to_numpy() == 1,
                nbr_count=sol.grid.nbr_count.to_numpy(), nbr=sol.grid.nbr.to_numpy(), s=s)


def test_ppe_columns_are_unknowns(ppe):
    # Invariant: the PPE couples unknowns only (knowns enter the right-hand side), and has wall and fluid rows
    A, unknown, kind = ppe["A"], ppe["unknown"], ppe["kind"]
    assert np.all(A[~unknown] == 0.0)
    assert np.all(A[np.ix_(unknown, ~unknown)] == 0.0)
    assert np.all(kind[unknown] != DUMMY)
    assert (kind[unknown] == FLUID).sum() > 50 and (kind[unknown] == WALL).sum() > 10
    assert ppe["free_surface"].sum() > 0        # the surface row is Dirichlet
    assert np.all(np.isfinite(ppe["b"]))


def interior_rows(ppe):
    """Unknown fluid rows whose every neighbour within 2h is an unknown fluid particle, and
    which lie 2h from the walls (so no dummy, no wall, no surface enters the row)."""
    sol, xs, kind, unknown = ppe["sol"], ppe["xs"], ppe["kind"], ppe["unknown"]
    two_h = 2.0 * sol.h_val
    L = ppe["s"]["tank_length"]
    rows = []
    for i in np.flatnonzero(unknown & (kind == FLUID)):
        if not (two_h < xs[i, 0] < L - two_h and xs[i, 1] > two_h):
            continue
        nb = ppe["nbr"][i, :ppe["nbr_count"][i]]
        nb = nb[np.linalg.norm(xs[nb] - xs[i], axis=1) < two_h]
        if np.all((kind[nb] == FLUID) & unknown[nb]):
            rows.append(i)
    return np.array(rows)


def test_ppe_rows_are_shao_lo_laplacian(ppe):
    # Law: row_i(p) = -V_i * Shao&Lo Laplacian (1/rho grad^2 p); for p = x^2+y^2 that is -V_i 4/rho0 (a few %)
    sol, A, xs, rho = ppe["sol"], ppe["A"], ppe["xs"], ppe["rho_star"]
    rows = interior_rows(ppe)
    assert len(rows) >= 10, len(rows)
    rho0, m, h = sol.params.rho0, sol.mass_val, sol.h_val
    vol = m / rho0
    eta2 = (0.1 * h) ** 2
    # a constant pressure has no Laplacian: interior rows sum to zero
    assert np.abs(A[rows].sum(1)).max() < 1e-12 * np.abs(np.diag(A)[rows]).max()
    p = (xs ** 2).sum(1)
    lap = -(A[rows] @ p) / vol                      # Shao & Lo (1/rho) grad^2 p at row i
    assert np.all(np.abs(lap * rho0 / 4.0 - 1.0) < 0.03), (lap * rho0 / 4.0).tolist()
    # and exactly the Shao & Lo sum with the predicted densities:
    # (1/rho grad^2 p)_i = sum_j m_j 8/(rho_i+rho_j)^2 (p_i - p_j) r_ij.grad W/(r^2+eta^2)
    for k, i in enumerate(rows):
        nb = ppe["nbr"][i, :ppe["nbr_count"][i]]
        r = np.linalg.norm(xs[i] - xs[nb], axis=1)
        nb, r = nb[r < 2 * h], r[r < 2 * h]
        ref = np.sum(m * 8.0 / (rho[i] + rho[nb]) ** 2 * (p[i] - p[nb]) *
                     r * dwdr_numpy(r, h) / (r ** 2 + eta2))
        assert abs(lap[k] - ref) < 1e-10 * abs(ref), (i, lap[k], ref)


def test_ppe_matrix_symmetric_positive_definite(ppe):
    # Law: the PPE matrix on the unknowns is symmetric (Galerkin dummy elimination) and positive definite (CG needs it)
    Au = ppe["Au"]
    scale = np.abs(Au).max()
    assert np.abs(Au - Au.T).max() <= 1e-10 * scale
    ev = np.linalg.eigvalsh(0.5 * (Au + Au.T))
    assert ev.min() > 0.0, ev.min()
    assert ev.min() > 1e-8 * ev.max()               # not merely round-off positive
    np.linalg.cholesky(0.5 * (Au + Au.T))
    # diagonally dominant M-matrix structure: positive diagonal, non-positive off-diagonal
    off = Au - np.diag(np.diag(Au))
    assert np.all(np.diag(Au) > 0) and np.all(off <= 0.0)


def test_cg_converges_to_dense_solution(ppe):
    # Law: CG to tol 1e-10 leaves a true residual |b - Ap|/|b| <= 1e-9 and p = A^-1 b (dense solve) to 1e-8
    sol, Au, b, idx = ppe["sol"], ppe["Au"], ppe["b"], ppe["idx"]
    sol.p.fill(0.0)
    it, res, ok = sol.solve_pressure(1e-10, 5000)
    assert ok and res <= 1e-10 and 0 < it < 5000
    # (P)CG's bound from x0 = 0: |r_k|/|b| <= sqrt(kappa(A)) |e_k|_A/|e_0|_A
    #   <= 2 sqrt(kappa(A)) ((sqrt(kM)-1)/(sqrt(kM)+1))^k, kM = kappa(M^-1 A) (M = I or diag A)
    def kappa(M):
        ev = np.linalg.eigvalsh(0.5 * (M + M.T))
        return ev.max() / ev.min()
    ka = kappa(Au)
    km = ka
    if getattr(sol.params, "cg_preconditioner", "none") == "jacobi":
        dm = 1.0 / np.sqrt(np.diag(Au))
        km = kappa(dm[:, None] * Au * dm[None, :])
    sk = np.sqrt(km)
    k_bound = np.log(2.0 * np.sqrt(ka) / 1e-10) / np.log((sk + 1.0) / (sk - 1.0))
    assert it <= k_bound + 1, (it, k_bound)
    true = sol.true_residual()
    assert true <= 1e-9, true
    p = sol.p.to_numpy()
    p_dense = np.linalg.solve(Au, b)
    assert np.abs(p[idx] - p_dense).max() <= 1e-8 * np.abs(p_dense).max()
    # the numpy residual agrees with the solver's own
    assert np.linalg.norm(b - Au @ p[idx]) / np.linalg.norm(b) <= 1e-9
    # the known rows carry p = 0
    known = np.setdiff1d(np.arange(sol.N), idx)
    assert np.all(p[known[ppe["kind"][known] != DUMMY]] == 0.0)


def test_cg_loose_tolerance_reports_true_residual(ppe):
    # Law: with tol 1e-6 the reported residual is <= tol, and the recomputed |b - Ap|/|b| agrees (<= 2e-6)
    sol = ppe["sol"]
    sol.p.fill(0.0)
    it, res, ok = sol.solve_pressure(1e-6, 5000)
    assert ok and res <= 1e-6 and it > 0
    true = sol.true_residual()
    assert true <= 2e-6, true
    # a warm start that already meets the tolerance needs no further iteration
    it2, res2, ok2 = sol.solve_pressure(1e-6, 5000)
    assert ok2 and res2 <= 1e-6
    if true <= 1e-6:
        assert it2 == 0


def test_particle_shifting_laws(ti_debug):
    # shifting dr = -A h |u| dt grad C: zero for water at rest; at most 0.1 dx; on free-surface
    # particles no component along the outward normal (Lind et al. 2012's surface correction)
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": 0.04})
    ps = sc.create_particles(s)
    rng = np.random.default_rng(3)
    f = ps.kind == 0
    ps.x[f] += rng.uniform(-0.1, 0.1, size=(f.sum(), 2)) * s["dx"]     # a disordered lattice
    solver = ISPHSolver(ps, SolverParams(shifting=2.0))
    solver.build_neighbours(solver.x)
    solver.summation_density(solver.x, solver.rho_star)
    solver.classify()
    x0 = solver.x.to_numpy()
    solver.shifting.shift_particles(0.002)                      # v = 0: nothing moves
    assert np.array_equal(solver.x.to_numpy(), x0)
    v = np.zeros_like(x0)
    v[f] = [1.0, 0.0]
    solver.v.from_numpy(v)
    solver.shifting.shift_particles(0.01)
    dr = solver.x.to_numpy() - x0
    assert np.abs(dr[~f]).max() == 0.0                  # walls and dummies stay
    mag = np.linalg.norm(dr[f], axis=1)
    assert mag.max() <= 0.1 * s["dx"] * (1 + 1e-9) and mag.max() > 0.0
    # free-surface particles: the shift is perpendicular to -grad C (the outward normal)
    fs = solver.free_surface.to_numpy() == 1
    sh = solver.shifting.shift.to_numpy()
    from kernels.sph_kernel import dwdr_numpy
    h = s["h_over_dx"] * s["dx"]
    for i in np.flatnonzero(fs)[:10]:
        rij = x0[i] - x0
        r = np.linalg.norm(rij, axis=1)
        m = (r > 0) & (r < 2 * h)
        gc = (s["dx"] ** 2 * dwdr_numpy(r[m], h)[:, None] / r[m, None] * rij[m]).sum(0)
        n = -gc / np.linalg.norm(gc)
        assert abs(sh[i] @ n) <= 1e-9 * max(np.linalg.norm(sh[i]), 1e-30) + 1e-15


@pytest.mark.parametrize("flow", ["shear", "strain", "rotation"])
def test_smagorinsky_eddy_viscosity_of_linear_flows(ti_debug, flow):
    # nu_t = (Cs l0)^2 |S|, |S| = sqrt(2 S:S) (Lo & Shao 2002): for u = (g y, 0) |S| = g,
    # for u = (g x, -g y) |S| = 2 g, for a rigid rotation u = (-g y, g x) S = 0.  Checked on
    # fluid particles whose whole support is fluid on the lattice (the SPH gradient there is
    # exact to the lattice's summation error, < 1 %).
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": 0.04})
    ps = sc.create_particles(s)
    g = 3.0
    x, y = ps.x[:, 0], ps.x[:, 1]
    f = ps.kind == 0
    u = {"shear": np.c_[g * y, 0 * y], "strain": np.c_[g * x, -g * y],
         "rotation": np.c_[-g * y, g * x]}[flow]
    ps.v = np.where(f[:, None], u, 0.0)
    cs, nu = 0.12, 1e-6
    solver = ISPHSolver(ps, SolverParams(turbulence="smagorinsky", smagorinsky_cs=cs, nu=nu))
    solver.build_neighbours(solver.x)
    solver.summation_density(solver.x, solver.rho)
    solver.predictor.max_nu_t[None] = 0.0
    solver.predictor.eddy_viscosity()
    nu_t = solver.predictor.nu_eff.to_numpy() - nu
    h = s["h_over_dx"] * s["dx"]
    fluid_x = ps.x[f]
    others = ps.x[~f]
    top = fluid_x[:, 1].max()
    d_other = np.min(np.linalg.norm(fluid_x[:, None, :] - others[None, :, :], axis=2), axis=1)
    inner = (d_other > 2 * h + 1e-9) & (fluid_x[:, 1] < top - 2 * h - 1e-9)
    assert inner.sum() >= 20
    expect = {"shear": g, "strain": 2 * g, "rotation": 0.0}[flow] * (cs * s["dx"]) ** 2
    got = nu_t[f][inner]
    if expect > 0:
        assert np.allclose(got, expect, rtol=0.01), (got.min(), got.max(), expect)
    else:
        assert np.abs(got).max() < 1e-3 * g * (cs * s["dx"]) ** 2
    assert np.all(nu_t[~f] == 0.0)                       # walls and dummies carry nu only
    assert solver.predictor.max_nu_t[None] >= got.max() * (1 - 1e-12)


@pytest.mark.slow
def test_smagorinsky_off_is_the_laminar_step(ti_debug):
    # turbulence "none" and "smagorinsky" with Cs = 0 take the same steps (nu_t = 0); with
    # Cs > 0 a stirred tank loses more kinetic energy (an eddy viscosity only dissipates)
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": 0.04})
    out, ke = [], []
    for prm in (SolverParams(nu=1e-4), SolverParams(nu=1e-4, turbulence="smagorinsky",
                                                     smagorinsky_cs=0.0),
                SolverParams(nu=1e-4, turbulence="smagorinsky", smagorinsky_cs=0.5)):
        ps = sc.create_particles(s)
        f = ps.kind == 0
        x, y = ps.x[:, 0], ps.x[:, 1]
        ps.v = np.where(f[:, None], 0.2 * np.c_[np.sin(12 * y), np.cos(9 * x)], 0.0)
        solver = ISPHSolver(ps, prm)
        for _ in range(5):
            info = solver.step(0.002)
        out.append(solver.state()["v"])
        ke.append(info.kinetic_energy)
    assert np.abs(out[0] - out[1]).max() < 1e-12
    assert ke[2] < ke[0]


def _stream_over_bed(ti_debug, prm_kw, U=1.0, dx=0.04, normal=False):
    """A uniform stream U along the bed of the hydrostatic tank: the shear stress [Pa] the
    walls put on the fluid over the middle of the bed (from one predictor step, gravity
    removed: a uniform stream has no fluid-fluid shear), and the solver."""
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": dx})
    ps = sc.create_particles(s)
    f = ps.kind == 0
    ps.v = np.where(f[:, None], [0.0, -U] if normal else [U, 0.0], 0.0)
    solver = ISPHSolver(ps, SolverParams(g=0.0, **prm_kw))
    solver.build_neighbours(solver.x)
    solver.summation_density(solver.x, solver.rho)
    dt = 1e-4
    solver.predict(dt)
    ax = (solver.vs.to_numpy()[:, 0] - ps.v[:, 0]) / dt
    if normal:                    # the force along -y of a stream into the bed
        ax = -(solver.vs.to_numpy()[:, 1] - ps.v[:, 1]) / dt
    x = ps.x[:, 0]
    fx = ps.x[f, 0]
    h = s["h_over_dx"] * dx
    lo, hi = fx.min() + 3 * h, fx.max() - 3 * h           # away from the side walls
    mid = f & (x > lo) & (x < hi)
    mass = 1000.0 * dx * dx
    columns = len(np.unique(np.round(x[mid] / dx, 6)))   # one per dx of bed
    tau = -np.sum(mass * ax[mid]) / (columns * dx)
    return tau, solver, dx


def test_wall_shear_factor_is_the_no_slip_shear(ti_debug):
    # no slip: tau = rho nu U K exactly on the lattice (K of wall_shear_factor), up to the
    # summation density's departure from rho0 in the first rows (< 1 %)
    nu, U = 1e-3, 1.0
    tau, solver, dx = _stream_over_bed(ti_debug, dict(nu=nu, wall_shear="no_slip"), U=U)
    assert tau > 0
    assert abs(tau / (1000.0 * nu * U * solver.predictor.wall_k_val) - 1.0) < 0.02


@pytest.mark.slow
@pytest.mark.parametrize("ks", [0.0, 0.002])
def test_log_law_wall_shear(ti_debug, ks):
    # wall function: the bed's shear is rho u*^2 with u* of the law of the wall at the first
    # row (y = dx/2): U/u* = ln(E y u*/nu)/kappa smooth, ln(30 y/ks)/kappa rough; the rows
    # behind it see a slightly smaller u*, so the total is a few % below
    nu, U, kappa, E = 1e-6, 1.0, 0.41, 8.4
    tau, solver, dx = _stream_over_bed(ti_debug, dict(nu=nu, wall_shear="log_law",
                                                      wall_roughness=ks), U=U)
    y = 0.5 * dx
    if ks > 0:
        us = kappa * U / np.log(30 * y / ks)
    else:
        us = 0.05
        for _ in range(50):
            us = kappa * U / np.log(E * y * us / nu)
    expect = 1000.0 * us ** 2
    assert 0.85 * expect < tau < 1.02 * expect, (tau, expect)
    # the first row's u* is the law's root to round-off (the largest pair viscosity
    # nu_wall = u*^2 / (U K) is the first row's: the smallest y)
    nu_wall = us ** 2 / (U * solver.predictor.wall_k_val)
    assert abs(solver.predictor.last_nu_wall / nu_wall - 1.0) < 1e-12, (
        solver.predictor.last_nu_wall, nu_wall)
    # the laminar no-slip shear is 2-3 orders of magnitude smaller
    tau_lam, _, _ = _stream_over_bed(ti_debug, dict(nu=nu, wall_shear="no_slip"), U=U)
    assert tau_lam < 0.05 * tau
    # a stream into the bed: the wall function adds nothing along the normal
    n_log, _, _ = _stream_over_bed(ti_debug, dict(nu=nu, wall_shear="log_law",
                                                  wall_roughness=ks), U=U, normal=True)
    n_lam, _, _ = _stream_over_bed(ti_debug, dict(nu=nu, wall_shear="no_slip"), U=U,
                                   normal=True)
    assert n_lam > 0 and abs(n_log / n_lam - 1.0) < 1e-9
