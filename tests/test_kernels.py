"""The 2D cubic spline kernel (kernels/sph_kernel.py) and the summation density."""
import numpy as np
import pytest

from kernels.sph_kernel import SIGMA_2D, dwdr_numpy, w_numpy

DX = 1.0
H = 1.2 * DX


def lattice(n=10, dx=DX, offset=(0.3, 0.7)):
    """A (2n+1)^2 square lattice of spacing dx, shifted off the origin; its centre index."""
    k = np.arange(-n, n + 1)
    X, Y = np.meshgrid(k * dx + offset[0], k * dx + offset[1], indexing="ij")
    x = np.column_stack([X.ravel(), Y.ravel()])
    return x, (len(x) - 1) // 2


def grad_w(xi, xj, h):
    """grad_i W(|x_i - x_j|, h) = dW/dr (x_i - x_j)/r."""
    rij = np.asarray(xi) - np.asarray(xj)
    r = np.linalg.norm(rij, axis=-1, keepdims=True)
    return dwdr_numpy(r, h) * rij / r


def shao_lo_laplacian(x, p, i, vol, h):
    """Shao & Lo Laplacian at particle i for equal densities (divided by 1/rho):
    sum_j V_j 2 (p_i - p_j) (r_ij . grad_i W_ij) / (r_ij^2 + eta^2), eta = 0.1 h."""
    eta2 = (0.1 * h) ** 2
    rij = x[i] - x
    r = np.linalg.norm(rij, axis=1)
    m = (r > 0) & (r < 2 * h)
    rdotgw = r[m] * dwdr_numpy(r[m], h)          # r_ij . grad_i W = r dW/dr
    return float(np.sum(vol * 2.0 * (p[i] - p[m]) * rdotgw / (r[m] ** 2 + eta2)))


# ---------------------------------------------------------------- partition of unity
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, 0.7)])
def test_partition_of_unity_on_lattice(offset):
    # Law: sum_j W_ij V_j = 1 (zeroth moment) for a full support on a lattice, V = dx^2, h = 1.2 dx
    x, c = lattice(offset=offset)
    r = np.linalg.norm(x - x[c], axis=1)
    s = float(np.sum(w_numpy(r, H) * DX ** 2))
    assert abs(s - 1.0) < 1e-3, s


@pytest.fixture(scope="module")
def tank_solver(ti_debug):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes.hydrostatic import Hydrostatic
    sc = Hydrostatic()
    s = sc.resolve({"dx": 0.04})
    ps = sc.create_particles(s)
    return ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"]))


def test_taichi_summation_density_interior(tank_solver):
    # Law: rho_i = sum_j m_j W_ij equals rho0 (to the lattice's 2.4e-4) for an interior particle
    from kernels.particles import FLUID
    from kernels.state import lattice_density
    sol = tank_solver
    sol.build_neighbours(sol.x)
    sol.summation_density(sol.x, sol.rho)
    rho = sol.rho.to_numpy()
    x = sol.x.to_numpy()
    kind = sol.kind.to_numpy()
    L, D, two_h = 0.6, 0.4, 2.0 * sol.h_val
    inner = (kind == FLUID) & (x[:, 0] > two_h) & (x[:, 0] < L - two_h) & \
        (x[:, 1] > two_h) & (x[:, 1] < D - two_h)
    assert inner.sum() >= 20
    rel = np.abs(rho[inner] - sol.params.rho0) / sol.params.rho0
    assert rel.max() < 1e-3, rel.max()
    # and it is exactly the lattice value the solver uses as its reference
    rl = lattice_density(sol.params.rho0, sol.dx, sol.h_val)
    assert np.abs(rho[inner] - rl).max() < 1e-9 * rl
    # every fluid particle next to a wall has a complete support too (wall + dummy rows)
    fluid = kind == FLUID
    below = fluid & (x[:, 1] < D - two_h)
    assert np.abs(rho[below] / sol.params.rho0 - 1.0).max() < 1e-3


# ---------------------------------------------------------------- normalisation, derivative
def test_kernel_integrates_to_one_cartesian():
    # Law: int W(|x|, h) dA = 1 over R^2 (midpoint rule on a fine 2D grid covering the support)
    h = 0.7
    n = 800
    e = np.linspace(-2 * h, 2 * h, n + 1)
    c = 0.5 * (e[1:] + e[:-1])
    X, Y = np.meshgrid(c, c, indexing="ij")
    integral = float(w_numpy(np.hypot(X, Y), h).sum() * (e[1] - e[0]) ** 2)
    assert abs(integral - 1.0) < 1e-8, integral


def radial_integral(f, h):
    """int_0^2h f(r) 2 pi r dr by Gauss-Legendre on [0, h] and [h, 2h] (the spline's two
    polynomial pieces, so exact for them)."""
    g, wg = np.polynomial.legendre.leggauss(8)
    total = 0.0
    for a, b in [(0.0, h), (h, 2 * h)]:
        r = 0.5 * (b - a) * g + 0.5 * (a + b)
        total += 0.5 * (b - a) * np.sum(wg * f(r) * 2 * np.pi * r)
    return total


def test_kernel_integrates_to_one_radial():
    # Law: int_0^2h W(r) 2 pi r dr = 1
    h = 0.013
    total = radial_integral(lambda r: w_numpy(r, h), h)
    assert abs(total - 1.0) < 1e-12, total


