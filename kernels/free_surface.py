"""Step 4 (method.md): the free surface and the particles that carry a PPE unknown.

A fluid particle is free surface (Dirichlet p = 0) where its predicted density rho* is below
beta rho0 (the paper's test, beta = 0.97).  A wall particle carries an unknown while fluid lies within 2h of
it and its own density shows no cut support (a wall at the waterline is free surface too).

The support test (surface_test "support", the isph scheme): a light particle whose kernel
support is whole is water that the step left a few per cent light, not a surface, and keeps
its unknown (fluid) or stays wet (wall): |grad C| h < SUPPORT_GRADIENT_MAX, grad C =
sum_j V_j grad_i W_ij over every alive neighbour (the lattice's surface row has 0.56, the row
below it 0.034), and rho* >= SUPPORT_DENSITY_FLOOR rho0 (a lone particle's grad C vanishes
too).  The density test alone marks such water as Dirichlet points that jump about inside
the water from step to step: the far wall's pressure in Lobovsky's dam break jumped by 0.42
rho g H RMS (docs/notes/2026-12-24f_wall_law_and_surface_test.md).  A wall particle at a
tank's waterline, most of its support wall, passes the test and stays wet; judging a wall
beside surface fluid by its density alone was measured and not kept: Lobovsky's jumps
0.078-0.081 -> 0.095-0.102 rho g H, and sensor 4's rise 0.21 in T early
(docs/notes/2026-12-25b_support_test_and_no_tension.md).  Water so unmarked can
be pulled into tension by the solve; the bound p >= 0 (the no_tension choice) gives it
p = 0 where it would be (kernels/linear_solver.py, solve_bounded).

The Dirichlet value of a free-surface particle (`free_surface_pressure`): "zero" (the paper)
puts p = 0 at the particle's centre, half a spacing inside the water, which under-presses a
tank at rest by rho0 g dx/2 everywhere; "extrapolated" puts p = 0 where the water ends, a
distance delta = dx/2 outward along the surface normal n = -grad C/|grad C|, by a first-order
extrapolation with the hydrostatic gradient: p_i = max(0, -delta rho0 n.g) (rho0 g dx/2 under
a level surface, 0 on a face that looks down, never a tension).  The gradient the momentum
equation gives, rho0 (g - a), with a_i the particle's acceleration over the last step, was
tried and measured: the lagged acceleration made the hump's reflected bore 30 % low at
x/h0 = 6 (docs/notes/archive/pressure_field.md).  With it, a dry wall particle that surface fluid touches
takes their values extended to it hydrostatically (below), and the corrector's symmetric
gradient takes the surface's value as its reference (kernels/corrector.py).
"""

import taichi as ti

from .neighbours import NeighbourGrid
from .particles import FLUID, WALL
from .sph_kernel import make_taichi_kernel_funcs
from .state import ParticleState, scalar_field

w_cubic, dwdr_cubic = make_taichi_kernel_funcs()

# the support test's bounds (measured on Lobovsky's far wall at H/50, the jumps at s1 with
# the density test 0.42 rho g H: |grad C| h below 0.1 / 0.2 / 0.3 gave 0.17 / 0.075 / 0.089;
# the floor 0.85 in place of 0.9 gave 0.081; docs/notes/2026-12-24f_wall_law_and_surface_test.md)
SUPPORT_GRADIENT_MAX = 0.2
SUPPORT_DENSITY_FLOOR = 0.9


