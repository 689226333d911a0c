"""The ISPH projection step (method.md, paper eqs. 10-20), all of it in Taichi fields and kernels.

One step, from positions r_t and velocities u_t:
  1. neighbour list at r_t (uniform grid, cells of 2h + skin, counting sort)
  2. rho^0 by summation (eq. 14 at r_t)
  3. predictor: u* = u_t + (g + nu lap u) dt, r* = r_t + u* dt (eqs. 11-12)
  4. predicted density rho* at r* (eq. 14); free surface where rho* < beta rho0
  5. PPE (eq. 17): div(1/rho* grad p) = (rho0 - rho*)/(rho0 dt^2), Shao & Lo Laplacian,
     solved by conjugate gradients (own implementation, persistent fields, warm start)
  6. corrector: u_{t+1} = u* - (1/rho) grad p dt; r_{t+1} = r_t + (u_{t+1} + u_t)/2 dt (eq. 19)
  7. next dt from eq. 20, a force criterion and a largest step.

Boundary rule (the issue asks to state it): wall particles carry PPE unknowns; a dummy
particle takes its wall particle's pressure plus the hydrostatic increment along the wall
normal, p_d = p_w + rho0 g.(r_d - r_w).  This is a Neumann condition dp/dn = rho0 g.n, the
one the momentum equation gives at a wall at rest; a plain copy (dp/dn = 0) would under-press
the bed by rho0 g dx per dummy row.  To keep the PPE matrix symmetric (CG needs it) the dummy
is eliminated from the quadratic form 1/2 sum_edges A_e (p_a - p_b)^2: an edge (i, d) becomes
an edge (i, w(d)) with the same weight and a constant moved to the right-hand side.
Wall particles solve the same density-invariant PPE, but their source is clipped to
compression only (a wall pushes, it never pulls): a wall particle next to a dry patch has a
summation density far below rho0 that is not a compression of the fluid.
"""


import math
import time
from dataclasses import dataclass, field

import numpy as np
import taichi as ti

from .particles import DUMMY, FLUID, WALL, ParticleSet
from .sph_kernel import make_taichi_kernel_funcs

w_cubic, dwdr_cubic = make_taichi_kernel_funcs()


def lattice_density(rho0, dx, h):
    """Summation density m sum_j W_ij of a particle inside a square lattice of spacing dx:
    the density the kernel assigns to water at rest (999.76 kg/m^3 at h = 1.2 dx, not rho0)."""
    from .sph_kernel import w_numpy
    k = np.arange(-4, 5)
    r = dx * np.hypot(*np.meshgrid(k, k))
    return float(rho0 * dx * dx * w_numpy(r, h).sum())


def wall_shear_factor(h_over_dx, dx, eta_over_h=0.1):
    """K [1/m] of the no-slip wall term: a uniform stream U over a straight wall of the scenes'
    lattice (wall row, dummy rows dx apart behind it, fluid rows from dx in front; the physical
    wall midway between the wall row and the first fluid row) feels, summed over the fluid
    rows, a shear stress tau = rho nu U K from the Shao & Lo term of _predictor.  A wall
    function that wants tau = rho u*^2 sets nu_wall = u*^2 / (U K)."""
    from .sph_kernel import dwdr_numpy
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


class SolverError(RuntimeError):
    """The step cannot go on (capacity overflow, NaN, escaped particles)."""


@dataclass
class SolverParams:
    rho0: float = 1000.0          # kg/m^3
    nu: float = 1.0e-6            # kinematic viscosity, m^2/s
    # sub-particle-scale turbulence (Lo & Shao 2002; Gotoh, Shibahara & Sakai 2001):
    # "none" (paper) or "smagorinsky": nu_t = (Cs l0)^2 |S| added to nu, particle by particle
    turbulence: str = "none"
    smagorinsky_cs: float = 0.12  # Cs (Lo & Shao 2002 use 0.12)
    # wall shear: "no_slip" (paper: the laminar term against walls at rest) or "log_law": the
    # fluid-wall pairs take the viscosity that makes the turbulent wall shear of the log law
    # (a wall function, Launder & Spalding 1974; in SPH Violeau & Issa 2007)
    wall_shear: str = "no_slip"
    wall_roughness: float = 0.0   # ks [m] of the log law; 0: hydraulically smooth
    g: float = 9.81               # m/s^2, acting along -y
    h_over_dx: float = 1.2        # h = 1.2 l0 (paper)
    beta: float = 0.97            # free surface where rho* < beta rho0
    cg_tol: float = 1.0e-6        # relative residual |b - A p| / |b|
    cg_max_iter: int = 1000
    courant: float = 0.1          # eq. 20: dt <= courant l0 / V_max (paper: 0.1)
    viscous_coef: float = 0.1     # eq. 20: dt <= viscous_coef l0^2 / nu (paper: 0.1)
    force_coef: float = 0.25      # dt <= force_coef sqrt(h / max|a|), a = g + viscous
    surface_coef: float = 0.02    # dt <= surface_coef sqrt(l0 / g): the free surface's limit
    dt_max: float = 0.005         # largest step, s
    dt: "float | None" = None     # fixed step in s; None for the adaptive step
    fixed_dt_check: str = "cut"   # a fixed dt above dt_limit(): "cut" to it, or "stop"
    fs_position_divergence: "float | None" = None  # also free surface where div r < this
    density_relaxation: float = 1.0   # alpha of the PPE source; 1 = paper's eq. 17
    # "symmetric" (paper, eq. 7), "corrected" (B^-1 sum V (p_j - p_i) grad W everywhere) or
    # "hybrid": symmetric, except corrected on free-surface particles
    pressure_gradient: str = "hybrid"
    position_update: str = "projected"    # "trapezoid" (eq. 19) or "projected" (r* + du** dt)
    wall_wet_by_surface: bool = True  # a wall under free-surface fluid only carries an unknown
    shifting: float = 0.0           # A of particle shifting D = A h |u| dt (0: off; Lind: 2)
    wall_contact: float = 0.75    # in l0: closing speed removed within this of a wall (0: off)
    cg_preconditioner: str = "jacobi"     # "jacobi" or "none"
    max_neighbours: int = 64      # capacity of a particle's neighbour list
    skin_over_dx: float = 0.6     # Verlet skin of the neighbour list, in l0
    negative_pressure: str = "keep"   # "keep" or "clip" (set p < 0 to 0 after the solve)
    precision: str = "f64"


@dataclass
class StepInfo:
    step: int
    t: float
    dt: float
    cg_iterations: int
    cg_residual: float
    cg_converged: bool
    n_fluid: int
    max_speed: float
    kinetic_energy: float
    n_free_surface: int
    list_rebuilds: int
    timings: dict = field(default_factory=dict)
    dt_cut: bool = False          # a fixed dt was above dt_limit() and was cut to it


