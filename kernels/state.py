"""The particle state every component of the step reads and writes (Taichi fields).

Positions and velocities at r_t (x, v) and at the predicted r* (xs, vs), the densities rho_t
(rho) and rho* (rho_star), the pressure, the particle kinds and flags, and the run's
constants as 0-D fields (a Python attribute read inside a kernel would freeze at compile).
Components (neighbours, viscosity, free surface, PPE, linear solver, corrector, shifting)
bind the fields they use in their own __init__, so each one's inputs are listed there.
"""

import numpy as np
import taichi as ti

from .particles import DUMMY, FLUID, ParticleSet
from .runtime import parallel_threads
from .sph_kernel import dwdr_numpy, w_numpy


class SolverError(RuntimeError):
    """The step cannot go on (capacity overflow, NaN, escaped particles)."""


_PENDING_VALUES = []   # (field, value) made by scalar_field / set_when_placed, not yet written


def scalar_field(dtype, value):
    """A 0-D field that will hold `value`: a constant a kernel reads at run time.  The value
    is written by write_pending_values() (the solver calls it before its first launch; so do
    ParticleState.load and NeighbourGrid.build): writing a field places every field made so
    far in one SNode tree and starts another, Taichi allows 512 trees a runtime, and writing
    each constant at once made ~26 trees a solver (the 22nd solver of a process crashed)."""
    f = ti.field(dtype, shape=())
    _PENDING_VALUES.append((f, value))
    return f


def set_when_placed(field, value):
    """field[None] = value, deferred like scalar_field's."""
    _PENDING_VALUES.append((field, value))


def write_pending_values():
    """Write the values of the fields made since the last call (see scalar_field)."""
    while _PENDING_VALUES:
        f, v = _PENDING_VALUES.pop(0)
        f[None] = v


def forget_pending_values():
    """After ti.reset(): the fields of the old runtime are gone."""
    _PENDING_VALUES.clear()