def test_kernel_first_moment_of_derivative():
    # Law: int r dW/dr dA = -2 in 2D (integration by parts of int W dA = 1); the PPE's Laplacian rests on it
    h = 0.5
    total = radial_integral(lambda r: r * dwdr_numpy(r, h), h)
    assert abs(total + 2.0) < 1e-12, total


def test_dwdr_matches_finite_difference():
    # Law: dwdr_numpy = d/dr w_numpy (central difference, O(eps^2) error)
    h = 0.02
    r = np.linspace(0.005, 1.995, 400) * h
    eps = 1e-6 * h
    fd = (w_numpy(r + eps, h) - w_numpy(r - eps, h)) / (2 * eps)
    scale = np.abs(dwdr_numpy(r, h)).max()
    assert np.abs(fd - dwdr_numpy(r, h)).max() < 1e-6 * scale


def test_kernel_values_continuity_and_support():
    # Law: W(0) = 10/(7 pi h^2); W, dW/dr continuous at q = 1; W = dW/dr = 0 at q >= 2
    h = 0.3
    s = SIGMA_2D / h ** 2
    assert abs(float(w_numpy(0.0, h)) - s) < 1e-12 * s
    assert abs(SIGMA_2D - 10.0 / (7.0 * np.pi)) < 1e-15
    eps = 1e-9 * h
    w_lo, w_hi = float(w_numpy(h - eps, h)), float(w_numpy(h + eps, h))
    d_lo, d_hi = float(dwdr_numpy(h - eps, h)), float(dwdr_numpy(h + eps, h))
    assert abs(w_lo - w_hi) < 1e-7 * s
    assert abs(w_lo - 0.25 * s) < 1e-7 * s          # both branches give s/4 at q = 1
    assert abs(d_lo - d_hi) < 1e-7 * s / h
    assert abs(d_lo + 0.75 * s / h) < 1e-7 * s / h  # -3/4 s/h from both sides
    # vanishing at the edge of the support, with its first derivative
    assert float(w_numpy(2 * h, h)) == 0.0 and float(dwdr_numpy(2 * h, h)) == 0.0
    assert abs(float(w_numpy(2 * h - eps, h))) < 1e-20 * s   # (2 - q)^3 ~ 1e-27
    assert abs(float(dwdr_numpy(2 * h - eps, h))) < 1e-15 * s / h
    rr = np.array([2.0, 2.0001, 2.5, 10.0]) * h
    assert np.all(w_numpy(rr, h) == 0.0) and np.all(dwdr_numpy(rr, h) == 0.0)
    # monotone decreasing on the support: dW/dr <= 0
    q = np.linspace(0.0, 2.0, 1001)
    assert np.all(dwdr_numpy(q * h, h) <= 0.0)


# ---------------------------------------------------------------- gradient antisymmetry
def test_kernel_gradient_antisymmetric_random_pairs():
    # Law: grad_i W_ij = -grad_j W_ji (pairwise momentum conservation), and grad = dW/dr r_ij/r
    rng = np.random.default_rng(1)
    h = 0.012
    xi = rng.uniform(-1, 1, (200, 2)) * 0.05
    d = rng.normal(size=(200, 2))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    xj = xi + d * rng.uniform(0.01, 1.99, (200, 1)) * h
    gi = grad_w(xi, xj, h)               # gradient wrt x_i of W(|x_i - x_j|)
    gj = grad_w(xj, xi, h)               # gradient wrt x_j of W(|x_j - x_i|)
    scale = SIGMA_2D / h ** 3
    assert np.abs(gi + gj).max() < 1e-12 * scale
    # the analytic gradient agrees with central differences in each coordinate of x_i and x_j
    eps = 1e-7 * h
    for a in range(2):
        e = np.zeros(2)
        e[a] = eps
        fd_i = (w_numpy(np.linalg.norm(xi + e - xj, axis=1), h)
                - w_numpy(np.linalg.norm(xi - e - xj, axis=1), h)) / (2 * eps)
        fd_j = (w_numpy(np.linalg.norm(xi - (xj + e), axis=1), h)
                - w_numpy(np.linalg.norm(xi - (xj - e), axis=1), h)) / (2 * eps)
        assert np.abs(fd_i - gi[:, a]).max() < 1e-5 * scale
        assert np.abs(fd_j + gi[:, a]).max() < 1e-5 * scale


# ---------------------------------------------------------------- Shao & Lo Laplacian
@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, 0.7)])
def test_shao_lo_laplacian_of_quadratic_on_lattice(offset):
    # Law: the Shao & Lo Laplacian of p = x^2 + y^2 is 4 (few % lattice/eta error) at interior particles
    dx = 0.01
    h = 1.2 * dx
    x, _ = lattice(n=12, dx=dx, offset=(offset[0] * dx + 0.2, offset[1] * dx - 0.1))
    p = (x ** 2).sum(1)
    centre = x.mean(0)
    interior = np.flatnonzero(np.abs(x - centre).max(1) < 12 * dx - 2 * h - 1e-9)
    assert len(interior) >= 100
    lap = np.array([shao_lo_laplacian(x, p, i, dx * dx, h) for i in interior])
    assert np.abs(lap - 4.0).max() < 0.03 * 4.0, (lap.min(), lap.max())
    # the value is the same at every interior particle (the linear part sums to zero)
    assert lap.max() - lap.min() < 1e-8
    # and it is exact for a linear field: Laplacian of a x + b y = 0
    q = 3.0 * x[:, 0] - 2.0 * x[:, 1]
    lin = np.array([shao_lo_laplacian(x, q, i, dx * dx, h) for i in interior])
    assert np.abs(lin).max() < 1e-9
