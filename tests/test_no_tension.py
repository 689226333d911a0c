"""The isph scheme's free surface and its bound on the pressure: the support test (light water inside full
water keeps its unknown) and the bound p >= 0 (the PPE as a complementarity problem,
p >= 0 on the fluid).  kernels/free_surface.py and kernels/linear_solver.py (solve_bounded)."""
import numpy as np
import pytest

from kernels.particles import FLUID
from ppe_helpers import dense_matrix, step_to_ppe

RHO0 = 1000.0
G = 9.81


def tank_solver(dx=0.04, **over):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": dx})
    ps = sc.create_particles(s)
    return ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], **over)), s, ps


def interior_fluid(sol, ps, s, depth_rows=3):
    """Fluid particles at least `depth_rows` spacings from the surface, the side walls and the
    bed, sorted by position (the solver's order)."""
    x = sol.xs.to_numpy()
    fl = ps.kind == FLUID
    top = x[fl, 1].max()
    dx = s["dx"]
    m = fl & (x[:, 1] < top - depth_rows * dx) & (x[:, 1] > depth_rows * dx) & \
        (x[:, 0] > depth_rows * dx) & (x[:, 0] < s["tank_length"] - depth_rows * dx)
    return np.flatnonzero(m)


def lighten(sol, idx, factor):
    rs = sol.rho_star.to_numpy()
    rs[idx] *= factor
    sol.rho_star.from_numpy(rs)


@pytest.mark.parametrize("test", ["support", "density"])
def test_light_water_inside_full_water_is_no_surface_under_the_support_test(ti_debug, test):
    # a particle deep in the tank made 4 % light (rho* < 0.97 rho0, its support whole) keeps
    # its unknown under the support test and is a Dirichlet point under the density test;
    # 15 % light (below the floor 0.9 rho0) it is surface under both; the lattice's top row
    # (a cut support) is surface under both
    sol, s, ps = tank_solver(surface_test=test)
    step_to_ppe(sol, 0.001)
    fs0 = sol.free_surface.to_numpy() == 1
    inner = interior_fluid(sol, ps, s)
    a, b = inner[len(inner) // 3], inner[2 * len(inner) // 3]
    lighten(sol, [a], 0.96)
    lighten(sol, [b], 0.85)
    sol.classify()
    fs, unknown = sol.free_surface.to_numpy() == 1, sol.unknown.to_numpy() == 1
    assert fs[b] and not unknown[b]
    if test == "support":
        assert not fs[a] and unknown[a]
    else:
        assert fs[a] and not unknown[a]
    others = np.ones(len(fs), bool)
    others[[a, b]] = False
    np.testing.assert_array_equal(fs[others], fs0[others])    # nothing else changed
    y = sol.xs.to_numpy()[:, 1]
    top = (ps.kind == FLUID) & (np.abs(y - y[ps.kind == FLUID].max()) < 1e-9)
    assert fs[top].all()


def test_no_tension_solves_the_complementarity_problem(ti_debug):
    # Law: with the release, the pressure solves the linear complementarity problem of the
    # fluid rows, p >= 0, w = A p - b >= 0, p w = 0 (and A p = b on the wall rows).  Set up:
    # a patch of water in the tank made 0.5 % light, so that the solve pulls it into tension
    # (checked: without the bound p < 0 there)
    dt = 2e-3
    sol, s, ps = tank_solver(cg_tol=1e-12, cg_max_iter=20000, ppe_operator="stored")
    step_to_ppe(sol, dt)
    inner = interior_fluid(sol, ps, s)
    x = sol.xs.to_numpy()
    c = x[inner].mean(axis=0)
    patch = inner[np.linalg.norm(x[inner] - c, axis=1) < 2.5 * s["dx"]]
    assert len(patch) >= 9
    lighten(sol, patch, 0.995)
    sol.classify()
    assert (sol.unknown.to_numpy()[patch] == 1).all()      # the support test keeps them
    sol.assemble_ppe(dt)
    ok = sol.linear_solver.solve(1e-12, 20000)[0][2]          # unbounded
    assert ok
    p_free = sol.p.to_numpy().copy()
    fl_unknown = (sol.unknown.to_numpy() == 1) & (ps.kind == FLUID)
    assert p_free[fl_unknown].min() < -0.05 * RHO0 * G * s["dx"]       # tension to release
    it, res, ok = sol.solve_pressure(1e-12, 20000)                      # bounded
    assert ok and sol.last_bound_rounds >= 1
    released = int(sol.linear_solver.n_clamped[None])
    assert 1 <= released < fl_unknown.sum()
    p = sol.p.to_numpy()
    A, unknown = dense_matrix(sol)
    b = sol.ppe.rhs.to_numpy()
    w = A @ p - b
    fl = unknown & (ps.kind == FLUID)
    scale = np.abs(b[unknown]).max()
    tol = 1e-7 * scale
    assert p[fl].min() >= -1e-9 * RHO0 * G * s["dx"]
    assert w[fl].min() >= -tol                     # no point held at 0 wants to come back
    assert np.abs(p[fl] * w[fl]).max() <= tol * np.abs(p[fl]).max()
    walls = unknown & (ps.kind != FLUID)
    assert np.abs(w[walls]).max() <= tol
    parted = fl & (p == 0.0)
    assert parted.sum() == released and np.all(p_free[parted] < 0.0)