def loop_order(n: int, threads: int, block: int = 64) -> np.ndarray:
    """The order in which a particle loop visits the particles: loop slot q handles particle
    order[q].  Taichi's CPU backend splits a parallel range-for into one contiguous share a
    thread (measured on 1.7.4: a loop whose first half holds all the work runs no faster on
    2 threads than on 1, whatever block_dim), and a particle set is laid out fluid first,
    walls and dummies after, in the scene's order: on the hump one thread held nearly all
    the fluid, and once the front had left through the open end all of it (every kernel as
    slow on 2 threads as on 1).  Dealing blocks of `block` consecutive particles to the
    threads in turn (block b to share b mod threads) gives every share a sample of the whole
    set at every moment, and keeps each block's memory contiguous (no two threads writing
    one cache line).  threads = 1 (or a GPU) gives the identity: the arithmetic is that of
    the loop in index order."""
    if threads <= 1 or n <= block:
        return np.arange(n, dtype=np.int32)
    nb = -(-n // block)
    blocks = [b for t in range(threads) for b in range(t, nb, threads)]
    return np.concatenate([np.arange(b * block, min(n, (b + 1) * block))
                           for b in blocks]).astype(np.int32)


def lattice_density(rho0, dx, h):
    """Summation density m sum_j W_ij of a particle inside a square lattice of spacing dx:
    the density the kernel assigns to water at rest (999.76 kg/m^3 at h = 1.2 dx, not rho0)."""
    k = np.arange(-4, 5)
    r = dx * np.hypot(*np.meshgrid(k, k))
    return float(rho0 * dx * dx * w_numpy(r, h).sum())


def lattice_gradient_norm(dx, h):
    """sum_j V_j (x_j - x_i)^2 |W'(r_ij)| / r_ij over a square lattice of spacing dx: the factor by
    which eq. 7's symmetric gradient reads a linear pressure there (0.9908 at h = 1.2 dx, the
    cubic spline; 1 for the exact kernel integral)."""
    k = dx * np.arange(-4, 5)
    x, y = (a.ravel() for a in np.meshgrid(k, k))
    r = np.hypot(x, y)
    m = r > 0
    return float(np.sum(dx * dx * x[m] ** 2 / r[m] * -dwdr_numpy(r[m], h)))


@ti.data_oriented
class ParticleState:
    """Fields of N particles (fluid, wall, dummy) and the constants of the run."""

    def __init__(self, particles: ParticleSet, params):
        prm = params
        self.fp = fp = ti.f64 if prm.precision == "f64" else ti.f32
        self.np_fp = np.float64 if prm.precision == "f64" else np.float32
        ps = particles
        self.N = n = ps.n
        self.dx = ps.dx
        self.h_val = prm.h_over_dx * ps.dx
        self.mass_val = prm.rho0 * ps.dx ** 2
        self.rho0_val, self.g_val = prm.rho0, prm.g

        self.h = scalar_field(fp, self.h_val)
        self.mass = scalar_field(fp, self.mass_val)
        self.rho0 = scalar_field(fp, prm.rho0)
        self.gravity = scalar_field(fp, prm.g)
        self.dx_f = scalar_field(fp, ps.dx)
        self.eta2 = scalar_field(fp, (0.1 * self.h_val) ** 2)   # eta = 0.1 h (eq. 8, 17)

        vec = lambda: ti.Vector.field(2, fp, shape=n)  # noqa: E731
        sca = lambda: ti.field(fp, shape=n)            # noqa: E731
        self.x, self.xs, self.v, self.vs = vec(), vec(), vec(), vec()
        self.rho, self.rho_star, self.p = sca(), sca(), sca()
        self.c_dummy = sca()                       # p_d - p_w, hydrostatic along the normal
        self.kind = ti.field(ti.i32, shape=n)
        self.wall_of = ti.field(ti.i32, shape=n)
        self.alive = ti.field(ti.i32, shape=n)     # 0 once a particle left through the outlet
        self.free_surface = ti.field(ti.i32, shape=n)
        self.unknown = ti.field(ti.i32, shape=n)   # carries a PPE unknown
        self.p_known = sca()     # the pressure of a particle without an unknown (Dirichlet)
        # the particle loops visit particle order[q] at slot q (loop_order: the threads'
        # shares balanced); every kernel's `for iq in range(N): i = order[iq]`
        self.order = ti.field(ti.i32, shape=n)

    def load(self, ps: ParticleSet):
        """Copy a particle set into the fields (also used to restart)."""
        write_pending_values()
        self.x.from_numpy(ps.x.astype(self.np_fp))
        self.xs.from_numpy(ps.x.astype(self.np_fp))
        self.v.from_numpy(ps.v.astype(self.np_fp))
        self.vs.from_numpy(ps.v.astype(self.np_fp))
        self.kind.from_numpy(ps.kind.astype(np.int32))
        self.wall_of.from_numpy(ps.wall_of.astype(np.int32))
        c = np.zeros(ps.n)
        d = ps.kind == DUMMY
        # p_d = p_w + rho0 g.(r_d - r_w), g = (0, -g)  ->  rho0 g (y_w - y_d)
        c[d] = self.rho0_val * self.g_val * (ps.x[ps.wall_of[d], 1] - ps.x[d, 1])
        self.c_dummy.from_numpy(c.astype(self.np_fp))
        self.alive.from_numpy(np.ones(ps.n, dtype=np.int32))
        p0 = ps.pressure if ps.pressure is not None else np.zeros(ps.n)
        self.p.from_numpy(p0.astype(self.np_fp))
        self.rho.fill(self.rho0_val)
        self.rho_star.fill(self.rho0_val)
        self.free_surface.fill(0)
        self.unknown.fill(0)
        self.p_known.fill(0.0)
        self.order.from_numpy(loop_order(ps.n, parallel_threads()))

    @ti.func
    def rho_of(self, j, rho_field: ti.template()):
        """Density used in pair terms: summation for fluid, rho0 for rigid wall/dummy."""
        r = self.rho0[None]
        if self.kind[j] == FLUID:
            r = rho_field[j]
        return r
