"""Water at rest is a fixed point of the step: the three choices of the isph scheme that make
the discrete operators exact for the hydrostatic field (docs/method.md, departure 7;
docs/notes/2026-12-24d_consistent_rows.md), each against its formula, and the frozen
velocity that a 4-deep tank keeps without them."""
import numpy as np
import pytest

from kernels.particles import DUMMY, FLUID, WALL
from kernels.sph_kernel import dwdr_numpy, w_numpy
from ppe_helpers import step_to_ppe

G, RHO0 = 9.81, 1000.0


def tank(dx=0.04, depth=None, **over):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": dx, **({"depth": depth} if depth else {})})
    ps = sc.create_particles(s)
    return ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], **over)), s, ps


def test_lattice_gradient_norm_is_eq_7_on_a_linear_field():
    # Law: eq. 7 of p = b.x at a lattice particle is sum_j V_j (p_j - p_i) grad_i W_ij
    # (the p_i term cancels in a full support) = b * lattice_gradient_norm, isotropically
    from kernels.state import lattice_gradient_norm
    dx, h = 0.02, 0.024
    k = dx * np.arange(-4, 5)
    x = np.column_stack([a.ravel() for a in np.meshgrid(k, k)])
    r = np.linalg.norm(x, axis=1)
    m = r > 0
    b = np.array([-700.0, 3000.0])
    gw = (dwdr_numpy(r[m], h) / r[m])[:, None] * (-x[m])       # grad_i W_ij, x_i = 0
    grad = (dx * dx * (x[m] @ b))[:, None] * gw
    kappa = lattice_gradient_norm(dx, h)
    assert grad.sum(0) == pytest.approx(kappa * b, rel=1e-12)
    assert 0.98 < kappa < 0.995                 # 0.9908 at h = 1.2 dx: not 1
    assert lattice_gradient_norm(0.01, 0.012) == pytest.approx(kappa, rel=1e-12)   # scale-free


@pytest.mark.parametrize("renormalised", [True, False])
def test_hydrostatic_pressure_holds_interior_water_still(ti_debug, renormalised):
    # Law: with p = rho0 g (H - y) on every particle, u* = -g dt is removed exactly in the
    # interior when eq. 7 is divided by the lattice sum; without it 0.9 % of g dt is left
    dt = 0.002
    sol, s, ps = tank(gradient_renormalisation=renormalised)
    step_to_ppe(sol, dt)
    x = sol.xs.to_numpy()
    H = s["depth"]
    sol.p.from_numpy(RHO0 * G * (H - x[:, 1]))
    sol.corrector.correct(dt)
    v = sol.v.to_numpy()
    # a support of fluid only (beside a wall the pair terms mix rho* and rho0)
    fluid = ps.kind == FLUID
    two_h = 2 * sol.h_val
    inner = fluid & (x[:, 1] < x[fluid, 1].max() - two_h) & (x[:, 1] > two_h) & \
        (x[:, 0] > two_h) & (x[:, 0] < s["tank_length"] - two_h)
    assert inner.sum() >= 20
    left = v[inner, 1] / (G * dt)               # the share of the gravity step not removed
    if renormalised:
        assert np.abs(left).max() < 1e-3
    else:
        assert np.all(left < -0.005)            # -0.0093: the lattice sum 0.9908


