"""The open channel end: fluid that passes x = outlet_x leaves the computation for good.
Only a scene with an outlet builds this component (a closed box runs no outlet code)."""

import taichi as ti

from .particles import FLUID
from .state import ParticleState, scalar_field


@ti.data_oriented
class OpenEnd:
    def __init__(self, state: ParticleState, outlet_x: float):
        self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.x, self.v, self.p = state.x, state.v, state.p
        self.kind, self.alive = state.kind, state.alive
        self.outlet = scalar_field(state.fp, outlet_x)

    @ti.kernel
    def remove_outflow(self) -> ti.i32:
        """Fluid past the outlet leaves for good (no neighbours, no unknown); returns how
        many left this step."""
        nrem = 0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID and self.x[i][0] > self.outlet[None]:
                self.alive[i] = 0
                self.v[i] = ti.Vector([0.0, 0.0])
                self.p[i] = 0.0
                nrem += 1
        return nrem
