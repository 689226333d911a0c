"""Step 3 (method.md): the predictor u* = u_t + (g + nu lap u) dt, r* = r_t + u* dt
(eqs. 11-12), with the viscosity a scene chooses:

- laminar (paper): the Shao & Lo (2003) term with water's nu, no slip against walls at rest;
- `turbulence: smagorinsky`: a sub-particle-scale eddy viscosity nu_t = (Cs l0)^2 |S|
  (Lo & Shao 2002; Gotoh, Shibahara & Sakai 2001) added particle by particle;
- `wall_shear: log_law`: a wall function (Launder & Spalding 1974; in SPH Violeau & Issa
  2007): fluid-wall pairs carry the viscosity that gives the log law's wall shear.
"""

import math

import numpy as np
import taichi as ti

from .neighbours import NeighbourGrid
from .particles import FLUID, WALL
from .sph_kernel import dwdr_numpy, make_taichi_kernel_funcs
from .state import ParticleState, scalar_field

_, dwdr_cubic = make_taichi_kernel_funcs()


def wall_shear_factor(h_over_dx, dx, eta_over_h=0.1):
    """K [1/m] of the no-slip wall term: a uniform stream U over a straight wall of the scenes'
    lattice (wall row, dummy rows dx apart behind it, fluid rows from dx in front; the physical
    wall midway between the wall row and the first fluid row) feels, summed over the fluid
    rows, a shear stress tau = rho nu U K from the Shao & Lo term of the predictor.  A wall
    function that wants tau = rho u*^2 sets nu_wall = u*^2 / (U K)."""
    h = h_over_dx * dx
    eta2 = (eta_over_h * h) ** 2
    n = int(math.ceil(2.0 * h / dx)) + 1
    k = 0.0
    for row in range(1, n + 1):            # fluid row at y = row dx above the wall row
        for wrow in range(0, n + 1):       # wall row (0) and dummy rows at -wrow dx
            dy = (row + wrow) * dx
            xs = dx * np.arange(-n, n + 1)
            r = np.hypot(xs, dy)
            m = r < 2.0 * h
            # a particle's acceleration 4 m nu / (2 rho) |r W'| / (r^2 + eta^2) U with
            # m = rho dx^2; per unit wall length one particle of mass rho dx^2 per row per dx
            k += 2.0 * dx ** 3 * np.sum(np.abs(r[m] * dwdr_numpy(r[m], h)) / (r[m] ** 2 + eta2))
    return float(k)