def test_wall_gravity_share_moves_the_gravity_steps_compression_to_the_wall(ti_debug):
    # Law: a fluid row with an unknown gives up m (W(r_i + g dt^2 - r_j) - W(r_i - r_j)) of
    # each wall or dummy neighbour j, and j's wall particle gains it: the total is unchanged
    dt = 0.002
    sol, s, ps = tank()
    step_to_ppe(sol, dt)
    share = sol.ppe.wall_gravity_share.to_numpy()
    x = sol.x.to_numpy()
    kind, wall_of = ps.kind, ps.wall_of
    unknown = sol.unknown.to_numpy() == 1
    assert abs(share.sum()) < 1e-9 * np.abs(share).sum()
    want = np.zeros(len(x))
    h, m = sol.h_val, sol.mass_val
    for i in np.flatnonzero((kind == FLUID) & unknown):
        r0 = np.linalg.norm(x[i] - x, axis=1)
        js = np.flatnonzero((kind != FLUID) & (r0 < 2 * h + G * dt * dt))
        r1 = np.linalg.norm(x[i] + np.array([0.0, -G * dt * dt]) - x[js], axis=1)
        dw = m * (w_numpy(r1, h) - w_numpy(r0[js], h))
        want[i] -= dw.sum()
        np.add.at(want, np.where(kind[js] == DUMMY, wall_of[js], js), dw)
    assert np.allclose(share, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
    bed = (kind == WALL) & unknown & (x[:, 1] < 0) & (x[:, 0] > 0.1) & (x[:, 0] < 0.5)
    assert bed.sum() >= 5 and np.all(share[bed] > 0)       # the water's weight goes down


def test_hydrostatic_consistency_term_is_the_rows_first_order_error(ti_debug):
    # Law: for the hydrostatic p_h = rho0 g (c - y) the row sum_j a_ij (p_h,i - p_h,j) is
    # rho0 g sum_j a_ij (y_j - y_i), not 0 where the free surface cuts the support; the term
    # added to the right-hand side is exactly that (a_ij the PPE's eq. 17 coefficient), and it
    # vanishes in a full support.  Rows whose support holds fluid only (away from the walls).
    dt = 0.002
    sol, s, ps = tank(hydrostatic_consistency=False)
    step_to_ppe(sol, dt)
    rhs_plain = sol.ppe.rhs.to_numpy()
    sol2, _, _ = tank(hydrostatic_consistency=True)
    step_to_ppe(sol2, dt)
    d = sol2.ppe.rhs.to_numpy() - rhs_plain
    x, rs = sol2.xs.to_numpy(), sol2.rho_star.to_numpy()
    unknown = sol2.unknown.to_numpy() == 1
    h, m, eta2 = sol2.h_val, sol2.mass_val, (0.1 * sol2.h_val) ** 2
    L, H = s["tank_length"], s["depth"]
    rows = np.flatnonzero((ps.kind == FLUID) & unknown & (x[:, 0] > 3 * h) &
                          (x[:, 0] < L - 3 * h) & (x[:, 1] > 3 * h))
    top = rows[x[rows, 1] > H - 3 * h]
    deep = rows[x[rows, 1] < H - 3 * h]
    assert len(top) >= 10 and len(deep) >= 10
    for i in top:
        r = np.linalg.norm(x - x[i], axis=1)
        js = np.flatnonzero((r < 2 * h) & (r > 0))
        assert np.all(ps.kind[js] == FLUID)
        a = (m * m / RHO0) * 8.0 / (rs[i] + rs[js]) ** 2 * \
            (-r[js] * dwdr_numpy(r[js], h)) / (r[js] ** 2 + eta2)
        want = RHO0 * G * np.sum(a * (x[js, 1] - x[i, 1]))
        assert d[i] == pytest.approx(want, rel=1e-9, abs=1e-12)
    # right under the surface the term is of the row's own size (the hydrostatic residual;
    # positive: the pairs with the surface particles, whose rho* the cut support lowers,
    # weigh more in eq. 17's 8 / (rho_i + rho_j)^2 than the two rows below); in a full
    # support it is round-off
    scale = np.abs(d[top]).max()
    assert np.all(d[top[x[top, 1] > H - 2 * h]] > 0.1 * np.abs(rhs_plain[rows]).max())
    assert np.abs(d[deep]).max() < 1e-9 * scale


def rows_at_rest(steps=150, **over):
    """A tank 4 particles deep (dx 0.01), stepped from rest: the mean vertical velocity of
    each row over the middle of the tank, and the bed row's pressure against rho0 g (H - y)."""
    sol, s, ps = tank(dx=0.01, depth=0.04, **over)
    for _ in range(steps):
        sol.step()
    st = sol.state()
    x, v, p = st["x"], st["v"], st["p"]
    f = (st["kind"] == FLUID) & (x[:, 0] > 0.1) & (x[:, 0] < 0.5)
    row = np.round((x[:, 1] - 0.005) / 0.01).astype(int)
    vy = np.array([v[f & (row == r), 1].mean() for r in range(4)])
    bed = f & (row == 0)
    return vy, float((p[bed] - RHO0 * G * (0.04 - x[bed, 1])).mean())


def test_water_at_rest_keeps_no_frozen_velocity():
    # Law: water at rest stays at rest, velocities included.  Without the three choices each
    # row keeps a velocity that the position correction cancels every step (measured:
    # -0.0067, +0.0022, -0.0018, -0.0061 m/s bed to surface, the bed row +14 Pa)
    vy, dp_bed = rows_at_rest()
    assert np.abs(vy).max() < 0.001, vy
    assert abs(dp_bed) < 5.0
    vy0, dp0 = rows_at_rest(wall_gravity_flux=False, hydrostatic_consistency=False,
                            gradient_renormalisation=False)
    assert vy0[0] < -0.003 and vy0[3] < -0.003, vy0       # the test can fail
    assert dp0 > 8.0
