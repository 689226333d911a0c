"""Step 1 (method.md): the neighbour list, on a uniform grid of cells 2h + skin wide.

Particles are binned by a counting sort (count per cell, prefix sum, scatter); each alive
particle's list holds every alive j != i within r_list = 2h + skin (a Verlet list: it stays
valid while no particle has moved more than skin/2, so `ensure` builds it again only when a
particle has moved that far since the last build, or a particle was added; one that left, at
an open end, is taken out of the lists instead: `drop_departed`).  The grid spans the
particle set's domain; a particle outside it (or NaN) has escaped, which stops the step.
"""

import math

import taichi as ti

from .capacity import neighbour_capacity
from .scan import ExclusiveScan
from .state import (ParticleState, SolverError, scalar_field, set_when_placed,
                    write_pending_values)


@ti.data_oriented
class NeighbourGrid:
    """Cell grid and fixed-capacity neighbour lists (nbr_count[i], nbr[i, k])."""

    def __init__(self, state: ParticleState, domain, skin_over_dx: float, max_neighbours: int):
        fp = state.fp
        self.N = n = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.alive = state.alive
        self.domain = domain
        self.r_list = 2.0 * state.h_val + skin_over_dx * state.dx
        xmin, xmax, ymin, ymax = domain
        cs = self.r_list
        self.gnx = int(math.ceil((xmax - xmin) / cs)) + 1
        self.gny = int(math.ceil((ymax - ymin) / cs)) + 1
        self.ncell = self.gnx * self.gny
        self.rlist2 = scalar_field(fp, self.r_list ** 2)
        self.grid_origin = ti.Vector.field(2, fp, shape=())
        set_when_placed(self.grid_origin, [xmin, ymin])
        self.cell_size = scalar_field(fp, cs)

        self.cell_count = ti.field(ti.i32, shape=self.ncell)
        self.cell_start = ti.field(ti.i32, shape=self.ncell + 1)
        self.cell_scan = ExclusiveScan(self.ncell)
        self.pcell = ti.field(ti.i32, shape=n)
        self.rank = ti.field(ti.i32, shape=n)
        self.sorted_idx = ti.field(ti.i32, shape=n)
        self.max_nbr = neighbour_capacity(self.r_list / state.dx, max_neighbours)
        self.nbr_count = ti.field(ti.i32, shape=n)
        self.nbr = ti.field(ti.i32, shape=(n, self.max_nbr))
        self.overflow = ti.field(ti.i32, shape=())
        self.escaped = ti.field(ti.i32, shape=())
        # the positions and alive flags at the last build (what `ensure` measures against)
        self.half_skin = 0.5 * skin_over_dx * state.dx
        self.x_built = ti.Vector.field(2, fp, shape=n)
        self.alive_built = ti.field(ti.i32, shape=n)
        self.built = False
        self.builds = 0                  # lists built since the solver was made

    @ti.func
    def cell_of(self, r):
        rel = (r - self.grid_origin[None]) / self.cell_size[None]
        return ti.cast(ti.floor(rel[0]), ti.i32), ti.cast(ti.floor(rel[1]), ti.i32)

    @ti.kernel
    def _bin_particles(self, pos: ti.template()):
        for c in range(self.ncell):
            self.cell_count[c] = 0
        for iq in range(self.N):
            i = self.order[iq]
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
        """cell_start: the exclusive prefix sum of the cells' counts (kernels/scan.py)."""
        self.cell_scan.scan(self.cell_count, self.cell_start)

    @ti.kernel
    def _scatter_sorted(self):
        for iq in range(self.N):
            i = self.order[iq]
            c = self.pcell[i]
            if c >= 0:
                self.sorted_idx[self.cell_start[c] + self.rank[i]] = i

    @ti.kernel
    def _fill_neighbours(self, pos: ti.template()):
        """Neighbours within 2h + skin of every particle."""
        for iq in range(self.N):
            i = self.order[iq]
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

    @ti.kernel
    def _move_since_build(self, pos: ti.template()) -> ti.f64:
        """The largest distance an alive particle has moved since the last build; infinity
        where one was added or removed since (or a position is NaN)."""
        d = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] != self.alive_built[i]:
                ti.atomic_max(d, ti.math.inf)
            elif self.alive[i] == 1:
                m = (pos[i] - self.x_built[i]).norm()
                if ti.math.isnan(m):
                    m = ti.math.inf
                ti.atomic_max(d, ti.cast(m, ti.f64))
        return d

    @ti.kernel
    def _drop_departed(self):
        """The particles that left since the last build (alive 0, alive_built 1) taken out of
        every list, the others' order kept, and marked as not alive at the build (so that
        `covers` compares the alive flags after the drop)."""
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1:
                n = self.nbr_count[i]
                keep = 0
                for k in range(n):
                    j = self.nbr[i, k]
                    if self.alive[j] == 1:
                        self.nbr[i, keep] = j
                        keep += 1
                self.nbr_count[i] = keep
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 0 and self.alive_built[i] == 1:
                self.nbr_count[i] = 0
                self.alive_built[i] = 0

    def drop_departed(self):
        """After particles have left (the open end): the lists without them, still valid
        where they were (no pair appears when a particle goes), so `ensure` need not build
        them again.  A particle added since the build still makes it build."""
        if self.built:
            self._drop_departed()

    def covers(self, pos) -> bool:
        """Whether the last build's lists still hold every pair within 2h at `pos`."""
        return self.built and self._move_since_build(pos) <= self.half_skin

    def ensure(self, pos) -> bool:
        """The lists valid at `pos`: built again unless the last build covers it (`covers`).
        Returns whether it built."""
        if self.covers(pos):
            return False
        self.build(pos)
        return True

    @ti.kernel
    def _take_positions(self, pos: ti.template()):
        for iq in range(self.N):
            i = self.order[iq]
            self.x_built[i] = pos[i]
            self.alive_built[i] = self.alive[i]

    def build(self, pos):
        """The lists at positions `pos` (the state's x or xs); SolverError on overflow or
        an escaped particle.  The positions are copied first and the lists built from the
        copy, so the binning kernels are compiled once, whichever field `pos` is."""
        write_pending_values()
        self._take_positions(pos)
        self._bin_particles(self.x_built)
        self._prefix_sum()
        self._scatter_sorted()
        self._fill_neighbours(self.x_built)
        self.built = True
        self.builds += 1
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