@ti.data_oriented
class FreeSurface:
    """Sets state.free_surface and state.unknown from rho* and the list at r*."""

    def __init__(self, state: ParticleState, grid: NeighbourGrid, params):
        prm = params
        fp = state.fp
        self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.h, self.mass, self.rho0 = state.h, state.mass, state.rho0
        self.xs, self.rho_star = state.xs, state.rho_star
        self.kind, self.alive = state.kind, state.alive
        self.free_surface, self.unknown = state.free_surface, state.unknown
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr
        self.beta = scalar_field(fp, prm.beta)
        self.wet_by_surface = scalar_field(ti.i32, 1 if prm.wall_wet_by_surface else 0)
        self.n_fs = ti.field(ti.i32, shape=())
        self.extrapolate = 1 if prm.free_surface_pressure == "extrapolated" else 0
        self.gravity, self.dx_f = state.gravity, state.dx_f
        self.p_known = state.p_known
        self.support_test = 1 if prm.surface_test == "support" else 0

    def dirichlet_values(self):
        """The pressure of the free-surface particles (after classify); nothing to do for
        "zero", whose values stay 0."""
        if self.extrapolate:
            self._extrapolated_surface_pressure()

    @ti.func
    def support_gradient(self, i):
        """grad C = sum_j V_j grad_i W_ij over every alive neighbour within 2h at r* (wall and
        dummy particles fill the support like water): 0 in a whole support."""
        h = self.h[None]
        vol = self.mass[None] / self.rho0[None]
        gc = ti.Vector([0.0, 0.0])
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            rij = self.xs[i] - self.xs[j]
            r = rij.norm()
            if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                gc += vol * dwdr_cubic(r, h) / r * rij
        return gc

    @ti.func
    def light(self, i) -> ti.i32:
        """rho* < beta rho0 and, with the support test, a support that is not whole."""
        res = 0
        if self.rho_star[i] < self.beta[None] * self.rho0[None]:
            res = 1
            if ti.static(self.support_test):
                if self.support_gradient(i).norm() * self.h[None] < SUPPORT_GRADIENT_MAX and \
                        self.rho_star[i] >= SUPPORT_DENSITY_FLOOR * self.rho0[None]:
                    res = 0
        return res

    @ti.func
    def surface_normal(self, i):
        """n_i = -grad C / |grad C|, grad C = sum_j V_j grad_i W_ij over every alive neighbour
        within 2h at r* (wall and dummy particles fill the support like water); 0 where
        grad C vanishes.  The Dirichlet value's normal here, and the corrector's for
        surface_pressure_gradient "normal"."""
        gc = self.support_gradient(i)
        n = ti.Vector([0.0, 0.0])
        if gc.norm() > 0.0:
            n = -gc / gc.norm()
        return n

    @ti.kernel
    def _extrapolated_surface_pressure(self):
        """p_i = max(0, -delta rho0 n.g) on free-surface fluid, delta = dx/2,
        n = -grad C / |grad C|, grad C = sum_j V_j grad_i W_ij at r*; on dry wall particles
        the surface fluid's values extended hydrostatically; 0 elsewhere."""
        h, rho0 = self.h[None], self.rho0[None]
        g = ti.Vector([0.0, -self.gravity[None]])
        delta = 0.5 * self.dx_f[None]
        for iq in range(self.N):
            i = self.order[iq]
            self.p_known[i] = 0.0
            if self.free_surface[i] == 1:
                # n = 0 where grad C vanishes: the value stays 0 there
                n = self.surface_normal(i)
                self.p_known[i] = ti.max(0.0, -delta * rho0 * n.dot(g))
        # a dry wall particle (no unknown) that surface fluid touches takes their values
        # extended hydrostatically to it (Adami, Hu & Adams 2012, eq. 27, a wall at rest),
        # p_w = max(0, sum_s W_ws (p_s + rho0 g (y_s - y_w)) / sum_s W_ws), 0 without one:
        # with p = 0 there a sheet of surface particles on a dry bed would be pressed into
        # the bed by its own Dirichlet value
        for iq in range(self.N):
            i = self.order[iq]
            if self.kind[i] == WALL and self.alive[i] == 1 and self.unknown[i] == 0:
                ws = 0.0
                ps = 0.0
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    r = (self.xs[i] - self.xs[j]).norm()
                    if self.kind[j] == FLUID and self.alive[j] == 1 and \
                            self.free_surface[j] == 1 and r < 2.0 * h:
                        wj = w_cubic(r, h)
                        ws += wj
                        ps += wj * (self.p_known[j] + rho0 * self.gravity[None] *
                                    (self.xs[j][1] - self.xs[i][1]))
                if ws > 0.0:
                    self.p_known[i] = ti.max(0.0, ps / ws)

    @ti.kernel
    def classify(self):
        """Free surface: fluid with rho* < beta rho0 (p = 0, Dirichlet), with the support test
        only where its support is not whole (`light`).  A wall particle carries an unknown
        while a non-free-surface fluid particle is within 2h of it and it is not light
        itself."""
        h = self.h[None]
        self.n_fs[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            self.unknown[i] = 0
            self.free_surface[i] = 0
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                if self.light(i) == 1:
                    self.free_surface[i] = 1
                    self.n_fs[None] += 1
                else:
                    self.unknown[i] = 1
        for iq in range(self.N):
            i = self.order[iq]
            if self.kind[i] == WALL:
                wet = 0
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    if self.kind[j] == FLUID and self.alive[j] == 1 and \
                            (self.wet_by_surface[None] == 1 or self.free_surface[j] == 0):
                        if (self.xs[i] - self.xs[j]).norm() < 2.0 * h:
                            wet = 1
                # a wall particle at the waterline has a density deficit like a free-surface
                # particle (fluid missing from its support): it is free surface too
                if self.light(i) == 1:
                    wet = 0
                self.unknown[i] = wet
