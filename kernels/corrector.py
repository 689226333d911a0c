"""Step 6 (method.md): the corrector, eqs. 18-19.

    u_{t+1} = u* - (1/rho) grad p dt,   r_{t+1} = r_t + (u_{t+1} + u_t)/2 dt  (eq. 19)

(r* + du** dt for a particle the wall contact stopped), with the pressure gradient of eq. 7
(symmetric) in the water and the kernel-corrected one of Bonet & Lok on free-surface
particles, and a wall-contact guard.  Where the free surface carries a Dirichlet value other
than 0 (free_surface_pressure extrapolated), the symmetric form takes that value as its
reference under the surface (docs/method.md, "Where the code departs from the paper").
"""

import taichi as ti

from .neighbours import NeighbourGrid
from .particles import FLUID
from .sph_kernel import GRADIENT_SUPPORT_DET, make_taichi_kernel_funcs
from .state import ParticleState, lattice_gradient_norm, scalar_field

w_cubic, dwdr_cubic = make_taichi_kernel_funcs()

@ti.data_oriented
class PressureCorrector:
    """u_{t+1}, r_{t+1} from u*, r* and p; the fluid's largest speed, kinetic energy and
    count as it goes."""

    def __init__(self, state: ParticleState, grid: NeighbourGrid, params, ppe, surface=None):
        prm = params
        fp = state.fp
        self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.h, self.mass, self.rho0 = state.h, state.mass, state.rho0
        self.x, self.v, self.xs, self.vs = state.x, state.v, state.xs, state.vs
        self.p, self.rho_star = state.p, state.rho_star
        self.kind, self.alive, self.free_surface = state.kind, state.alive, state.free_surface
        self.rho_of = state.rho_of
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr
        # density_error_correction "position": the error solve's p_err moves positions only
        self.split_error = ppe.split_error
        # (without it the gradient of p_err is not taken: p stands in as the second field)
        self.p_err = ppe.p_err if self.split_error else state.p
        self.contact = scalar_field(fp, prm.wall_contact * state.dx)
        # the symmetric gradient's reference where the surface cuts the support: the
        # surface particles' Dirichlet value (only differs from the paper's 0 with a
        # non-zero Dirichlet value, free_surface_pressure extrapolated)
        self.surface_reference = prm.free_surface_pressure == "extrapolated"
        self.p_known = state.p_known
        self.normal_surface_gradient = prm.surface_pressure_gradient == "normal"
        if self.normal_surface_gradient and surface is None:
            raise ValueError("surface_pressure_gradient 'normal' needs the FreeSurface component "
                             "(its surface_normal)")
        self.surface = surface        # the free surface's normal (FreeSurface.surface_normal)
        self.contacts = ti.field(ti.i32, shape=())
        # gradient_renormalisation: eq. 7 over the lattice reads a linear pressure at
        # lattice_gradient_norm (0.9908 at h = 1.2 dx), so water at rest needs a gradient
        # 0.9 % steeper than rho0 g to stand, and a tank's interior sits 0.43 % of
        # rho0 g H off hydrostatic; divided by it, the tank is within 0.01 %
        # (docs/notes/2026-12-24d_consistent_rows.md)
        self.gradient_scale = scalar_field(
            fp, 1.0 / lattice_gradient_norm(state.dx, state.h_val)
            if prm.gradient_renormalisation else 1.0)
        # the position correction's displacement: its largest length in one step (0: none),
        # and how many times (particle-steps) the guard or the limit held it
        self.max_shift = scalar_field(fp, (prm.position_correction_limit or 0.0) * state.dx)
        self.shift_held = ti.field(ti.i64, shape=())
        self.shift_limited = ti.field(ti.i64, shape=())
        self.max_speed = ti.field(fp, shape=())
        self.max_pressure = ti.field(fp, shape=())
        self.kinetic = ti.field(ti.f64, shape=())
        self.n_fluid_alive = ti.field(ti.i32, shape=())

    def correct(self, dt: float) -> float:
        """The corrector; returns the largest fluid speed."""
        self._corrector(dt)
        return float(self.max_speed[None])

    @ti.func
    def grad_p_symmetric(self, i, p: ti.template(), q: ti.template(), both: ti.template()):
        """(grad p / rho)_i = sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij (paper, eq. 7),
        and with `both` the same of q in the same pass over the neighbours; also whether a
        wall or dummy particle is nearer than the wall-contact distance."""
        h, m = self.h[None], self.mass[None]
        rhoi = self.rho_star[i]
        gp = ti.Vector([0.0, 0.0])
        gq = ti.Vector([0.0, 0.0])
        cut = ti.Vector([0.0, 0.0])     # sum_j m (1/rho_i^2 + 1/rho_j^2) grad_i W_ij
        w_fs = 0.0                      # Shepard sums of the surface neighbours' p_known
        p_fs = 0.0
        near_wall = 0
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            rij = self.xs[i] - self.xs[j]
            r = rij.norm()
            if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                rhoj = self.rho_of(j, self.rho_star)
                dw = dwdr_cubic(r, h)
                gp += m * (p[i] / (rhoi * rhoi) + p[j] / (rhoj * rhoj)) * dw / r * rij
                if ti.static(both):
                    gq += m * (q[i] / (rhoi * rhoi) + q[j] / (rhoj * rhoj)) * dw / r * rij
                if ti.static(self.surface_reference):
                    cut += m * (1.0 / (rhoi * rhoi) + 1.0 / (rhoj * rhoj)) * dw / r * rij
                    if self.kind[j] == FLUID and self.free_surface[j] == 1:
                        wj = w_cubic(r, h)
                        w_fs += wj
                        p_fs += wj * self.p_known[j]
            if self.kind[j] != FLUID and r < self.contact[None] and r > 0.0:
                near_wall = 1
        if ti.static(self.surface_reference):
            # the symmetric form's error where the free surface cuts the support is
            # 2 (p_i - p_ref) sum_j V_j grad W_ij / rho, p_ref the pressure it implies at the
            # surface particles' centres (0 in the paper's form); with a non-zero Dirichlet
            # value there (free_surface_pressure extrapolated) the reference is that value
            # (the surface neighbours' Shepard average), taken out of both pressures of
            # every pair of i: (p_i - p_ref)/rho_i^2 + (p_j - p_ref)/rho_j^2 (a constant
            # drops out of a full support unchanged)
            if w_fs > 0.0:
                gp -= (p_fs / w_fs) * cut
        c = self.gradient_scale[None]
        return gp * c, gq * c, near_wall

    @ti.func
    def grad_p_corrected(self, i, p: ti.template(), q: ti.template(), both: ti.template()):
        """(grad p / rho0)_i = B_i^-1 sum_j V_j (p_j - p_i) grad_i W_ij / rho0, with
        B_i = sum_j V_j (r_j - r_i) (x) grad_i W_ij (kernel gradient correction, Bonet & Lok
        1999, as in Lind et al. 2012): exact for a linear p even where the support is cut,
        so a free-surface particle (p = 0) feels the whole hydrostatic gradient, not half.
        With `both` the same of q in the same pass; also the wall-contact flag."""
        h, rho0 = self.h[None], self.rho0[None]
        vol = self.mass[None] / rho0
        s = ti.Vector([0.0, 0.0])
        sq = ti.Vector([0.0, 0.0])
        B = ti.Matrix([[0.0, 0.0], [0.0, 0.0]])
        near_wall = 0
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            rij = self.xs[i] - self.xs[j]
            r = rij.norm()
            if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                gw = dwdr_cubic(r, h) / r * rij
                s += vol * (p[j] - p[i]) * gw
                if ti.static(both):
                    sq += vol * (q[j] - q[i]) * gw
                B += vol * (-rij).outer_product(gw)
            if self.kind[j] != FLUID and r < self.contact[None] and r > 0.0:
                near_wall = 1
        det = B.determinant()
        gp, gq = s, sq
        if det > GRADIENT_SUPPORT_DET:   # too few neighbours to trust the correction: keep it plain
            Binv = B.inverse()
            gp, gq = Binv @ s, Binv @ sq
        return gp / rho0, gq / rho0, near_wall

    @ti.kernel
    def _corrector(self, dt: ti.f64):
        """u_{t+1} = u* - (1/rho) grad p dt; r_{t+1} = r_t + (u_{t+1} + u_t)/2 dt (eq. 19);
        with the position correction also r_{t+1} -= dt^2 (1/rho) grad p_err (both gradients
        in one pass over the neighbours)."""
        m = self.mass[None]
        self.max_speed[None] = 0.0
        self.max_pressure[None] = 0.0
        self.kinetic[None] = 0.0
        self.n_fluid_alive[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                gp = ti.Vector([0.0, 0.0])
                gq = ti.Vector([0.0, 0.0])
                near_wall = 0
                # the support cut by the free surface: the corrected form (a compound
                # condition: with the plain field test Taichi 1.7's IR verifier rejects the
                # two branches' tuple returns)
                if self.free_surface[i] == 1 and self.kind[i] == FLUID:
                    gp, gq, near_wall = self.grad_p_corrected(i, self.p, self.p_err,
                                                                    self.split_error)
                else:
                    gp, gq, near_wall = self.grad_p_symmetric(i, self.p, self.p_err,
                                                                    self.split_error)
                if ti.static(self.normal_surface_gradient):
                    # surface_pressure_gradient "normal": along a free surface p = 0, so the
                    # gradient there is normal to it; the tangential part a cut support
                    # leaves (the row below's pressure moved with the Dirichlet point) pulls
                    # a surface particle toward its neighbour and pairs the surface row
                    # (docs/notes/archive/pressure_field.md).  The velocity's gradient only: the
                    # position correction's displacement keeps its tangential part.
                    if self.free_surface[i] == 1:
                        n = self.surface.surface_normal(i)
                        gp = gp.dot(n) * n
                vnew = self.vs[i] - gp * dt
                # Wall contact: a particle within `contact` of a wall or dummy particle loses
                # the velocity component that closes the gap (an inelastic collision).  In
                # the flow the nearest wall particle is dx away and this never acts; it
                # stops a free-surface particle (p = 0, so no pressure force) from flying
                # through a dry wall whose particles also have p = 0.  (The gradients'
                # pass tells whether any such neighbour is there.)
                # The position correction's displacement -dt^2 grad p_err / rho is a velocity
                # -grad p_err dt given to the positions alone: the guard holds it as it holds
                # the velocity (a displacement that closes the gap to a wall is removed).
                wpos = -gq * dt
                held = 0
                hit = 0
                if near_wall == 1:
                    for k in range(self.nbr_count[i]):
                        j = self.nbr[i, k]
                        if self.kind[j] != FLUID:
                            rij = self.xs[i] - self.xs[j]
                            r = rij.norm()
                            if r < self.contact[None] and r > 0.0:
                                e = rij / r
                                vn = vnew.dot(e)
                                if vn < 0.0:
                                    vnew -= vn * e
                                    hit = 1
                                if ti.static(self.split_error):
                                    wn = wpos.dot(e)
                                    if wn < 0.0:
                                        wpos -= wn * e
                                        held = 1
                if hit == 1:
                    self.contacts[None] += 1
                if hit == 0:     # eq. 19 as printed
                    self.x[i] = self.x[i] + 0.5 * (vnew + self.v[i]) * dt
                else:                  # r* + du** dt: the positions the PPE made density-invariant
                    self.x[i] = self.x[i] + vnew * dt
                if ti.static(self.split_error):
                    # The limit: where the error's solve asks a particle to move more than
                    # max_shift in one step its correction is not converging (it overshoots
                    # and flips sign step after step: the dam break at beta 0.999, h/dx 1.0;
                    # docs/notes/archive/pressure_field.md); the limit keeps such a particle from crossing
                    # the wall-contact distance in one step, and is counted.
                    dr = wpos * dt
                    dn = dr.norm()
                    if self.max_shift[None] > 0.0 and dn > self.max_shift[None]:
                        dr *= self.max_shift[None] / dn
                        self.shift_limited[None] += 1
                    if held == 1:
                        self.shift_held[None] += 1
                    self.x[i] += dr
                self.v[i] = vnew
                sp = vnew.norm()
                ti.atomic_max(self.max_speed[None], sp)
                ti.atomic_max(self.max_pressure[None], self.p[i])
                self.kinetic[None] += ti.cast(0.5 * m * sp * sp, ti.f64)
                self.n_fluid_alive[None] += 1

    @ti.kernel
    def fluid_stats(self):
        """The largest fluid speed, kinetic energy and fluid count at the current state."""
        m = self.mass[None]
        self.max_speed[None] = 0.0
        self.kinetic[None] = 0.0
        self.n_fluid_alive[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                sp = self.v[i].norm()
                ti.atomic_max(self.max_speed[None], sp)
                self.kinetic[None] += ti.cast(0.5 * m * sp * sp, ti.f64)
                self.n_fluid_alive[None] += 1
