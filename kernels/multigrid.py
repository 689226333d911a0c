"""Step 5 (method.md): a multigrid preconditioner for the PPE's conjugate gradients, built on
the background cells of the neighbour search.

Aggregation multigrid (Osaki, Morikawa & Asai's background-cell multigrid for ISPH; the
aggregation form of Vanek, Mandel & Brezina 1996 without the prolongator smoothing):
- level 1 aggregates the PPE's unknowns by the neighbour grid's cell (2h + skin wide, so about
  9 particles a cell); level l+1 aggregates 2 x 2 cells of level l;
- the prolongation P is piecewise constant (a cell's value to each of its members) and the
  coarse operator is Galerkin's, A_c = P^T A P: A_c(I, J) = sum over i in I, j in J of A_ij.
  On cells it is a 5 x 5 stencil (a PPE row reaches at most two cells: 2h for fluid pairs,
  a little more through the dummies' elimination); an entry beyond is dropped together with
  its pair, which keeps A_c a diagonally dominant M-matrix (symmetric positive definite);
- a symmetric V-cycle: one damped Jacobi sweep (omega 0.9) before and one after the coarse
  correction on every level, the correction scaled by theta = 1.5 (piecewise-constant
  interpolation overestimates the energy of smooth errors, Braess 1995; 1.3-1.9 is usual);
  omega and theta were chosen on the bench's dam break at l0 = 0.014 (CG iterations to 1e-6
  a step: omega 0.67/0.85/0.95 at theta 1.4: 15.4/13.0/12.2; theta 1.0/1.4/1.8 at omega
  0.85: 16.8/13.0/14.5; Jacobi: 135).  Jacobi is convergent for omega < 1 on this
  diagonally dominant M-matrix and the correction for theta < 2, so M stays SPD; the coarsest
  level (at most `coarse_cells` cells) solved exactly by a dense Cholesky factorisation.
The V-cycle is a fixed symmetric linear operator, so CG stays CG.  Every field is allocated
once; the cycle is a Taichi function inlined into the CG kernels (one launch per iteration).
"""

import taichi as ti

from .neighbours import NeighbourGrid
from .ppe import PressurePoisson
from .state import ParticleState, scalar_field

STENCIL_REACH = 2                       # cells a coarse entry reaches in x and in y
STENCIL_WIDTH = 2 * STENCIL_REACH + 1
STENCIL_SIZE = STENCIL_WIDTH * STENCIL_WIDTH
STENCIL_CENTRE = STENCIL_SIZE // 2


