"""Fluid contact: two fluid particles that the predictor would bring nearer than
`fluid_contact` l0 lose their closing velocity (an inelastic collision, after step 3).

Why (measured on the sill at dx 0.025 with the hump's scheme, docs/notes/archive/pressure_field.md, "Spray
that collides"): a jet
reflected from the end wall (3.6 m/s) met the flow going the other way (2.7 m/s) in the
spray above the bed.  Both were free surface (p = 0: no pressure keeps free-surface
particles apart), closing at 5.9 m/s, 0.6 l0 in one step; at r* the cluster's summation
density read 1.06-1.12 rho0, the PPE put 60 kPa on it (hydrostatic there: 2 kPa), and the
corrector threw one particle out at 8.3 m/s (another run: 20.7 m/s, which then left the
domain and stopped the run).  The projection removes the whole density rise at r* in one
step, and near the surface most of that rise is the kernel support filling up as the
particles join, not compression: the step gave the cluster energy.  Particle methods
meet this with a collision model (e.g. Kruisbrink et al. 2018, J. Appl. Math. Phys. 6; the
wall-contact guard of the corrector is its wall form): a pair that would come within the contact distance loses the
part of its relative velocity that closes the gap, the pair's momentum kept, and the
projection then sees only the compression the flow makes.  In the bulk the pressure keeps
particles about l0 apart and no pair comes that close in a step.

For each fluid i, over the fluid neighbours j closing (w = (u*_i - u*_j).e < 0, with
e = (r_i - r_j)/|r_i - r_j| the line of centres at r_t) whose closest approach on the
predicted paths r + s u* dt, 0 <= s <= 1, comes within fluid_contact l0:
    u*_i <- u*_i - 1/2 sum_j w e        (each pair's closing speed removed, momentum kept)
    r*_i <- r_i + u*_i dt               (eq. 12 with the corrected u*)
evaluated from the predictor's u* for every pair at once (a Jacobi sweep: where one
particle meets several, their corrections add).

`pairs` says which pairs: "all"; "surface", a pair of which at least one was free surface at
the last step's classification (p = 0 imposed: nothing in the projection keeps it apart from
its neighbour); "surface_both", both were.  In the water below the surface the PPE holds the
particles apart itself.  Measured on the sill (docs/notes/archive/pressure_field.md, "fluid_contact_pairs"):
most contacts are surface pairs; no scope changes the reflected bore's height at G4, only
when its front passes.
"""

import taichi as ti

from .neighbours import NeighbourGrid
from .particles import FLUID
from .state import ParticleState, scalar_field


@ti.data_oriented
class FluidContact:
    """The inelastic fluid-fluid collision of closing pairs whose closest approach within the
    step comes nearer than `fluid_contact` l0 (applied to u* and r* after the predictor)."""

    PAIRS = {"all": 0, "surface": 1, "surface_both": 2}

    def __init__(self, state: ParticleState, grid: NeighbourGrid, fluid_contact: float,
                 pairs: str = "all"):
        if pairs not in self.PAIRS:
            raise ValueError(f"fluid_contact_pairs must be one of {sorted(self.PAIRS)}, "
                             f"got {pairs!r}")
        fp = state.fp
        self.N = state.N
        self.order = state.order
        self.x, self.xs, self.vs = state.x, state.xs, state.vs
        self.kind, self.alive = state.kind, state.alive
        self.free_surface = state.free_surface
        self.pairs = scalar_field(ti.i32, self.PAIRS[pairs])   # written with the solver's constants
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr
        self.distance = scalar_field(fp, fluid_contact * state.dx)
        self.dv = ti.Vector.field(2, fp, shape=state.N)
        self.hits = ti.field(ti.i64, shape=())      # particle-steps with a contact, this solver

    @ti.kernel
    def apply(self, dt: ti.f64):
        d = self.distance[None]
        pairs = self.pairs[None]
        for iq in range(self.N):
            i = self.order[iq]
            dv = ti.Vector([0.0, 0.0])
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    n_surface = self.free_surface[i] + self.free_surface[j]
                    scoped = pairs == 0 or (pairs == 1 and n_surface >= 1) or \
                        (pairs == 2 and n_surface == 2)
                    if self.kind[j] == FLUID and self.alive[j] == 1 and scoped:
                        rij = self.x[i] - self.x[j]
                        vij = self.vs[i] - self.vs[j]
                        closing = rij.dot(vij)
                        r = rij.norm()
                        if closing < 0.0 and r > 0.0:
                            # the pair's closest approach over the step on the predicted
                            # paths (a fast pair may pass through the contact distance, or
                            # each other, within one step)
                            s = ti.min(1.0, -closing / (vij.dot(vij) * dt))
                            if (rij + s * dt * vij).norm() < d:
                                e = rij / r
                                dv -= 0.5 * vij.dot(e) * e
            self.dv[i] = dv
        for iq in range(self.N):
            i = self.order[iq]
            if self.dv[i][0] != 0.0 or self.dv[i][1] != 0.0:
                self.vs[i] += self.dv[i]
                self.xs[i] = self.x[i] + self.vs[i] * dt
                self.hits[None] += 1
