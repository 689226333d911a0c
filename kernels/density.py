"""Steps 2 and 4 (method.md): the summation density, eq. 14."""

import taichi as ti

from .neighbours import NeighbourGrid
from .particles import DUMMY
from .sph_kernel import make_taichi_kernel_funcs
from .state import ParticleState

w_cubic, dwdr_cubic = make_taichi_kernel_funcs()


@ti.data_oriented
class SummationDensity:
    """rho_i = sum_j m_j W_ij at r_t (rho) or at r* (rho_star); dummies are skipped (the
    pair terms take rho0 for them)."""

    def __init__(self, state: ParticleState, grid: NeighbourGrid):
        self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.h, self.mass = state.h, state.mass
        self.alive, self.kind = state.alive, state.kind
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr

    @ti.kernel
    def compute(self, pos: ti.template(), out: ti.template()):
        """rho_i = sum_j m_j W_ij (eq. 14), over the neighbour list, self included."""
        h = self.h[None]
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] != DUMMY:
                s = w_cubic(0.0, h)
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    s += w_cubic((pos[i] - pos[j]).norm(), h)
                out[i] = self.mass[None] * s