@ti.data_oriented
class ViscousPredictor:
    """The predictor of eqs. 11-12 and the viscosity it uses (laminar, Smagorinsky, the
    log-law wall function).  Reads x, v, rho, kind, alive and the neighbour list at r_t;
    writes vs, xs and the largest |a| and displacement of the step."""

    def __init__(self, state: ParticleState, grid: NeighbourGrid, params):
        prm = params
        fp = state.fp
        n = self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.turbulent = 1 if prm.turbulence == "smagorinsky" else 0
        self.log_wall = 1 if prm.wall_shear == "log_law" else 0
        self.h, self.mass, self.eta2 = state.h, state.mass, state.eta2
        self.gravity, self.dx_f = state.gravity, state.dx_f
        self.x, self.v, self.xs, self.vs = state.x, state.v, state.xs, state.vs
        self.rho, self.kind, self.alive = state.rho, state.kind, state.alive
        self.rho_of = state.rho_of
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr

        self.nu = scalar_field(fp, prm.nu)
        self.smag_l2 = scalar_field(fp, (prm.smagorinsky_cs * state.dx) ** 2)   # (Cs l0)^2
        self.nu_eff = ti.field(fp, shape=n)      # nu + nu_t of each fluid particle
        self.max_nu_t = ti.field(fp, shape=())
        self.max_nu_wall = ti.field(fp, shape=())
        self.roughness = scalar_field(fp, prm.wall_roughness)
        self.wall_k_val = wall_shear_factor(prm.h_over_dx, state.dx)
        self.wall_k = scalar_field(fp, self.wall_k_val)
        self.max_acc = ti.field(fp, shape=())
        self.last_nu_t = 0.0         # largest eddy viscosity nu_t of the last step (0: laminar)
        self.last_nu_wall = 0.0      # largest fluid-wall pair viscosity nu_wall (log law)

    def predict(self, dt: float):
        """The eddy viscosity and the wall function first where they are on, then u*, r*.
        Needs the neighbour list and rho at r_t."""
        self.max_acc[None] = 0.0
        if self.turbulent:
            self.max_nu_t[None] = 0.0
            self.eddy_viscosity()
            self.last_nu_t = float(self.max_nu_t[None])
        if self.log_wall:
            self.max_nu_wall[None] = 0.0
        self._predictor(dt, self.turbulent, self.log_wall)
        if self.log_wall:
            self.last_nu_wall = float(self.max_nu_wall[None])

    @ti.kernel
    def eddy_viscosity(self):
        """Smagorinsky sub-particle-scale viscosity nu_t = (Cs l0)^2 |S|, |S| = sqrt(2 S:S),
        S = (grad u + grad u^T)/2 (Lo & Shao 2002, eq. 9; Gotoh et al. 2001).  grad u_i =
        sum_j V_j (u_j - u_i) (x) grad_i W_ij, walls and dummies at rest (the no-slip the
        laminar term assumes); the sum is not renormalised, so a particle at the free surface
        with a missing half of its support sees a smaller gradient (no spurious eddy
        viscosity from truncation)."""
        h, m, l2, nu = self.h[None], self.mass[None], self.smag_l2[None], self.nu[None]
        for iq in range(self.N):
            i = self.order[iq]
            self.nu_eff[i] = nu
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                gu = ti.Matrix([[0.0, 0.0], [0.0, 0.0]])      # gu[a, b] = d u_a / d x_b
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    rij = self.x[i] - self.x[j]
                    r = rij.norm()
                    if r < 2.0 * h and r > 0.0:
                        vj = ti.Vector([0.0, 0.0])
                        if self.kind[j] == FLUID:
                            vj = self.v[j]
                        gradw = dwdr_cubic(r, h) * rij / r
                        gu += (m / self.rho_of(j, self.rho)) * (vj - self.v[i]).outer_product(gradw)
                sxy = 0.5 * (gu[0, 1] + gu[1, 0])
                s_norm = ti.sqrt(2.0 * (gu[0, 0] ** 2 + gu[1, 1] ** 2 + 2.0 * sxy ** 2))
                nu_t = l2 * s_norm
                self.nu_eff[i] = nu + nu_t
                ti.atomic_max(self.max_nu_t[None], nu_t)

    @ti.func
    def wall_function(self, i, nu_i):
        """The log-law wall shear (Launder & Spalding 1974) of fluid particle i's pairs with
        walls: y = the distance to the nearest wall particle less dx/2 (the physical wall lies
        midway), u_t = the speed along the wall; u* from u_t/u* = ln(E y u*/nu)/kappa (smooth,
        kappa 0.41, E 8.4, i.e. B = 5.2) or ln(30 y/ks)/kappa (rough), the laminar
        u* = sqrt(nu u_t/y) where y+ < 11; then nu_wall = u*^2/(u_t K) (wall_shear_factor), at
        least the particle's own viscosity nu_i.  The no-slip term with nu_wall gives the wall
        the log law's shear.  Returns (nu_wall, the unit normal from the nearest wall
        particle, 0 where none is within 2h)."""
        h, nu, dx = self.h[None], self.nu[None], self.dx_f[None]
        ks, kw = self.roughness[None], self.wall_k[None]
        kappa, E = 0.41, 8.4
        nu_w = nu_i
        nrm = ti.Vector([0.0, 0.0])
        dmin = 1e30
        jw = -1
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            if self.kind[j] == WALL:
                d = (self.x[i] - self.x[j]).norm()
                if d < dmin:
                    dmin, jw = d, j
        if jw >= 0 and dmin < 2.0 * h:
            nrm = (self.x[i] - self.x[jw]) / dmin
            vt = self.v[i] - self.v[i].dot(nrm) * nrm
            ut = vt.norm()
            y = ti.max(dmin - 0.5 * dx, 0.5 * dx)
            if ut > 1e-12:
                us = ti.sqrt(nu * ut / y)                  # laminar sublayer
                if y * us / nu > 11.06:
                    if ks > 0.0:
                        us = kappa * ut / ti.max(ti.log(30.0 * y / ks), 1.0)
                    else:
                        # Newton on F(u) = u ln(E y u / nu) - kappa u_t: u <- (u + kappa
                        # u_t) / (ln(E y u / nu) + 1); F is convex and increasing, so the
                        # iterates fall monotonically onto the root after the first; 3-5
                        # iterations to 1e-14 where the fixed point took 30 (the log is the
                        # predictor's costliest term where a thin sheet covers the bed)
                        for _ in range(30):
                            un = (us + kappa * ut) / (ti.log(ti.max(E * y * us / nu, 2.72)) + 1.0)
                            step = ti.abs(un - us)
                            us = un
                            if step <= 1e-14 * un:
                                break
                nu_w = ti.max(nu_i, us * us / (ut * kw))
                ti.atomic_max(self.max_nu_wall[None], nu_w)
        return nu_w, nrm

    @ti.kernel
    def _predictor(self, dt: ti.f64, turbulent: ti.i32, log_wall: ti.i32):
        """u* = u_t + (g + nu lap u) dt, r* = r_t + u* dt (eqs. 11-12); Shao & Lo viscosity
        4 m_j (mu_i + mu_j) / (rho_i + rho_j)^2 (r.grad W)/(r^2 + eta^2) u_ij with mu = rho nu.
        With turbulence, nu_i = nu + nu_t,i of eddy_viscosity: the pair takes
        (nu_i + nu_j)/2, a wall or dummy neighbour the fluid particle's own nu_i; with the
        log-law wall shear a wall or dummy neighbour takes nu_wall,i of wall_function for
        the velocity along the wall (the normal part keeps nu_i)."""
        h, m, nu, eta2 = self.h[None], self.mass[None], self.nu[None], self.eta2[None]
        g = ti.Vector([0.0, -self.gravity[None]])
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                # the wall function's pair viscosity and wall normal first (in the same
                # particle loop: the neighbours it reads are the viscous sum's)
                nu_wall = nu
                if turbulent == 1:
                    nu_wall = self.nu_eff[i]
                nrm = ti.Vector([0.0, 0.0])
                if log_wall == 1:
                    nu_wall, nrm = self.wall_function(i, nu_wall)
                visc = ti.Vector([0.0, 0.0])
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    rij = self.x[i] - self.x[j]
                    r = rij.norm()
                    if r < 2.0 * h and r > 0.0:
                        rhoi, rhoj = self.rho[i], self.rho_of(j, self.rho)
                        nu_ij = nu
                        if turbulent == 1:
                            nu_ij = self.nu_eff[i]
                            if self.kind[j] == FLUID:
                                nu_ij = 0.5 * (self.nu_eff[i] + self.nu_eff[j])
                        f1 = 4.0 * m * (r * dwdr_cubic(r, h)) / ((rhoi + rhoj) * (r * r + eta2))
                        vj = ti.Vector([0.0, 0.0])    # no slip: walls are at rest
                        if self.kind[j] == FLUID:
                            vj = self.v[j]
                        visc += f1 * nu_ij * (self.v[i] - vj)
                        if log_wall == 1 and self.kind[j] != FLUID:
                            # the wall function's extra shear acts along the wall only
                            vt = self.v[i] - self.v[i].dot(nrm) * nrm
                            visc += f1 * (nu_wall - nu_ij) * vt
                a = g + visc
                ti.atomic_max(self.max_acc[None], a.norm())
                self.vs[i] = self.v[i] + a * dt
                self.xs[i] = self.x[i] + self.vs[i] * dt
