"""Step 5 (method.md): the pressure Poisson equation, eq. 17, assembled row by row.

    div(1/rho* grad p) = (rho0 - rho*)/(rho0 dt^2)

with the Shao & Lo Laplacian, multiplied by -V_i so that the matrix is symmetric positive
definite: diag_i p_i - sum_k coef_ik p_col(i,k) = rhs_i on every particle that carries an
unknown (free-surface fluid is Dirichlet p = 0 and drops out).

Boundary rule: wall particles carry PPE unknowns; a dummy particle takes its wall particle's
pressure plus the hydrostatic increment along the wall normal, p_d = p_w + rho0 g.(r_d - r_w).
This is a Neumann condition dp/dn = rho0 g.n, the one the momentum equation gives at a wall
at rest; a plain copy (dp/dn = 0) would under-press the bed by rho0 g dx per dummy row.  To
keep the matrix symmetric (CG needs it) the dummy is eliminated from the quadratic form
1/2 sum_edges A_e (p_a - p_b)^2: an edge (i, d) becomes an edge (i, w(d)) with the same
weight and a constant moved to the right-hand side.  Wall particles solve the same
density-invariant PPE, but their source is clipped to compression only (a wall pushes, it
never pulls): a wall particle next to a dry patch has a summation density far below rho0
that is not a compression of the fluid.
"""

import taichi as ti

from .capacity import CSR_MEAN_ROW_CAPACITY, PPE_ROW_EXTRA, WALL_DUMMY_CAPACITY
from .neighbours import NeighbourGrid
from .particles import DUMMY, FLUID, WALL
from .scan import ExclusiveScan
from .sph_kernel import GRADIENT_SUPPORT_DET, make_taichi_kernel_funcs
from .state import ParticleState, SolverError, lattice_density, scalar_field

w_cubic, dwdr_cubic = make_taichi_kernel_funcs()