@ti.data_oriented
class ISPHSolver:
    """Particle state and the ISPH step.  Create after ti.init (see kernels.runtime)."""

    def __init__(self, particles: ParticleSet, params: SolverParams | None = None):
        self.params = params or SolverParams()
        prm = self.params
        self.fp = ti.f64 if prm.precision == "f64" else ti.f32
        self.np_fp = np.float64 if prm.precision == "f64" else np.float32
        fp = self.fp
        ps = particles
        self.particles = ps
        self.N = n = ps.n
        self.dx = ps.dx
        self.h_val = prm.h_over_dx * ps.dx
        self.mass_val = prm.rho0 * ps.dx ** 2
        self.r_list = 2.0 * self.h_val + prm.skin_over_dx * ps.dx
        self.outlet_x = ps.outlet_x
        self.domain = ps.domain

        # grid
        xmin, xmax, ymin, ymax = ps.domain
        cs = self.r_list
        self.gnx = int(math.ceil((xmax - xmin) / cs)) + 1
        self.gny = int(math.ceil((ymax - ymin) / cs)) + 1
        self.ncell = self.gnx * self.gny

        # scalar parameters live in 0-D fields: Python attributes would freeze at compile
        def scalar(dtype, value):
            f = ti.field(dtype, shape=())
            f[None] = value
            return f
        self.h = scalar(fp, self.h_val)
        self.mass = scalar(fp, self.mass_val)
        self.rho0 = scalar(fp, prm.rho0)
        self.nu = scalar(fp, prm.nu)
        self.smag_l2 = scalar(fp, (prm.smagorinsky_cs * ps.dx) ** 2)   # (Cs l0)^2
        self.nu_eff = ti.field(fp, shape=n)      # nu + nu_t of each fluid particle
        self.max_nu_t = ti.field(fp, shape=())
        self.max_nu_wall = ti.field(fp, shape=())
        self.nu_wall = ti.field(fp, shape=n)     # the fluid-wall pair viscosity (log_law)
        self.wall_normal = ti.Vector.field(2, fp, shape=n)   # from the nearest wall particle
        self.roughness = scalar(fp, prm.wall_roughness)
        self.wall_k_val = wall_shear_factor(prm.h_over_dx, ps.dx)
        self.wall_k = scalar(fp, self.wall_k_val)
        self.gravity = scalar(fp, prm.g)
        self.beta = scalar(fp, prm.beta)
        self.fs_divr = scalar(fp, prm.fs_position_divergence or 0.0)
        self.contact = scalar(fp, prm.wall_contact * ps.dx)
        self.shift_coef = scalar(fp, prm.shifting)
        self.dx_f = scalar(fp, ps.dx)
        self.shift = ti.Vector.field(2, fp, shape=n)
        self.wet_by_surface = scalar(ti.i32, 1 if prm.wall_wet_by_surface else 0)
        self.contacts = ti.field(ti.i32, shape=())
        self.alpha = scalar(fp, prm.density_relaxation)
        self.rho_lattice_val = lattice_density(prm.rho0, ps.dx, self.h_val)
        self.rho_lattice = scalar(fp, self.rho_lattice_val)
        self.eta2 = scalar(fp, (0.1 * self.h_val) ** 2)
        self.rlist2 = scalar(fp, self.r_list ** 2)
        self.grid_origin = ti.Vector.field(2, fp, shape=())
        self.grid_origin[None] = [xmin, ymin]
        self.grid_hi = ti.Vector.field(2, fp, shape=())
        self.grid_hi[None] = [xmax, ymax]
        self.cell_size = scalar(fp, cs)
        self.outlet = scalar(fp, ps.outlet_x if ps.outlet_x is not None else 1e30)

        # particle fields
        vec = lambda: ti.Vector.field(2, fp, shape=n)
        sca = lambda: ti.field(fp, shape=n)
        self.x, self.xs, self.v, self.vs = vec(), vec(), vec(), vec()
        self.rho, self.rho_star, self.p = sca(), sca(), sca()
        self.c_dummy = sca()                       # p_d - p_w, hydrostatic along the normal
        self.kind = ti.field(ti.i32, shape=n)
        self.wall_of = ti.field(ti.i32, shape=n)
        self.alive = ti.field(ti.i32, shape=n)     # 0 once a particle left through the outlet
        self.free_surface = ti.field(ti.i32, shape=n)
        self.unknown = ti.field(ti.i32, shape=n)   # carries a PPE unknown

        # neighbour search
        self.cell_count = ti.field(ti.i32, shape=self.ncell)
        self.cell_start = ti.field(ti.i32, shape=self.ncell + 1)
        self.pcell = ti.field(ti.i32, shape=n)
        self.rank = ti.field(ti.i32, shape=n)
        self.sorted_idx = ti.field(ti.i32, shape=n)
        # capacity: the setting, or 1.5 times a lattice's count within 2h + skin if that is
        # more (h = 2 l0 has 69 lattice neighbours within 4.6 l0: 64 would overflow at once)
        r = self.r_list / ps.dx
        k = np.arange(-int(r) - 1, int(r) + 2)
        lattice = int(np.sum(k[:, None] ** 2 + k[None, :] ** 2 <= r * r))
        self.max_nbr = max(prm.max_neighbours, int(math.ceil(1.5 * lattice)))
        self.nbr_count = ti.field(ti.i32, shape=n)
        self.nbr = ti.field(ti.i32, shape=(n, self.max_nbr))

        # PPE rows: diag p_i - sum coef p_col = rhs
        self.max_row = self.max_nbr + 48
        self.row_count = ti.field(ti.i32, shape=n)
        self.row_col = ti.field(ti.i32, shape=(n, self.max_row))
        self.row_coef = ti.field(fp, shape=(n, self.max_row))
        self.diag, self.rhs = sca(), sca()
        self.dummy_compression = sca()   # on wall particles: sum of their dummies' rho* - rho_t
        # CG work vectors
        self.cg_r, self.cg_d, self.cg_q, self.cg_s, self.cg_u = sca(), sca(), sca(), sca(), sca()
        self.minv = sca()        # Jacobi preconditioner 1/diag (1 when preconditioning is off)
        self.jacobi = scalar(ti.i32, 1 if prm.cg_preconditioner == "jacobi" else 0)
        self.cg_rr = ti.field(ti.f64, shape=())
        self.cg_rr_new = ti.field(ti.f64, shape=())
        self.cg_dq = ti.field(ti.f64, shape=())
        self.cg_target2 = ti.field(ti.f64, shape=())
        self.cg_cap = ti.field(ti.i32, shape=())
        self.cg_iters = ti.field(ti.i32, shape=())
        self.cg_done = ti.field(ti.i32, shape=())
        self.cg_alpha = ti.field(ti.f64, shape=())
        self.cg_r2 = ti.field(ti.f64, shape=())
        self.cg_beta = ti.field(ti.f64, shape=())
        self.cg_batch = 8        # CG iterations per kernel launch

        # diagnostics
        self.overflow = ti.field(ti.i32, shape=())
        self.escaped = ti.field(ti.i32, shape=())
        self.removed = ti.field(ti.i32, shape=())
        self.max_disp = ti.field(fp, shape=())
        self.max_acc = ti.field(fp, shape=())
        self.max_speed = ti.field(fp, shape=())
        self.kinetic = ti.field(ti.f64, shape=())
        self.n_fluid_alive = ti.field(ti.i32, shape=())
        self.n_fs = ti.field(ti.i32, shape=())

        self.t = 0.0
        self.step_count = 0
        self.last_accel = prm.g
        self.last_vmax = None        # largest fluid speed, from the last corrector
        self.last_nu_t = 0.0         # largest eddy viscosity nu_t of the last step (0: laminar)
        self.last_nu_wall = 0.0      # largest fluid-wall pair viscosity nu_wall (log law)
        self.removed_total = 0
        self.load(ps)

    # ------------------------------------------------------------------ state I/O
    def load(self, ps: ParticleSet):
        """Copy a particle set into the fields (also used to restart)."""
        self.x.from_numpy(ps.x.astype(self.np_fp))
        self.xs.from_numpy(ps.x.astype(self.np_fp))
        self.v.from_numpy(ps.v.astype(self.np_fp))
        self.vs.from_numpy(ps.v.astype(self.np_fp))
        self.kind.from_numpy(ps.kind.astype(np.int32))
        self.wall_of.from_numpy(ps.wall_of.astype(np.int32))
        c = np.zeros(ps.n)
        d = ps.kind == DUMMY
        # p_d = p_w + rho0 g.(r_d - r_w), g = (0, -g)  ->  rho0 g (y_w - y_d)
        c[d] = self.params.rho0 * self.params.g * (ps.x[ps.wall_of[d], 1] - ps.x[d, 1])
        self.c_dummy.from_numpy(c.astype(self.np_fp))
        self.alive.from_numpy(np.ones(ps.n, dtype=np.int32))
        p0 = ps.pressure if ps.pressure is not None else np.zeros(ps.n)
        self.p.from_numpy(p0.astype(self.np_fp))
        self.rho.fill(self.params.rho0)
        self.rho_star.fill(self.params.rho0)
        self.free_surface.fill(0)
        self.unknown.fill(0)

    def state(self) -> dict:
        """Numpy copies of the fields a writer or a test needs."""
        return dict(x=self.x.to_numpy().astype(np.float64), v=self.v.to_numpy().astype(np.float64),
                    p=self.p.to_numpy().astype(np.float64),
                    rho=self.rho_star.to_numpy().astype(np.float64),
                    kind=self.kind.to_numpy(), alive=self.alive.to_numpy(),
                    free_surface=self.free_surface.to_numpy())

    def checkpoint(self) -> dict:
        """Everything the next step reads that is not rebuilt from the particle set: positions,
        velocities, the pressure (the CG warm start), the alive flags, the clock and the
        step-size memory.  restore(checkpoint()) continues the run as if never stopped."""
        return dict(x=self.x.to_numpy(), v=self.v.to_numpy(), p=self.p.to_numpy(),
                    alive=self.alive.to_numpy(), t=np.float64(self.t),
                    step_count=np.int64(self.step_count), last_accel=np.float64(self.last_accel),
                    last_vmax=np.float64(np.nan if self.last_vmax is None else self.last_vmax),
                    removed_total=np.int64(self.removed_total), n=np.int64(self.N),
                    last_nu_t=np.float64(self.last_nu_t),
                    last_nu_wall=np.float64(self.last_nu_wall))

    def restore(self, ck: dict):
        """Load a checkpoint() of a solver built from the same particle set."""
        if int(ck["n"]) != self.N:
            raise ValueError(f"checkpoint holds {int(ck['n'])} particles, this solver {self.N}")
        self.x.from_numpy(np.asarray(ck["x"]).astype(self.np_fp))
        self.v.from_numpy(np.asarray(ck["v"]).astype(self.np_fp))
        self.p.from_numpy(np.asarray(ck["p"]).astype(self.np_fp))
        self.alive.from_numpy(np.asarray(ck["alive"]).astype(np.int32))
        self.t = float(ck["t"])
        self.step_count = int(ck["step_count"])
        self.last_accel = float(ck["last_accel"])
        self.last_nu_t = float(ck.get("last_nu_t", 0.0))   # older checkpoints: laminar
        self.last_nu_wall = float(ck.get("last_nu_wall", 0.0))
        lv = float(ck["last_vmax"])
        self.last_vmax = None if math.isnan(lv) else lv
        self.removed_total = int(ck["removed_total"])

    # ------------------------------------------------------------------ neighbour search
    @ti.func
    def cell_of(self, r):
        rel = (r - self.grid_origin[None]) / self.cell_size[None]
        return ti.cast(ti.floor(rel[0]), ti.i32), ti.cast(ti.floor(rel[1]), ti.i32)

    @ti.kernel
    def _remove_outflow(self) -> ti.i32:
        """Open end: fluid past the outlet leaves for good (no neighbours, no unknown)."""
        nrem = 0
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] == FLUID and self.x[i][0] > self.outlet[None]:
                self.alive[i] = 0
                self.v[i] = ti.Vector([0.0, 0.0])
                self.p[i] = 0.0
                nrem += 1
        return nrem

    @ti.kernel
    def _bin_particles(self, pos: ti.template()):
        for c in range(self.ncell):
            self.cell_count[c] = 0
        for i in range(self.N):
            self.pcell[i] = -1
            if self.alive[i] == 1:
                cx, cy = self.cell_of(pos[i])
                if cx < 0 or cx >= self.gnx or cy < 0 or cy >= self.gny or ti.math.isnan(pos[i][0]) or ti.math.isnan(pos[i][1]):
                    self.escaped[None] += 1
                else:
                    c = cy * self.gnx + cx
                    self.pcell[i] = c
                    self.rank[i] = ti.atomic_add(self.cell_count[c], 1)

    @ti.kernel
    def _prefix_sum(self):
        ti.loop_config(serialize=True)
        for c in range(self.ncell):
            self.cell_start[c + 1] = self.cell_start[c] + self.cell_count[c]

    @ti.kernel
    def _scatter_sorted(self):
        for i in range(self.N):
            c = self.pcell[i]
            if c >= 0:
                self.sorted_idx[self.cell_start[c] + self.rank[i]] = i

    @ti.kernel
    def _fill_neighbours(self, pos: ti.template()):
        """Neighbours within 2h + skin of every particle."""
        for i in range(self.N):
            cnt = 0
            if self.alive[i] == 1 and self.pcell[i] >= 0:
                cx, cy = self.cell_of(pos[i])
                for ox, oy in ti.ndrange((-1, 2), (-1, 2)):
                    nx, ny = cx + ox, cy + oy
                    if 0 <= nx < self.gnx and 0 <= ny < self.gny:
                        c = ny * self.gnx + nx
                        for s in range(self.cell_start[c], self.cell_start[c + 1]):
                            j = self.sorted_idx[s]
                            if j != i:
                                d = pos[i] - pos[j]
                                if d.dot(d) < self.rlist2[None]:
                                    if cnt < self.max_nbr:
                                        self.nbr[i, cnt] = j
                                    else:
                                        self.overflow[None] = 1
                                    cnt += 1
            self.nbr_count[i] = ti.min(cnt, self.max_nbr)

    def build_neighbours(self, pos):
        self.cell_start[0] = 0
        self._bin_particles(pos)
        self._prefix_sum()
        self._scatter_sorted()
        self._fill_neighbours(pos)
        if self.overflow[None]:
            self.overflow[None] = 0
            raise SolverError(
                f"neighbour list overflow (more than {self.max_nbr} neighbours within "
                f"2h + skin): particles have clumped; raise max_neighbours or reduce dt")
        if self.escaped[None]:
            n = self.escaped[None]
            self.escaped[None] = 0
            raise SolverError(f"{n} particle(s) left the domain {self.domain} "
                              f"(NaN or escaped through a wall)")

    # ------------------------------------------------------------------ SPH sums
    @ti.kernel
    def _summation_density(self, pos: ti.template(), out: ti.template()):
        """rho_i = sum_j m_j W_ij (eq. 14), over the neighbour list, self included."""
        h = self.h[None]
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] != DUMMY:
                s = w_cubic(0.0, h)
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    s += w_cubic((pos[i] - pos[j]).norm(), h)
                out[i] = self.mass[None] * s

    @ti.func
    def rho_of(self, j, rho_field: ti.template()):
        """Density used in pair terms: summation for fluid, rho0 for rigid wall/dummy."""
        r = self.rho0[None]
        if self.kind[j] == FLUID:
            r = rho_field[j]
        return r

    @ti.kernel
    def _eddy_viscosity(self):
        """Smagorinsky sub-particle-scale viscosity nu_t = (Cs l0)^2 |S|, |S| = sqrt(2 S:S),
        S = (grad u + grad u^T)/2 (Lo & Shao 2002, eq. 9; Gotoh et al. 2001).  grad u_i =
        sum_j V_j (u_j - u_i) (x) grad_i W_ij, walls and dummies at rest (the no-slip the
        laminar term assumes); the sum is not renormalised, so a particle at the free surface
        with a missing half of its support sees a smaller gradient (no spurious eddy
        viscosity from truncation)."""
        h, m, l2, nu = self.h[None], self.mass[None], self.smag_l2[None], self.nu[None]
        for i in range(self.N):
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

    @ti.kernel
    def _wall_function(self, turbulent: ti.i32):
        """The log-law wall shear (Launder & Spalding 1974) for fluid-wall pairs: y = the
        distance to the nearest wall particle less dx/2 (the physical wall lies midway),
        u_t = the speed along the wall; u* from u_t/u* = ln(E y u*/nu)/kappa (smooth, kappa
        0.41, E 8.4, i.e. B = 5.2) or ln(30 y/ks)/kappa (rough), the laminar u* = sqrt(nu u_t/y)
        where y+ < 11; then nu_wall = u*^2/(u_t K) (wall_shear_factor), at least the particle's
        own viscosity.  The no-slip term with nu_wall gives the wall the log law's shear."""
        h, nu, dx = self.h[None], self.nu[None], self.dx_f[None]
        ks, kw = self.roughness[None], self.wall_k[None]
        kappa, E = 0.41, 8.4
        for i in range(self.N):
            nu_i = nu
            if turbulent == 1:
                nu_i = self.nu_eff[i]
            self.nu_wall[i] = nu_i
            self.wall_normal[i] = ti.Vector([0.0, 0.0])
            if self.alive[i] == 1 and self.kind[i] == FLUID:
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
                    self.wall_normal[i] = nrm
                    vt = self.v[i] - self.v[i].dot(nrm) * nrm
                    ut = vt.norm()
                    y = ti.max(dmin - 0.5 * dx, 0.5 * dx)
                    if ut > 1e-12:
                        us = ti.sqrt(nu * ut / y)                  # laminar sublayer
                        if y * us / nu > 11.06:
                            if ks > 0.0:
                                us = kappa * ut / ti.max(ti.log(30.0 * y / ks), 1.0)
                            else:
                                us = 0.05 * ut
                                for _ in range(30):               # fixed point, converges fast
                                    us = kappa * ut / ti.log(ti.max(E * y * us / nu, 2.72))
                        self.nu_wall[i] = ti.max(nu_i, us * us / (ut * kw))
                        ti.atomic_max(self.max_nu_wall[None], self.nu_wall[i])

    @ti.kernel
    def _predictor(self, dt: ti.f64, turbulent: ti.i32, log_wall: ti.i32):
        """u* = u_t + (g + nu lap u) dt, r* = r_t + u* dt (eqs. 11-12); Shao & Lo viscosity
        4 m_j (mu_i + mu_j) / (rho_i + rho_j)^2 (r.grad W)/(r^2 + eta^2) u_ij with mu = rho nu.
        With turbulence, nu_i = nu + nu_t,i of _eddy_viscosity: the pair takes
        (nu_i + nu_j)/2, a wall or dummy neighbour the fluid particle's own nu_i; with the
        log-law wall shear a wall or dummy neighbour takes nu_wall,i of _wall_function for
        the velocity along the wall (the normal part keeps nu_i)."""
        h, m, nu, eta2 = self.h[None], self.mass[None], self.nu[None], self.eta2[None]
        g = ti.Vector([0.0, -self.gravity[None]])
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] == FLUID:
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
                            nrm = self.wall_normal[i]
                            vt = self.v[i] - self.v[i].dot(nrm) * nrm
                            visc += f1 * (self.nu_wall[i] - nu_ij) * vt
                a = g + visc
                ti.atomic_max(self.max_acc[None], a.norm())
                self.vs[i] = self.v[i] + a * dt
                self.xs[i] = self.x[i] + self.vs[i] * dt
                ti.atomic_max(self.max_disp[None], (self.xs[i] - self.x[i]).norm())

    @ti.kernel
    def _copy_boundary_xs(self):
        for i in range(self.N):
            if self.kind[i] != FLUID:
                self.xs[i] = self.x[i]
                self.vs[i] = ti.Vector([0.0, 0.0])

    @ti.kernel
    def _classify(self):
        """Free surface: fluid with rho* < beta rho0 (p = 0, Dirichlet).  A wall particle
        carries an unknown while a non-free-surface fluid particle is within 2h of it and its
        own density is not below beta rho0."""
        h = self.h[None]
        self.n_fs[None] = 0
        for i in range(self.N):
            self.unknown[i] = 0
            self.free_surface[i] = 0
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                # divergence of position, sum_j V_j (r_j - r_i).grad_i W_ij: 2 in the bulk in
                # 2D, about 1 on a surface; a safeguard for a surface layer that has been
                # pressed into the layer below (its density then reads as bulk)
                divr = 0.0
                vol = self.mass[None] / self.rho0[None]
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    rij = self.xs[i] - self.xs[j]
                    r = rij.norm()
                    if r < 2.0 * h and r > 0.0:
                        divr += -vol * r * dwdr_cubic(r, h)
                if self.rho_star[i] < self.beta[None] * self.rho0[None] or divr < self.fs_divr[None]:
                    self.free_surface[i] = 1
                    self.n_fs[None] += 1
                else:
                    self.unknown[i] = 1
        for i in range(self.N):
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
                if self.rho_star[i] < self.beta[None] * self.rho0[None]:
                    wet = 0
                self.unknown[i] = wet

    @ti.func
    def ppe_coef(self, i, j, r):
        """V_i m_j 8/(rho_i + rho_j)^2 (-r_ij . grad W)/(r^2 + eta^2): Shao & Lo Laplacian
        (eq. 17) times -V_i, so that the matrix is symmetric positive definite."""
        m = self.mass[None]
        rs = self.rho_of(i, self.rho_star) + self.rho_of(j, self.rho_star)
        return (m * m / self.rho0[None]) * 8.0 / (rs * rs) * \
            (-r * dwdr_cubic(r, self.h[None])) / (r * r + self.eta2[None])

    @ti.kernel
    def _compress_dummies(self):
        """Galerkin elimination of the dummies (p_d = p_w + c_d) sums a dummy's PPE row into
        its wall particle's row: the wall row's source gains the dummy's compression
        rho*_d - rho_t,d = sum_fluid m (W(r*_i - r_d) - W(r_i - r_d)) (walls do not move)."""
        h, m = self.h[None], self.mass[None]
        for i in range(self.N):
            self.dummy_compression[i] = 0.0
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    if self.kind[j] == DUMMY:
                        dw = w_cubic((self.xs[i] - self.xs[j]).norm(), h) - \
                            w_cubic((self.x[i] - self.x[j]).norm(), h)
                        self.dummy_compression[self.wall_of[j]] += m * dw

    @ti.kernel
    def _assemble(self, dt: ti.f64):
        """PPE rows: diag_i p_i - sum_col coef p_col = rhs_i."""
        h, rho0 = self.h[None], self.rho0[None]
        vol = self.mass[None] / rho0
        for i in range(self.N):
            self.row_count[i] = 0
            self.diag[i] = 0.0
            self.rhs[i] = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1:
                diag = 0.0
                rhs = 0.0
                cnt = 0
                near_fs = 0
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    r = (self.xs[i] - self.xs[j]).norm()
                    if r < 2.0 * h and self.alive[j] == 1:
                        a = self.ppe_coef(i, j, r)
                        col = -1
                        if self.kind[j] == FLUID and self.free_surface[j] == 1:
                            near_fs = 1
                        if self.kind[j] == DUMMY:
                            w = self.wall_of[j]
                            if w != i:
                                diag += a
                                if self.unknown[w] == 1:
                                    col = w
                                    rhs += a * self.c_dummy[j]
                        else:
                            diag += a
                            if self.unknown[j] == 1:
                                col = j
                        if col >= 0:
                            if cnt < self.max_row:
                                self.row_col[i, cnt] = col
                                self.row_coef[i, cnt] = a
                            else:
                                self.overflow[None] = 1
                            cnt += 1
                # eq. 17 source (rho* - rho0)/(rho0 dt^2), split as the compression of this
                # step (rho* - rho_t) plus alpha times the error carried in (rho_t - rho0);
                # alpha = 1 is the paper's density-invariant source exactly
                # (the carried error is measured from the lattice density, so that water at
                # rest on a lattice has no source)
                # Near the free surface (a free-surface particle within 2h) the density deficit
                # is the cut kernel support, not an expansion: correcting it would pull the
                # surface down as a spurious tension, so only compression is corrected there.
                err = self.rho[i] - self.rho_lattice[None]
                if near_fs == 1 or self.kind[i] == WALL:
                    err = ti.max(err, 0.0)
                src = ((self.rho_star[i] - self.rho[i]) + self.dummy_compression[i] +
                       self.alpha[None] * err) / (rho0 * dt * dt)
                if self.kind[i] == WALL:
                    src = ti.max(src, 0.0)      # a wall pushes, it never pulls
                self.row_count[i] = ti.min(cnt, self.max_row)
                self.diag[i] = diag
                self.rhs[i] = rhs + vol * src

    @ti.kernel
    def _contract_dummies(self):
        """Rows of wall particles gain the edges of their dummies (Galerkin elimination of
        p_d = p_w(d) + c_d from the quadratic form 1/2 sum_edges A_e (P_a - P_b)^2).
        For an edge (i, d), row w = w(d) gets A (p_w + c_d - P_i), where P_i is p_i for an
        unknown, 0 for a Dirichlet particle, p_w(i) + c_i for a dummy of a wet wall."""
        h = self.h[None]
        for i in range(self.N):
            if self.alive[i] == 1:
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    if self.kind[j] == DUMMY:
                        w = self.wall_of[j]
                        r = (self.xs[i] - self.xs[j]).norm()
                        # unknown carried by P_i, and its constant
                        u = -1
                        ci = 0.0
                        if self.kind[i] == DUMMY:
                            if self.unknown[self.wall_of[i]] == 1:
                                u = self.wall_of[i]
                                ci = self.c_dummy[i]
                        elif self.unknown[i] == 1:
                            u = i
                        if self.unknown[w] == 1 and r < 2.0 * h and w != i and u != w and \
                                not (self.kind[i] == DUMMY and self.wall_of[i] == w):
                            a = self.ppe_coef(i, j, r)
                            self.diag[w] += a
                            self.rhs[w] += a * (ci - self.c_dummy[j])
                            if u >= 0:
                                s = ti.atomic_add(self.row_count[w], 1)
                                if s < self.max_row:
                                    self.row_col[w, s] = u
                                    self.row_coef[w, s] = a
                                else:
                                    self.overflow[None] = 1
        for i in range(self.N):
            self.row_count[i] = ti.min(self.row_count[i], self.max_row)

    # ------------------------------------------------------------------ conjugate gradients
    @ti.func
    def row_apply(self, i, v: ti.template()):
        """(A v)_i = diag_i v_i - sum_k coef_ik v_col(i,k): one row of the PPE matrix."""
        s = self.diag[i] * v[i]
        for k in range(self.row_count[i]):
            s -= self.row_coef[i, k] * v[self.row_col[i, k]]
        return s

    @ti.kernel
    def _matvec(self, src: ti.template(), dst: ti.template()) -> ti.f64:
        """dst = A src on unknown rows; returns src . dst."""
        acc = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1:
                s = self.row_apply(i, src)
                dst[i] = s
                acc += ti.cast(src[i] * s, ti.f64)
            else:
                dst[i] = 0.0
        return acc

    @ti.kernel
    def _zero_knowns(self):
        for i in range(self.N):
            if self.unknown[i] == 0:
                self.p[i] = 0.0

    @ti.kernel
    def _dot_rhs(self) -> ti.f64:
        acc = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1:
                acc += ti.cast(self.rhs[i] * self.rhs[i], ti.f64)
        return acc

    @ti.kernel
    def _cg_start(self):
        """r = b - A p (A p is in cg_q), u = M^-1 r, direction vectors zero; then
        w = A u (in cg_q), gamma = r.u, delta = w.u, and |r|^2 in cg_r2."""
        for i in range(self.N):
            ri = 0.0
            mi = 1.0
            if self.unknown[i] == 1:
                ri = self.rhs[i] - self.cg_q[i]
                if self.jacobi[None] == 1 and self.diag[i] > 0.0:
                    mi = 1.0 / self.diag[i]
            self.minv[i] = mi
            self.cg_r[i] = ri
            self.cg_u[i] = mi * ri
            self.cg_d[i] = 0.0
            self.cg_s[i] = 0.0
        self.cg_rr[None] = 0.0
        self.cg_dq[None] = 0.0
        self.cg_r2[None] = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1:
                w = self.row_apply(i, self.cg_u)
                self.cg_q[i] = w
                self.cg_rr[None] += ti.cast(self.cg_r[i] * self.cg_u[i], ti.f64)
                self.cg_dq[None] += ti.cast(w * self.cg_u[i], ti.f64)
                self.cg_r2[None] += ti.cast(self.cg_r[i] * self.cg_r[i], ti.f64)
            else:
                self.cg_q[i] = 0.0

    @ti.kernel
    def _cg_iterations(self, n_iter: ti.template()):
        """n_iter iterations of CG in the single-reduction form of Chronopoulos & Gear (1989):
        one matrix-vector product and both dot products in one loop, so an iteration is two
        parallel loops.  They all run in one launch (a launch costs ~10 us); top-level loops
        run one after the other, the scalar statements between them once.  After
        convergence the remaining iterations of the launch do nothing.
        State: r (cg_r), u = M^-1 r (cg_u), w = A u (cg_q), p (cg_d), s = A p (cg_s),
        gamma = r.u (cg_rr), delta = w.u (cg_dq), |r|^2 (cg_r2, the stopping test), alpha,
        beta."""
        for _ in ti.static(range(n_iter)):
            for i in range(self.N):
                if self.cg_done[None] == 0 and self.unknown[i] == 1:
                    pi = self.cg_u[i] + self.cg_beta[None] * self.cg_d[i]
                    si = self.cg_q[i] + self.cg_beta[None] * self.cg_s[i]
                    self.cg_d[i] = pi
                    self.cg_s[i] = si
                    self.p[i] += self.cg_alpha[None] * pi
                    ri = self.cg_r[i] - self.cg_alpha[None] * si
                    self.cg_r[i] = ri
                    self.cg_u[i] = self.minv[i] * ri
            gamma_old = self.cg_rr[None]
            if self.cg_done[None] == 0:
                self.cg_rr[None] = 0.0
                self.cg_dq[None] = 0.0
                self.cg_r2[None] = 0.0
            for i in range(self.N):
                if self.cg_done[None] == 0 and self.unknown[i] == 1:
                    w = self.row_apply(i, self.cg_u)
                    self.cg_q[i] = w
                    self.cg_rr[None] += ti.cast(self.cg_r[i] * self.cg_u[i], ti.f64)
                    self.cg_dq[None] += ti.cast(w * self.cg_u[i], ti.f64)
                    self.cg_r2[None] += ti.cast(self.cg_r[i] * self.cg_r[i], ti.f64)
            if self.cg_done[None] == 0:
                self.cg_iters[None] += 1
                gamma = self.cg_rr[None]
                if self.cg_r2[None] <= self.cg_target2[None] or self.cg_iters[None] >= self.cg_cap[None]:
                    self.cg_done[None] = 1
                else:
                    beta = gamma / gamma_old
                    den = self.cg_dq[None] - beta * gamma / self.cg_alpha[None]
                    if den > 0.0:
                        self.cg_beta[None] = beta
                        self.cg_alpha[None] = gamma / den
                    else:
                        self.cg_done[None] = 2      # breakdown: not SPD here

    def solve_pressure(self, tol: float, max_iter: int):
        """Conjugate gradients on A p = b, warm-started from the current p.
        Returns (iterations, relative residual |r|/|b|, converged)."""
        self._zero_knowns()
        bb = self._dot_rhs()
        if bb == 0.0:
            self.p.fill(0.0)
            return 0, 0.0, True
        self._matvec(self.p, self.cg_q)
        self._cg_start()
        rr, wr = self.cg_rr[None], self.cg_dq[None]
        r2 = self.cg_r2[None]
        self.cg_target2[None] = (tol * tol) * bb
        self.cg_cap[None] = max_iter
        self.cg_iters[None] = 0
        self.cg_done[None] = 1 if r2 <= tol * tol * bb else 0
        if not self.cg_done[None]:
            if not wr > 0.0:
                return 0, math.sqrt(r2 / bb), False
            self.cg_alpha[None] = rr / wr
            self.cg_beta[None] = 0.0
        while self.cg_done[None] == 0:
            self._cg_iterations(self.cg_batch)
        it = int(self.cg_iters[None])
        res = math.sqrt(max(self.cg_r2[None], 0.0) / bb)
        return it, res, bool(res <= tol)

    def true_residual(self) -> float:
        """|b - A p| / |b| recomputed from scratch (tests)."""
        self._matvec(self.p, self.cg_q)
        r = self.rhs.to_numpy() - self.cg_q.to_numpy()
        b = self.rhs.to_numpy()
        mask = self.unknown.to_numpy() == 1
        return float(np.linalg.norm(r[mask]) / np.linalg.norm(b[mask]))

    # ------------------------------------------------------------------ corrector
    @ti.kernel
    def _dummy_pressure(self, clip: ti.i32):
        for i in range(self.N):
            if clip == 1 and self.p[i] < 0.0:
                self.p[i] = 0.0
        for i in range(self.N):
            if self.kind[i] == DUMMY:
                w = self.wall_of[i]
                self.p[i] = 0.0
                if self.unknown[w] == 1:
                    self.p[i] = self.p[w] + self.c_dummy[i]

    @ti.func
    def grad_p_symmetric(self, i):
        """(grad p / rho)_i = sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij (paper, eq. 7)."""
        h, m = self.h[None], self.mass[None]
        rhoi = self.rho_star[i]
        gp = ti.Vector([0.0, 0.0])
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            rij = self.xs[i] - self.xs[j]
            r = rij.norm()
            if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                rhoj = self.rho_of(j, self.rho_star)
                gp += m * (self.p[i] / (rhoi * rhoi) + self.p[j] / (rhoj * rhoj)) * \
                    dwdr_cubic(r, h) / r * rij
        return gp

    @ti.func
    def grad_p_corrected(self, i):
        """(grad p / rho0)_i = B_i^-1 sum_j V_j (p_j - p_i) grad_i W_ij / rho0, with
        B_i = sum_j V_j (r_j - r_i) (x) grad_i W_ij (kernel gradient correction, Bonet & Lok
        1999, as in Lind et al. 2012): exact for a linear p even where the support is cut,
        so a free-surface particle (p = 0) feels the whole hydrostatic gradient, not half."""
        h, rho0 = self.h[None], self.rho0[None]
        vol = self.mass[None] / rho0
        s = ti.Vector([0.0, 0.0])
        B = ti.Matrix([[0.0, 0.0], [0.0, 0.0]])
        for k in range(self.nbr_count[i]):
            j = self.nbr[i, k]
            rij = self.xs[i] - self.xs[j]
            r = rij.norm()
            if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                gw = dwdr_cubic(r, h) / r * rij
                s += vol * (self.p[j] - self.p[i]) * gw
                B += vol * (-rij).outer_product(gw)
        det = B.determinant()
        gp = s
        if det > 0.25:        # too few neighbours to trust the correction: keep it plain
            gp = B.inverse() @ s
        return gp / rho0

    @ti.kernel
    def _corrector(self, dt: ti.f64, corrected: ti.i32, trapezoid: ti.i32):
        """u_{t+1} = u* - (1/rho) grad p dt; r_{t+1} = r_t + (u_{t+1} + u_t)/2 dt (eq. 19)."""
        m = self.mass[None]
        self.max_speed[None] = 0.0
        self.kinetic[None] = 0.0
        self.n_fluid_alive[None] = 0
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                gp = ti.Vector([0.0, 0.0])
                if corrected == 1 or (corrected == 2 and self.free_surface[i] == 1):
                    gp = self.grad_p_corrected(i)
                else:
                    gp = self.grad_p_symmetric(i)
                vnew = self.vs[i] - gp * dt
                # Wall contact: a particle within `contact` of a wall or dummy particle loses
                # the velocity component that closes the gap (an inelastic collision).  In
                # the flow the nearest wall particle is dx away and this never acts; it
                # stops a free-surface particle (p = 0, so no pressure force) from flying
                # through a dry wall whose particles also have p = 0.
                hit = 0
                if self.contact[None] > 0.0:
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
                if hit == 1:
                    self.contacts[None] += 1
                if trapezoid == 1 and hit == 0:     # eq. 19 as printed
                    self.x[i] = self.x[i] + 0.5 * (vnew + self.v[i]) * dt
                else:                  # r* + du** dt: the positions the PPE made density-invariant
                    self.x[i] = self.x[i] + vnew * dt
                self.v[i] = vnew
                sp = vnew.norm()
                ti.atomic_max(self.max_speed[None], sp)
                self.kinetic[None] += ti.cast(0.5 * m * sp * sp, ti.f64)
                self.n_fluid_alive[None] += 1

    @ti.kernel
    def _shift_particles(self, dt: ti.f64):
        """Fickian particle shifting (Xu et al. 2009; Lind et al. 2012): dr = -D grad C,
        grad C = sum_j V_j grad W_ij, D = A h |u_i| dt, at most 0.1 dx per step.  On free-
        surface particles and their neighbours only the component along the surface is kept
        (Lind's free-surface correction, n the outward normal -grad C/|grad C|), so the
        surface is not smeared outwards.  Positions only: velocities stay."""
        h = self.h[None]
        vol = self.mass[None] / self.rho0[None]
        for i in range(self.N):
            self.shift[i] = ti.Vector([0.0, 0.0])
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                gc = ti.Vector([0.0, 0.0])
                near_fs = self.free_surface[i]
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    rij = self.x[i] - self.x[j]
                    r = rij.norm()
                    if r < 2.0 * h and r > 0.0 and self.alive[j] == 1:
                        gc += vol * dwdr_cubic(r, h) / r * rij
                        if self.kind[j] == FLUID and self.free_surface[j] == 1:
                            near_fs = 1
                dr = -self.shift_coef[None] * h * self.v[i].norm() * dt * gc
                if near_fs == 1 and gc.norm() > 0.0:
                    n = -gc / gc.norm()
                    dr -= dr.dot(n) * n
                lim = 0.1 * self.dx_f[None]
                if dr.norm() > lim:
                    dr *= lim / dr.norm()
                self.shift[i] = dr
        for i in range(self.N):
            self.x[i] += self.shift[i]

    @ti.kernel
    def _fluid_stats(self):
        m = self.mass[None]
        self.max_speed[None] = 0.0
        self.kinetic[None] = 0.0
        self.n_fluid_alive[None] = 0
        for i in range(self.N):
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                sp = self.v[i].norm()
                ti.atomic_max(self.max_speed[None], sp)
                self.kinetic[None] += ti.cast(0.5 * m * sp * sp, ti.f64)
                self.n_fluid_alive[None] += 1

    @ti.kernel
    def _damp_fluid_velocity(self, factor: ti.f64):
        for i in range(self.N):
            if self.kind[i] == FLUID:
                self.v[i] *= factor

    def settle(self, duration: float, damping_time: float = 0.1) -> dict:
        """Relax the fluid particles marked in `particles.settle` to rest before t = 0.

        A body of water laid on a lattice is not at rest under the discrete scheme: where it
        is one or two particles deep (a thin pool, its edge on a slope) every particle is free
        surface (p = 0) and slides or sinks.  This runs the scheme on the marked particles
        alone (the other fluid particles are held out: not alive), with the velocities damped
        as v <- v exp(-dt / damping_time) every step, for `duration` seconds, then sets every
        velocity to zero and the clock back to 0.  The particles keep their settled
        positions; the held-out ones come back unchanged (with their initial pressure)."""
        if self.particles.settle is None:
            raise ValueError("the particle set marks no particles to settle")
        kind = self.particles.kind
        hold = (kind == FLUID) & ~self.particles.settle
        alive0, p0 = self.alive.to_numpy(), self.p.to_numpy()
        alive = alive0.copy()
        alive[hold] = 0
        self.alive.from_numpy(alive)
        steps, last_speed = 0, 0.0
        try:
            while self.t < duration - 1e-12:
                info = self.step()
                last_speed = info.max_speed
                if not math.isfinite(last_speed):
                    raise SolverError(f"settling: NaN at step {steps + 1}")
                self._damp_fluid_velocity(math.exp(-info.dt / damping_time))
                steps += 1
        finally:
            alive_now = self.alive.to_numpy()
            alive_now[hold] = alive0[hold]
            self.alive.from_numpy(alive_now)
            p = self.p.to_numpy()
            p[hold] = p0[hold]
            self.p.from_numpy(p)
            self._damp_fluid_velocity(0.0)
            self.t, self.step_count = 0.0, 0
            self.last_vmax, self.last_accel = None, self.params.g
        return {"duration_s": duration, "steps": steps, "last_max_speed": last_speed}

    # ------------------------------------------------------------------ time step
    def _largest_speed(self) -> float:
        """The largest fluid speed of the last corrector (measured here before the first step)."""
        if self.last_vmax is None:
            self._fluid_stats()
            self.last_vmax = float(self.max_speed[None])
        return self.last_vmax

    def stable_dt(self) -> float:
        """Eq. 20 with a force criterion, a free-surface criterion and a largest step:
        min(courant l0/V_max, viscous_coef l0^2/(nu + nu_t,max), force_coef sqrt(h/|a|max),
        surface_coef sqrt(l0/g), dt_max)."""
        prm = self.params
        vmax = self._largest_speed()
        cands = [prm.dt_max]
        if vmax > 0:
            cands.append(prm.courant * self.dx / vmax)
        nu = prm.nu + self.last_nu_t     # with turbulence: the last step's largest nu + nu_t
        if nu > 0:
            cands.append(prm.viscous_coef * self.dx ** 2 / nu)
        if self.last_nu_wall > 0:
            # the log-law wall term acts on fluid-wall pairs only: a decay du/dt = -lambda u
            # with lambda <= nu_wall K / dx (K dx = 0.92 at h = 1.2 dx), stable for
            # lambda dt < 2; 0.5 dx^2/nu_wall keeps lambda dt below 0.5
            cands.append(0.5 * self.dx ** 2 / self.last_nu_wall)
        if self.last_accel > 0:
            cands.append(prm.force_coef * math.sqrt(self.h_val / self.last_accel))
        if prm.surface_coef > 0 and prm.g > 0:
            # measured on the tank at rest (dx = 0.02 unless said): dt = 0.099 sqrt(l0/g)
            # (dx = 0.004) threw surface particles at 3.7 m/s within 0.05 s; at 0.044 the
            # surface layer's kinetic energy grew 50-fold between 3 s and 5 s (0.4 m/s); at
            # 0.03 it began to grow after 7 s; at 0.02 four 10-12 s runs of five held, one
            # broke up at 9-10 s: a smaller step delays the surface layer's break-up but does
            # not remove it (0.015 broke up at 8 s).  The force criterion allowed 0.12 sqrt(l0/g).
            cands.append(prm.surface_coef * math.sqrt(self.dx / prm.g))
        return min(cands)

    COURANT_LIMIT = 0.5     # the largest Courant number any step may take (the setting's cap)

    def dt_limit(self) -> float:
        """The largest step the scheme stands, whatever the settings: eq. 20 with the largest
        coefficients allowed (Courant 0.5, viscous 0.5) and the force criterion."""
        prm = self.params
        vmax = self._largest_speed()
        cands = [math.inf]
        if vmax > 0:
            cands.append(self.COURANT_LIMIT * self.dx / vmax)
        nu = prm.nu + self.last_nu_t
        if nu > 0:
            cands.append(0.5 * self.dx ** 2 / nu)
        if self.last_nu_wall > 0:
            cands.append(1.0 * self.dx ** 2 / self.last_nu_wall)
        if self.last_accel > 0:
            cands.append(prm.force_coef * math.sqrt(self.h_val / self.last_accel))
        return min(cands)

    def next_dt(self) -> tuple:
        """(dt, cut): the step the next step() takes by itself, the fixed dt or eq. 20's, and
        whether a fixed dt was cut to dt_limit().  Raises SolverError for a fixed dt above
        the limit with fixed_dt_check "stop"."""
        prm = self.params
        if prm.dt is None:
            return self.stable_dt(), False
        dt, lim = prm.dt, self.dt_limit()
        if dt <= lim:
            return dt, False
        if prm.fixed_dt_check == "stop":
            raise SolverError(
                f"the fixed dt = {dt:g} s exceeds the stability limit {lim:.3g} s "
                f"(eq. 20 at Courant {self.COURANT_LIMIT} with V_max = "
                f"{self.last_vmax:.3g} m/s, and the force criterion); set a smaller "
                f"'dt', dt=null for the adaptive step, or fixed_dt_check=cut")
        return lim, True

    def predict(self, dt: float):
        """The predictor with the viscosity the settings ask for (eqs. 11-12): the eddy
        viscosity and the wall function first where they are on, then u*, r*.  Needs the
        neighbour list and rho at r_t."""
        prm = self.params
        self.max_acc[None] = 0.0
        self.max_disp[None] = 0.0
        turbulent = 1 if prm.turbulence == "smagorinsky" else 0
        log_wall = 1 if prm.wall_shear == "log_law" else 0
        if turbulent:
            self.max_nu_t[None] = 0.0
            self._eddy_viscosity()
            self.last_nu_t = float(self.max_nu_t[None])
        if log_wall:
            self.max_nu_wall[None] = 0.0
            self._wall_function(turbulent)
            self.last_nu_wall = float(self.max_nu_wall[None])
        self._predictor(dt, turbulent, log_wall)

    def step(self, dt: float | None = None) -> StepInfo:
        """Advance one step of length dt (default: the fixed dt, else the adaptive one).
        A fixed dt above dt_limit() is cut to it (fixed_dt_check "cut", flagged in
        StepInfo.dt_cut) or stops the run with a SolverError ("stop")."""
        prm = self.params
        dt_cut = False
        if dt is None:
            dt, dt_cut = self.next_dt()
        tm = {}
        t0 = time.perf_counter()
        self.build_neighbours(self.x)
        ti.sync(); t1 = time.perf_counter(); tm["neighbours"] = t1 - t0

        self._summation_density(self.x, self.rho)
        self.predict(dt)
        ti.sync(); t2 = time.perf_counter(); tm["predictor"] = t2 - t1

        rebuilds = 0
        if self.max_disp[None] > 0.5 * prm.skin_over_dx * self.dx:
            self.build_neighbours(self.xs)   # the list at r_t no longer covers r*
            rebuilds = 1
        self._summation_density(self.xs, self.rho_star)
        self._classify()
        ti.sync(); t3 = time.perf_counter(); tm["density"] = t3 - t2

        self._compress_dummies()
        self._assemble(dt)
        self._contract_dummies()
        if self.overflow[None]:
            self.overflow[None] = 0
            raise SolverError(f"PPE row overflow (more than {self.max_row} entries)")
        ti.sync(); t4 = time.perf_counter(); tm["ppe_setup"] = t4 - t3

        it, res, ok = self.solve_pressure(prm.cg_tol, prm.cg_max_iter)
        ti.sync(); t5 = time.perf_counter(); tm["cg"] = t5 - t4

        self._dummy_pressure(1 if prm.negative_pressure == "clip" else 0)
        self._corrector(dt, {"symmetric": 0, "corrected": 1, "hybrid": 2}[prm.pressure_gradient],
                        1 if prm.position_update == "trapezoid" else 0)
        vmax = float(self.max_speed[None])
        ti.sync(); t6 = time.perf_counter(); tm["corrector"] = t6 - t5

        if prm.shifting > 0.0:
            self._shift_particles(dt)
        removed_now = 0
        if self.outlet_x is not None:     # open end: what passed it leaves before anyone looks
            removed_now = self._remove_outflow()
            self.removed_total += removed_now
        self.last_accel = float(self.max_acc[None])
        self.last_vmax = vmax
        self.t += dt
        self.step_count += 1
        return StepInfo(step=self.step_count, t=self.t, dt=dt, cg_iterations=it,
                        cg_residual=res, cg_converged=ok,
                        n_fluid=int(self.n_fluid_alive[None]) - removed_now, max_speed=vmax,
                        kinetic_energy=float(self.kinetic[None]),
                        n_free_surface=int(self.n_fs[None]), list_rebuilds=rebuilds,
                        timings=tm, dt_cut=dt_cut)