def level_dims(gnx: int, gny: int, coarse_cells: int) -> list:
    """The cell grids of the levels: the neighbour grid, then halved (2 x 2 cells, rounded up)
    until at most coarse_cells cells remain."""
    dims = [(gnx, gny)]
    while dims[-1][0] * dims[-1][1] > coarse_cells:
        nx, ny = dims[-1]
        dims.append(((nx + 1) // 2, (ny + 1) // 2))
    return dims


@ti.data_oriented
class CellMultigrid:
    """Aggregation multigrid V-cycle z = M r on the PPE's rows (build() after each assembly)."""

    def __init__(self, state: ParticleState, ppe: PressurePoisson, grid: NeighbourGrid,
                 smoothing_weight: float = 0.9, correction: float = 1.5,
                 coarse_cells: int = 64, parallel_cells: int = 16384, lanes: int = 1,
                 clamp=None):
        fp = state.fp
        # rows whose first lane is held at 0 (the CG's bound, ConjugateGradient.clamp): the
        # cycle's result is 0 there, so that the preconditioner is P M P on the free rows
        self.clamp = clamp if clamp is not None else ti.field(ti.i32, shape=state.N)
        # the CG's lanes (right-hand sides solved side by side): every vector of the cycle
        # holds one value a lane, the operators are shared
        self.lanes = lanes
        self.N = n = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.xs, self.unknown = state.xs, state.unknown
        self.diag = ppe.diag
        # the PPE's compact rows (row i: csr_col/csr_coef[row_start[i] : row_start[i + 1]])
        self.row_start, self.csr_col, self.csr_coef = ppe.row_start, ppe.csr_col, ppe.csr_coef
        self.row_apply = ppe.row_apply
        # the aggregates are the cells of the neighbour grid's last binning (at r_t, or at
        # r* where the list was rebuilt there)
        self.pcell = grid.pcell
        self.fp = fp
        self.dims = level_dims(grid.gnx, grid.gny, coarse_cells)
        self.L = len(self.dims)
        # cell levels with more cells than this run as parallel loops, the rest serially
        self.n_parallel = sum(1 for nx, ny in self.dims[:-1] if nx * ny > parallel_cells)
        self.omega = scalar_field(fp, smoothing_weight)
        self.theta = scalar_field(fp, correction)
        self.agg = ti.field(ti.i32, shape=n)          # level-1 cell of an unknown, else -1
        vec = lambda shape: ti.Vector.field(lanes, fp, shape=shape)  # noqa: E731
        self.z_fine = vec(n)
        self.az_fine = vec(n)
        self.apply_r, self.apply_u = vec(n), vec(n)     # apply()'s copies of its vectors
        cells = [nx * ny for nx, ny in self.dims]
        self.A = [ti.field(fp, shape=(c, STENCIL_SIZE)) for c in cells]
        self.r = [vec(c) for c in cells]
        self.z = [vec(c) for c in cells]
        self.t = [vec(c) for c in cells]
        nc = self.n_coarse = cells[-1]
        self.chol = ti.field(fp, shape=(nc, nc))       # dense coarsest A, then its factor L
        self.y = vec(nc)
        self.dropped = ti.field(ti.i32, shape=())     # level-1 entries beyond the stencil
        self.never_done = ti.field(ti.i32, shape=())  # the `done` flag of a standalone apply

    # ------------------------------------------------------------------ set-up (each step)
    @ti.func
    def _stencil_slot(self, ox, oy):
        return (oy + STENCIL_REACH) * STENCIL_WIDTH + ox + STENCIL_REACH

    @ti.kernel
    def build(self):
        """Aggregates (the unknowns' cells of the last binning) and the Galerkin operators of
        every level, then the coarsest level's Cholesky factor.  Needs the PPE's rows of
        this step; a row reaches 2h + (dummy elimination) at r*, and a particle has moved at
        most skin/2 since its binning, so the entries stay within the 5 x 5 stencil."""
        nx0, ny0 = ti.static(self.dims[0])
        A1 = ti.static(self.A[0])
        self.dropped[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            a = -1
            if self.unknown[i] == 1:
                a = self.pcell[i]
            self.agg[i] = a
        # level 1: each row's entries summed into its cell's 25 slots in registers, then
        # added to the cell (rows read in index order: a gather by cell reads them at random
        # and was 2x slower at 28k particles)
        for c, k in A1:
            A1[c, k] = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1:
                ci = self.agg[i]
                ix, iy = ci % nx0, ci // nx0
                acc = ti.Vector.zero(self.fp, STENCIL_SIZE)
                acc[STENCIL_CENTRE] = self.diag[i]
                for k in range(self.row_start[i], self.row_start[i + 1]):
                    cj = self.agg[self.csr_col[k]]
                    ox, oy = cj % nx0 - ix, cj // nx0 - iy
                    if ti.abs(ox) <= STENCIL_REACH and ti.abs(oy) <= STENCIL_REACH:
                        acc[self._stencil_slot(ox, oy)] -= self.csr_coef[k]
                    else:
                        self.dropped[None] += 1
                for k in ti.static(range(STENCIL_SIZE)):
                    if acc[k] != 0.0:
                        A1[ci, k] += acc[k]
        for lv in ti.static(range(1, self.n_parallel + 1)):
            self._galerkin(lv)
        ti.loop_config(serialize=True)
        for _ in range(1):
            for lv in ti.static(range(self.n_parallel + 1, self.L)):
                self._galerkin(lv)
        self._factor_coarsest()

    @ti.func
    def _galerkin(self, lv: ti.template()):
        """A_lv = P^T A_(lv-1) P: each cell's stencil summed into its 2 x 2 parent's."""
        Af, Ac = ti.static(self.A[lv - 1], self.A[lv])
        nxf, nyf = ti.static(self.dims[lv - 1])
        nxc, nyc = ti.static(self.dims[lv])
        for c in range(nxc * nyc):
            for k in ti.static(range(STENCIL_SIZE)):
                Ac[c, k] = 0.0
        for c in range(nxf * nyf):
            cx, cy = c % nxf, c // nxf
            big = (cy // 2) * nxc + cx // 2
            for k in ti.static(range(STENCIL_SIZE)):
                a = Af[c, k]
                if a != 0.0:
                    ox = k % STENCIL_WIDTH - STENCIL_REACH
                    oy = k // STENCIL_WIDTH - STENCIL_REACH
                    Ac[big, self._stencil_slot((cx + ox) // 2 - cx // 2,
                                               (cy + oy) // 2 - cy // 2)] += a

    @ti.func
    def _factor_coarsest(self):
        """Dense Cholesky A = L L^T of the coarsest level, in place (lower triangle).  An
        empty cell gets the row of the identity; a pivot that is not positive (a part of the
        water with no free surface at the coarsest scale) is dropped from the solve."""
        nxc, nyc = ti.static(self.dims[self.L - 1])
        Ac = ti.static(self.A[self.L - 1])
        nc = ti.static(self.n_coarse)
        ti.loop_config(serialize=True)
        for a in range(nc):
            for b in range(nc):
                self.chol[a, b] = 0.0
        ti.loop_config(serialize=True)
        for c in range(nc):
            cx, cy = c % nxc, c // nxc
            for k in ti.static(range(STENCIL_SIZE)):
                v = Ac[c, k]
                if v != 0.0:
                    d = (cy + k // STENCIL_WIDTH - STENCIL_REACH) * nxc + \
                        cx + k % STENCIL_WIDTH - STENCIL_REACH
                    self.chol[c, d] += v
        ti.loop_config(serialize=True)
        for j in range(nc):
            ajj = self.chol[j, j]
            if ajj == 0.0:
                self.chol[j, j] = 1.0
                ajj = 1.0
            s = ajj
            for k in range(j):
                s -= self.chol[j, k] * self.chol[j, k]
            ljj = 0.0
            if s > 1e-12 * ajj:
                ljj = ti.sqrt(s)
            self.chol[j, j] = ljj
            for i in range(j + 1, nc):
                v = 0.0
                if ljj > 0.0:
                    v = self.chol[i, j]
                    for k in range(j):
                        v -= self.chol[i, k] * self.chol[j, k]
                    v /= ljj
                self.chol[i, j] = v

    # ------------------------------------------------------------------ the V-cycle
    @ti.func
    def _cell_apply(self, lv: ti.template(), v: ti.template(), c):
        """(A_l v)_c on level lv's stencil."""
        nx, ny = ti.static(self.dims[lv])
        A = ti.static(self.A[lv])
        cx, cy = c % nx, c // nx
        s = ti.Vector.zero(self.fp, self.lanes)
        for k in ti.static(range(STENCIL_SIZE)):
            a = A[c, k]
            if a != 0.0:
                s += a * v[(cy + k // STENCIL_WIDTH - STENCIL_REACH) * nx +
                           cx + k % STENCIL_WIDTH - STENCIL_REACH]
        return s

    @ti.func
    def _down(self, lv: ti.template()):
        """Level lv (a cell grid, not the coarsest): Jacobi from zero, the residual
        restricted to level lv + 1."""
        r, z, A = ti.static(self.r[lv], self.z[lv], self.A[lv])
        nx, ny = ti.static(self.dims[lv])
        nxc, nyc = ti.static(self.dims[lv + 1])
        w = self.omega[None]
        for c in range(nx * ny):
            d = A[c, STENCIL_CENTRE]
            zc = ti.Vector.zero(self.fp, self.lanes)
            if d > 0.0:
                zc = w * r[c] / d
            z[c] = zc
        for c in range(nx * ny):
            if A[c, STENCIL_CENTRE] > 0.0:
                cx, cy = c % nx, c // nx
                self.r[lv + 1][(cy // 2) * nxc + cx // 2] += r[c] - self._cell_apply(lv, z, c)

    @ti.func
    def _up(self, lv: ti.template()):
        """Level lv: the coarse correction theta P t_(lv+1), then Jacobi; the result in t,
        the level's r cleared for the next cycle."""
        r, z, t, A = ti.static(self.r[lv], self.z[lv], self.t[lv], self.A[lv])
        nx, ny = ti.static(self.dims[lv])
        nxc, nyc = ti.static(self.dims[lv + 1])
        w, th = self.omega[None], self.theta[None]
        for c in range(nx * ny):
            if A[c, STENCIL_CENTRE] > 0.0:
                cx, cy = c % nx, c // nx
                z[c] += th * self.t[lv + 1][(cy // 2) * nxc + cx // 2]
        for c in range(nx * ny):
            d = A[c, STENCIL_CENTRE]
            tc = ti.Vector.zero(self.fp, self.lanes)
            if d > 0.0:
                tc = z[c] + w * (r[c] - self._cell_apply(lv, z, c)) / d
            t[c] = tc
            r[c] = ti.Vector.zero(self.fp, self.lanes)

    @ti.func
    def _coarsest_solve(self):
        """t = A^-1 r on the coarsest level: L y = r, L^T t = y; r cleared."""
        nc = ti.static(self.n_coarse)
        rc, tc = ti.static(self.r[self.L - 1], self.t[self.L - 1])
        for j in range(nc):
            s = rc[j]
            for k in range(j):
                s -= self.chol[j, k] * self.y[k]
            yj = ti.Vector.zero(self.fp, self.lanes)
            if self.chol[j, j] > 0.0:
                yj = s / self.chol[j, j]
            self.y[j] = yj
        for jj in range(nc):
            j = nc - 1 - jj
            s = self.y[j]
            for k in range(j + 1, nc):
                s -= self.chol[k, j] * tc[k]
            tj = ti.Vector.zero(self.fp, self.lanes)
            if self.chol[j, j] > 0.0:
                tj = s / self.chol[j, j]
            tc[j] = tj
        for j in range(nc):
            rc[j] = ti.Vector.zero(self.fp, self.lanes)

    @ti.func
    def presmooth(self, i, ri):
        """The V-cycle's first Jacobi sweep from zero, z_i = omega r_i / d_i: called by the
        caller's own loop over the particles (where r_i is formed) before vcycle."""
        zi = ti.Vector.zero(self.fp, self.lanes)
        if self.unknown[i] == 1 and self.diag[i] > 0.0:
            zi = self.omega[None] * ri / self.diag[i]
        self.z_fine[i] = zi

    @ti.func
    def vcycle(self, rf: ti.template(), uf: ti.template(), done: ti.template()):
        """uf = M rf on the unknowns (one symmetric V-cycle); nothing while done[None] != 0.
        Inlined at a kernel's top level, after a loop that called presmooth(i, rf_i) for
        every particle.  A parallel loop costs ~30 us to start on this CPU, so the
        particles take two passes and every cell level below `n_parallel` runs in one
        serial task:
        - pass 1: A z and the residual rf - A z added into its level-1 cell;
        - the cell levels (down, the coarsest exactly, up), result t_1;
        - pass 2: z + theta P t_1 and the Jacobi sweep on it, with A P t_1 formed from the
          neighbours' cells, into uf."""
        w, th = self.omega[None], self.theta[None]
        for iq in range(self.N):
            i = self.order[iq]
            if done[None] == 0 and self.unknown[i] == 1:
                az = self.row_apply(i, self.z_fine)
                self.az_fine[i] = az
                self.r[0][self.agg[i]] += rf[i] - az
        for lv in ti.static(range(self.n_parallel)):
            if done[None] == 0:
                self._down(lv)
        ti.loop_config(serialize=True)
        for _ in range(1):
            if done[None] == 0:
                for lv in ti.static(range(self.n_parallel, self.L - 1)):
                    self._down(lv)
                self._coarsest_solve()
                for lv in ti.static(range(self.L - 2, self.n_parallel - 1, -1)):
                    self._up(lv)
        for lv in ti.static(range(self.n_parallel - 1, -1, -1)):
            if done[None] == 0:
                self._up(lv)
        t1 = ti.static(self.t[0])
        for iq in range(self.N):
            i = self.order[iq]
            if done[None] == 0:
                ui = ti.Vector.zero(self.fp, self.lanes)
                if self.unknown[i] == 1 and self.diag[i] > 0.0:
                    di = self.diag[i]
                    tc = t1[self.agg[i]]
                    apt = di * tc
                    for k in range(self.row_start[i], self.row_start[i + 1]):
                        apt -= self.csr_coef[k] * t1[self.agg[self.csr_col[k]]]
                    ui = self.z_fine[i] + th * tc + \
                        w * (rf[i] - self.az_fine[i] - th * apt) / di
                if self.clamp[i] == 1:
                    ui[0] = 0.0
                uf[i] = ui

    @ti.kernel
    def apply(self, rf: ti.template(), uf: ti.template()):
        """uf = M rf for scalar fields rf, uf (tests and diagnostics; CG inlines vcycle):
        rf in every lane, uf the first lane's result."""
        for iq in range(self.N):
            i = self.order[iq]
            ri = ti.Vector.zero(self.fp, self.lanes) + rf[i]
            self.apply_r[i] = ri
            self.presmooth(i, ri)
        self.vcycle(self.apply_r, self.apply_u, self.never_done)
        for iq in range(self.N):
            i = self.order[iq]
            uf[i] = self.apply_u[i][0]