@ti.data_oriented
class PressurePoisson:
    """The PPE's rows (stored coefficients), their assembly with the dummy elimination, and
    the operator (A v)_i that the linear solver applies."""

    def __init__(self, state: ParticleState, grid: NeighbourGrid, params,
                 csr_mean_row_capacity: int = CSR_MEAN_ROW_CAPACITY):
        prm = params
        fp = state.fp
        n = self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        self.h, self.mass, self.rho0, self.eta2 = state.h, state.mass, state.rho0, state.eta2
        self.x, self.xs = state.x, state.xs
        self.rho, self.rho_star, self.p = state.rho, state.rho_star, state.p
        self.kind, self.wall_of, self.alive = state.kind, state.wall_of, state.alive
        self.free_surface, self.unknown = state.free_surface, state.unknown
        self.c_dummy = state.c_dummy
        self.rho_of = state.rho_of
        self.nbr_count, self.nbr = grid.nbr_count, grid.nbr

        # Dirichlet values other than 0 (an extrapolated free surface) enter the rows
        self.nonzero_dirichlet = 1 if prm.free_surface_pressure == "extrapolated" else 0
        self.p_known, self.vs = state.p_known, state.vs
        self.rho_lattice_val = lattice_density(prm.rho0, state.dx, state.h_val)
        self.rho_lattice = scalar_field(fp, self.rho_lattice_val)
        self.max_row = grid.max_nbr + PPE_ROW_EXTRA
        self.row_count = ti.field(ti.i32, shape=n)
        self.row_col = ti.field(ti.i32, shape=(n, self.max_row))
        self.row_coef = ti.field(fp, shape=(n, self.max_row))
        # the rows compacted after the assembly (compressed sparse rows: row i's entries are
        # csr_col/csr_coef[row_start[i] : row_start[i + 1]]), what every product reads.  The
        # padded rows above keep max_row slots a row, so a pass over them strides 1.3 kB a row
        # for ~220 bytes of entries; the compact rows are one contiguous stream (a product
        # over 25,000 rows of 19 entries: 3.4-4.0 ms padded, 0.68 ms compact, 2 threads)
        self.csr_mean_row_capacity = csr_mean_row_capacity
        self.csr_capacity = csr_mean_row_capacity * n
        self.row_start = ti.field(ti.i32, shape=n + 1)
        self.row_scan = ExclusiveScan(n)
        self.csr_col = ti.field(ti.i32, shape=self.csr_capacity)
        self.csr_coef = ti.field(fp, shape=self.csr_capacity)
        self.diag = ti.field(fp, shape=n)
        self.rhs = ti.field(fp, shape=n)
        self.dummy_compression = ti.field(fp, shape=n)   # on walls: their dummies' rho* - rho_t
        # wall_gravity_flux: the gravity step's share of the fluid-wall pairs' compression,
        # moved from the fluid's rows (negative) to the walls' (positive)
        self.wall_gravity_flux = prm.wall_gravity_flux
        self.wall_gravity_share = ti.field(fp, shape=n)
        # hydrostatic_consistency: the fluid rows' first-order term for the hydrostatic part
        # of the pressure, where the free surface cuts their support (assemble_rows)
        self.hydrostatic_consistency = prm.hydrostatic_consistency
        # density_error_correction "position": the carried error's share of the source is solved
        # for apart (rhs_err -> p_err, with the same matrix) and moves positions only
        self.split_error = prm.density_error_correction == "position"
        if self.split_error:
            self.rhs_err = ti.field(fp, shape=n)
            self.p_err = ti.field(fp, shape=n)       # also the warm start of the next error solve
        self.overflow = ti.field(ti.i32, shape=())
        self.wall_flux = prm.wall_hydrostatic_flux
        self.gravity = state.gravity
        # the operator: "stored" rows (the coefficients above) or "matrix_free", recomputed
        # from the positions in every product (the rows are still stored where the
        # multigrid preconditioner needs them for its coarse operators)
        self.matrix_free = prm.ppe_operator == "matrix_free"
        self.store_rows = 1 if (not self.matrix_free or prm.cg_preconditioner == "multigrid") else 0
        self.neighbour_pairs = grid.nbr_count, grid.nbr
        # each wall particle's dummies (the inverse of wall_of; fixed, built at load): only
        # the matrix-free product reads them
        if self.matrix_free:
            self.wall_dummy_count = ti.field(ti.i32, shape=n)
            self.wall_dummies = ti.field(ti.i32, shape=(n, WALL_DUMMY_CAPACITY))

    @ti.kernel
    def index_dummies(self) -> ti.i32:
        """wall_dummies[w, :] = the dummies d with wall_of[d] = w; returns 1 on overflow."""
        over = 0
        for iq in range(self.N):
            i = self.order[iq]
            self.wall_dummy_count[i] = 0
        for d in range(self.N):
            if self.kind[d] == DUMMY:
                w = self.wall_of[d]
                s = ti.atomic_add(self.wall_dummy_count[w], 1)
                if s < WALL_DUMMY_CAPACITY:
                    self.wall_dummies[w, s] = d
                else:
                    over = 1
        return over

    def load_walls(self):
        """After the particle set is loaded: index each wall particle's dummies (for the
        matrix-free product)."""
        if self.matrix_free and self.index_dummies():
            raise SolverError(f"a wall particle has more than {WALL_DUMMY_CAPACITY} dummies")

    def assemble(self, dt: float):
        """The rows for this step (needs rho, rho*, the classification, the list at r*)."""
        self.compress_dummies()
        if self.wall_gravity_flux:
            self.book_wall_gravity(dt)
        self.assemble_rows(dt, self.nonzero_dirichlet, self.store_rows)
        self.contract_dummies(self.nonzero_dirichlet, self.store_rows)
        if self.wall_flux:
            self.wall_hydrostatic_flux()
        if self.store_rows:
            self.compact_rows()
        if self.overflow[None]:
            self.overflow[None] = 0
            raise SolverError(f"PPE row overflow (more than {self.max_row} entries)")
        if self.store_rows and self.row_start[self.N] > self.csr_capacity:
            raise SolverError(
                f"PPE rows overflow: {self.row_start[self.N]} entries, more than the "
                f"{self.csr_capacity} ({self.csr_mean_row_capacity} a particle) the compact rows "
                f"hold: the particles have clumped")

    @ti.kernel
    def compact_rows(self):
        """The padded rows copied into the compact ones: row_start by a prefix sum of the
        row counts (kernels/scan.py: in blocks, parallel on every backend), then each row's
        entries (in their order).  Nothing is copied past the capacity (assemble() then
        stops the step)."""
        self.row_scan.scan(self.row_count, self.row_start)
        for iq in range(self.N):
            i = self.order[iq]
            base = self.row_start[i]
            if self.row_start[i + 1] <= self.csr_capacity:
                for k in range(self.row_count[i]):
                    self.csr_col[base + k] = self.row_col[i, k]
                    self.csr_coef[base + k] = self.row_coef[i, k]

    @ti.func
    def ppe_coef(self, i, j, r):
        """V_i m_j 8/(rho_i + rho_j)^2 (-r_ij . grad W)/(r^2 + eta^2): Shao & Lo Laplacian
        (eq. 17) times -V_i, so that the matrix is symmetric positive definite."""
        m = self.mass[None]
        rs = self.rho_of(i, self.rho_star) + self.rho_of(j, self.rho_star)
        return (m * m / self.rho0[None]) * 8.0 / (rs * rs) * \
            (-r * dwdr_cubic(r, self.h[None])) / (r * r + self.eta2[None])

    @ti.func
    def dry_dummy_value(self, d):
        """The pressure of a dummy of a dry wall (no unknown): its wall's level, extended by
        the hydrostatic increment as a wet wall's dummies are, p_known(w) + c_d, where the wall
        has a level (the hydrostatic extension of the surface fluid that touches it,
        kernels/free_surface.py: Adami, Hu & Adams 2012, eq. 27, which gives every wall and
        dummy particle that extension); 0 where it has none.  A copy of the level instead
        left a dry wall's dummies rho0 g dx to 2 rho0 g dx low: under a film one particle deep
        (the sill's pool on its face) the film's gradient was 54-82 % of rho0 g and the film
        kept 0.11-0.13 m/s into the face (docs/notes/2026-12-24c_wall_rows_and_the_pool.md)."""
        w = self.wall_of[d]
        v = 0.0
        if self.p_known[w] > 0.0:
            v = self.p_known[w] + self.c_dummy[d]
        return v

    @ti.kernel
    def book_wall_gravity(self, dt: ti.f64):
        """wall_gravity_flux: the summation density books each fluid-wall (and fluid-dummy)
        pair's compression once in the fluid's row and once in the wall's.  The part of it
        that the gravity step makes, m (W(r_i + g dt^2 - r_j) - W(r_i - r_j)), is the
        flux the water's weight puts into the wall: it is moved wholly to the wall's row
        (a dummy's to its wall particle's), where the hydrostatic field's residual is; in
        the fluid's row it has no residual to balance.  Booked half and half, a column at
        rest keeps a frozen velocity into the bed, v = g dt (1 - e)/e, that the position
        correction cancels every step (a 4-deep tank: bed row -0.0067 m/s, +14 Pa;
        docs/notes/2026-12-24d_consistent_rows.md).  Only the gravity part is moved: the
        compression of water streaming over a bed's lattice stays shared (all of it on the
        wall turns that noise into a push off the bed).  Fluid rows with unknowns only."""
        h, m, g = self.h[None], self.mass[None], self.gravity[None]
        for iq in range(self.N):
            i = self.order[iq]
            self.wall_gravity_share[i] = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID and self.unknown[i] == 1:
                drop = ti.Vector([0.0, -g * dt * dt])      # g dt^2: the gravity step's move
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    if self.kind[j] != FLUID and self.alive[j] == 1:
                        dw = w_cubic((self.x[i] + drop - self.x[j]).norm(), h) - \
                            w_cubic((self.x[i] - self.x[j]).norm(), h)
                        w = j
                        if self.kind[j] == DUMMY:
                            w = self.wall_of[j]
                        self.wall_gravity_share[i] -= m * dw
                        self.wall_gravity_share[w] += m * dw

    @ti.kernel
    def compress_dummies(self):
        """Galerkin elimination of the dummies (p_d = p_w + c_d) sums a dummy's PPE row into
        its wall particle's row: the wall row's source gains the dummy's compression
        rho*_d - rho_t,d = sum_fluid m (W(r*_i - r_d) - W(r_i - r_d)) (walls do not move)."""
        h, m = self.h[None], self.mass[None]
        for iq in range(self.N):
            i = self.order[iq]
            self.dummy_compression[i] = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.alive[i] == 1 and self.kind[i] == FLUID:
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    if self.kind[j] == DUMMY:
                        dw = w_cubic((self.xs[i] - self.xs[j]).norm(), h) - \
                            w_cubic((self.x[i] - self.x[j]).norm(), h)
                        self.dummy_compression[self.wall_of[j]] += m * dw

    @ti.kernel
    def assemble_rows(self, dt: ti.f64, dirichlet: ti.i32, store: ti.i32):
        """PPE rows: diag_i p_i - sum_col coef p_col = rhs_i.  A neighbour without an
        unknown moves to the right-hand side with its Dirichlet value (with `dirichlet`)."""
        h, rho0 = self.h[None], self.rho0[None]
        vol = self.mass[None] / rho0
        for iq in range(self.N):
            i = self.order[iq]
            self.row_count[i] = 0
            self.diag[i] = 0.0
            self.rhs[i] = 0.0
            if ti.static(self.split_error):
                self.rhs_err[i] = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1:
                diag = 0.0
                rhs = 0.0
                cnt = 0
                near_fs = 0
                # hydrostatic_consistency: sum_j a_ij (y_j - y_i), and the kernel-correction
                # matrix B (kernels/sph_kernel.py, GRADIENT_SUPPORT_DET), on fluid rows
                cut_y = 0.0
                B = ti.Matrix([[0.0, 0.0], [0.0, 0.0]])
                for k in range(self.nbr_count[i]):
                    j = self.nbr[i, k]
                    rij = self.xs[i] - self.xs[j]
                    r = rij.norm()
                    if r < 2.0 * h and self.alive[j] == 1:
                        a = self.ppe_coef(i, j, r)
                        if ti.static(self.hydrostatic_consistency):
                            if self.kind[i] == FLUID and r > 0.0:
                                cut_y -= a * rij[1]
                                B += vol * (-rij).outer_product(dwdr_cubic(r, h) / r * rij)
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
                                elif dirichlet == 1:
                                    rhs += a * self.dry_dummy_value(j)    # a dry wall's level
                        else:
                            diag += a
                            if self.unknown[j] == 1:
                                col = j
                            elif dirichlet == 1:
                                rhs += a * self.p_known[j]
                        if col >= 0 and store == 1:
                            if cnt < self.max_row:
                                self.row_col[i, cnt] = col
                                self.row_coef[i, cnt] = a
                            else:
                                self.overflow[None] = 1
                            cnt += 1
                # eq. 17 source (rho* - rho0)/(rho0 dt^2), split as the compression of this
                # step (rho* - rho_t) plus the error carried in (rho_t - rho0)
                # (the carried error is measured from the lattice density, so that water at
                # rest on a lattice has no source)
                # Near the free surface (a free-surface particle within 2h) part of the density
                # deficit is the cut kernel support, not an expansion: there a compression is
                # corrected and an expansion is not (correcting a share of it was measured and
                # not kept: docs/notes/2026-12-22_removed_options.md).
                err = self.rho[i] - self.rho_lattice[None]
                if self.kind[i] == WALL:
                    err = ti.max(err, 0.0)
                elif near_fs == 1 and err < 0.0:
                    err = 0.0
                # this step's compression: rho* - rho_t by summation (eq. 17)
                comp = self.rho_star[i] - self.rho[i]
                if ti.static(self.wall_gravity_flux):
                    comp += self.wall_gravity_share[i]
                src = 0.0
                if ti.static(self.split_error):
                    # the velocity's source is this step's compression alone; the carried
                    # error goes to the position solve (compression only on a wall, as err)
                    src = (comp + self.dummy_compression[i]) / (rho0 * dt * dt)
                    self.rhs_err[i] = vol * err / (rho0 * dt * dt)
                else:
                    src = (comp + self.dummy_compression[i] + err) / (rho0 * dt * dt)
                if self.kind[i] == WALL:
                    src = ti.max(src, 0.0)      # a wall pushes, it never pulls
                self.row_count[i] = ti.min(cnt, self.max_row)
                self.diag[i] = diag
                self.rhs[i] = rhs + vol * src
                if ti.static(self.hydrostatic_consistency):
                    # For a linear p the row sum_j a_ij (p_i - p_j) misses the term
                    # sum_j a_ij (r_j - r_i).grad p, which vanishes only in a full support:
                    # where the free surface cuts the support, water at rest is not a
                    # solution and the rows under the surface keep a frozen velocity (a
                    # 4-deep tank's surface row -0.0061 m/s).  The term is added for the
                    # hydrostatic part of p, whose gradient rho0 g is known exactly, on the
                    # right-hand side (the matrix stays symmetric): the rows are exact for
                    # water at rest.  The whole gradient, taken from the last solve (the
                    # deferred first-order correction of Schwaiger 2008), feeds each solve's
                    # short-wave error into the next: a column slumping at Courant 0.1 put
                    # 19 % of its water in tension in one step, and the README's column
                    # blew up in its splash (docs/notes/2026-12-24e_hydrostatic_rows.md).
                    # Fluid rows only: a wall row's one-sidedness is the boundary's flux.
                    # And only where the support carries a gradient (det B > 0.25): in a
                    # sparse or one-sided support (a tongue, a splash) the term put 1.75 %
                    # of the slumping column's water in tension, against 0 without it there.
                    if self.kind[i] == FLUID and B.determinant() > GRADIENT_SUPPORT_DET:
                        self.rhs[i] += cut_y * rho0 * self.gravity[None]

    @ti.kernel
    def wall_hydrostatic_flux(self):
        """wall_hydrostatic_flux: each wet wall group G_w (a wall particle w and its dummies)
        gains on its right-hand side F_w = sum_{a in G_w, b wall or dummy not in G_w, |r_ab|
        < 2h} A_ab rho0 g (y_b - y_a), the flux that the hydrostatic field carries through the
        group's edges to the rest of the wall (wet groups and dry particles alike).  Without
        it the wall strip, a column of unknowns beside the water, has nothing under it but
        the compression at the corner and draws its hydrostatic gradient from the water
        (docs/notes/archive/pressure_field.md).  Along a straight strip the terms cancel; what is left is
        the support where the strip turns or ends against the outside."""
        h, rho0, g = self.h[None], self.rho0[None], self.gravity[None]
        for a in range(self.N):
            ga = -1
            if self.alive[a] == 1:
                if self.kind[a] == WALL and self.unknown[a] == 1:
                    ga = a
                elif self.kind[a] == DUMMY and self.unknown[self.wall_of[a]] == 1:
                    ga = self.wall_of[a]
            if ga >= 0:
                f = 0.0
                for k in range(self.nbr_count[a]):
                    b = self.nbr[a, k]
                    gb = -1
                    if self.alive[b] == 1:
                        if self.kind[b] == WALL and self.unknown[b] == 1:
                            gb = b
                        elif self.kind[b] == DUMMY and self.unknown[self.wall_of[b]] == 1:
                            gb = self.wall_of[b]
                    r = (self.xs[a] - self.xs[b]).norm()
                    if self.alive[b] == 1 and self.kind[b] != FLUID and gb != ga and \
                            r < 2.0 * h and r > 0.0:
                        # p_lin(a) - p_lin(b) = rho0 g (y_b - y_a)
                        f += self.ppe_coef(a, b, r) * rho0 * g * (self.xs[b][1] - self.xs[a][1])
                self.rhs[ga] += f

    @ti.kernel
    def contract_dummies(self, dirichlet: ti.i32, store: ti.i32):
        """Rows of wall particles gain the edges of their dummies (Galerkin elimination of
        p_d = p_w(d) + c_d from the quadratic form 1/2 sum_edges A_e (P_a - P_b)^2).
        For an edge (i, d), row w = w(d) gets A (p_w + c_d - P_i), where P_i is p_i for an
        unknown, 0 for a Dirichlet particle, p_w(i) + c_i for a dummy of a wet wall."""
        h = self.h[None]
        for iq in range(self.N):
            i = self.order[iq]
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
                            elif dirichlet == 1:
                                ci = self.dry_dummy_value(i)
                        elif self.unknown[i] == 1:
                            u = i
                        elif dirichlet == 1:
                            ci = self.p_known[i]
                        if self.unknown[w] == 1 and r < 2.0 * h and w != i and u != w and \
                                not (self.kind[i] == DUMMY and self.wall_of[i] == w):
                            a = self.ppe_coef(i, j, r)
                            self.diag[w] += a
                            self.rhs[w] += a * (ci - self.c_dummy[j])
                            if u >= 0 and store == 1:
                                s = ti.atomic_add(self.row_count[w], 1)
                                if s < self.max_row:
                                    self.row_col[w, s] = u
                                    self.row_coef[w, s] = a
                                else:
                                    self.overflow[None] = 1
        for iq in range(self.N):
            i = self.order[iq]
            self.row_count[i] = ti.min(self.row_count[i], self.max_row)

    @ti.func
    def row_apply(self, i, v: ti.template()):
        """(A v)_i: one row of the PPE matrix, stored or matrix-free (the ppe_operator setting);
        v a scalar field or a field of vectors (the CG's lanes), each lane a product."""
        if ti.static(self.matrix_free):
            return self.row_apply_free(i, v)
        else:
            return self.row_apply_stored(i, v)

    @ti.func
    def row_apply_stored(self, i, v: ti.template()):
        """(A v)_i = diag_i v_i - sum_k coef_ik v_col(i,k) from the stored row (its compact
        copy: the same entries in the same order as row_col/row_coef)."""
        s = self.diag[i] * v[i]
        for k in range(self.row_start[i], self.row_start[i + 1]):
            s -= self.csr_coef[k] * v[self.csr_col[k]]
        return s

    @ti.func
    def row_apply_free(self, i, v: ti.template()):
        """(A v)_i with the coefficients recomputed from r* (the same terms, in the same
        order, as assemble_rows and contract_dummies store): the neighbours within 2h, a
        dummy standing for its wall particle; on a wall row also the edges its dummies
        gained by the elimination.  diag_i is the stored one (the preconditioners use it)."""
        h = self.h[None]
        nbr_count, nbr = ti.static(self.neighbour_pairs)
        s = self.diag[i] * v[i]
        for k in range(nbr_count[i]):
            j = nbr[i, k]
            r = (self.xs[i] - self.xs[j]).norm()
            if r < 2.0 * h and self.alive[j] == 1:
                col = -1
                if self.kind[j] == DUMMY:
                    w = self.wall_of[j]
                    if w != i and self.unknown[w] == 1:
                        col = w
                elif self.unknown[j] == 1:
                    col = j
                if col >= 0:
                    s -= self.ppe_coef(i, j, r) * v[col]
        if self.kind[i] == WALL:
            for q in range(self.wall_dummy_count[i]):
                d = self.wall_dummies[i, q]
                for k in range(nbr_count[d]):
                    m = nbr[d, k]
                    r = (self.xs[m] - self.xs[d]).norm()
                    if self.alive[m] == 1 and r < 2.0 * h and m != i:
                        u = -1
                        if self.kind[m] == DUMMY:
                            if self.unknown[self.wall_of[m]] == 1:
                                u = self.wall_of[m]
                        elif self.unknown[m] == 1:
                            u = m
                        if u >= 0 and u != i and \
                                not (self.kind[m] == DUMMY and self.wall_of[m] == i):
                            s -= self.ppe_coef(m, d, r) * v[u]
        return s

    @ti.kernel
    def dummy_pressure(self):
        """After the solve: each dummy takes p_w + c_d from its wall particle (0 for a dry
        wall, its level under an extrapolated free surface)."""
        for iq in range(self.N):
            i = self.order[iq]
            if self.kind[i] == DUMMY:
                w = self.wall_of[i]
                self.p[i] = self.dry_dummy_value(i)    # a dry wall's level (0 but with an extrapolated surface)
                if self.unknown[w] == 1:
                    self.p[i] = self.p[w] + self.c_dummy[i]
