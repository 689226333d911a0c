"""Step 5 (method.md): the PPE solved by preconditioned conjugate gradients on the PPE's
row_apply (stored rows, or recomputed matrix-free: the ppe_operator setting); the matrix is
never formed globally.

Own implementation (ti.linalg.MatrixFreeCG rebuilds its kernels every call): persistent
work vectors, a warm start from the last pressure, the single-reduction form of Chronopoulos
& Gear (1989), the start in one launch and several iterations per launch.  Preconditioners
(the cg_preconditioner setting): the background-cell multigrid V-cycle of
kernels/multigrid.py (default), Jacobi (1/diag) or none.

With density_error_correction "position" the step has two right-hand sides on the same
matrix, the velocity's (rhs -> p) and the density error's (rhs_err -> p_err).  They are
solved side by side as two lanes of one CG: every vector holds both lanes, so each pass over
the rows serves both, and each lane keeps its own scalars, tolerance and stopping test (a
lane that has stopped takes steps of length 0).  Each lane's arithmetic is that of a CG on
its right-hand side alone.

`solve_bounded` adds the bound p >= 0 on the fluid rows of the first lane (the no_tension
choice): the complementarity problem p >= 0, w = A p - b >= 0, p w = 0, solved by the
primal-dual active set method (Hintermueller, Ito & Kunisch 2002, SIAM J. Optim. 13, 865) around
the CG: rows in the active set (`clamp`) hold p = 0 (their residual, direction and product are
0 in the first lane, the matrix and the preconditioner are the unbounded ones, restricted), a
free row whose p comes out below 0 joins it, an active row whose w comes out below 0 leaves it,
until the set stays the same.
"""

import math

import numpy as np
import taichi as ti

from .multigrid import CellMultigrid
from .neighbours import NeighbourGrid
from .particles import DUMMY, FLUID
from .ppe import PressurePoisson
from .state import ParticleState, scalar_field


@ti.data_oriented
class ConjugateGradient:
    """Solves A p = b for the state's pressure on the rows that carry an unknown (and, with
    the position correction, A p_err = b_err beside it)."""

    def __init__(self, state: ParticleState, ppe: PressurePoisson, preconditioner: str = "jacobi",
                 batch: int = 8, grid: NeighbourGrid | None = None):
        fp = self.fp = state.fp
        n = self.N = state.N
        self.order = state.order      # the particle loops' visiting order (state.loop_order)
        lanes = self.lanes = 2 if ppe.split_error else 1
        self.p, self.unknown, self.p_known = state.p, state.unknown, state.p_known
        self.kind, self.wall_of = state.kind, state.wall_of
        self.diag, self.rhs = ppe.diag, ppe.rhs
        # the second lane's right-hand side and result (the first lane's stand in without it)
        self.rhs_err = ppe.rhs_err if lanes == 2 else ppe.rhs
        self.p_err = ppe.p_err if lanes == 2 else state.p
        self.row_apply = ppe.row_apply
        vec = lambda: ti.Vector.field(lanes, fp, shape=n)  # noqa: E731
        self.cg_x, self.cg_r, self.cg_d = vec(), vec(), vec()
        self.cg_q, self.cg_s, self.cg_u = vec(), vec(), vec()
        self.cg_tmp = ti.field(fp, shape=n)          # true_residual's product
        self.minv = ti.field(fp, shape=n)   # Jacobi preconditioner 1/diag (1 when off)
        self.jacobi = scalar_field(ti.i32, 1 if preconditioner == "jacobi" else 0)
        lane64 = lambda: ti.Vector.field(lanes, ti.f64, shape=())  # noqa: E731
        self.cg_rr, self.cg_dq, self.cg_r2, self.cg_bb = lane64(), lane64(), lane64(), lane64()
        self.cg_alpha, self.cg_beta, self.cg_target2 = lane64(), lane64(), lane64()
        self.cg_res2 = lane64()                       # a lane's |r|^2 when it stopped
        self.cg_iters = ti.Vector.field(lanes, ti.i32, shape=())
        self.cg_done = ti.Vector.field(lanes, ti.i32, shape=())
        self.cg_idle = ti.field(ti.i32, shape=())     # 1 once every lane has stopped
        self.cg_cap = ti.field(ti.i32, shape=())
        # the first lane's active set of the bound p >= 0 (solve_bounded): 1 holds p = 0
        self.clamp = ti.field(ti.i32, shape=n)
        self.n_clamped = ti.field(ti.i32, shape=())
        self.cg_batch = batch    # CG iterations per kernel launch
        self.multigrid = None
        if preconditioner == "multigrid":
            if grid is None:
                raise ValueError("cg_preconditioner 'multigrid' needs the neighbour grid")
            self.multigrid = CellMultigrid(state, ppe, grid, lanes=lanes, clamp=self.clamp)
            self.cg_batch = 2    # an iteration with its V-cycle is ~12 loops

    @ti.kernel
    def _matvec(self, src: ti.template(), dst: ti.template()) -> ti.f64:
        """dst = A src on unknown rows; returns src . dst."""
        acc = 0.0
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1:
                s = self.row_apply(i, src)
                dst[i] = s
                acc += ti.cast(src[i] * s, ti.f64)
            else:
                dst[i] = 0.0
        return acc

    @ti.func
    def _lanes_of(self, a, b):
        """The lane vector (a) or (a, b)."""
        v = ti.Vector.zero(self.fp, self.lanes)
        v[0] = a
        if ti.static(self.lanes == 2):
            v[1] = b
        return v

    @ti.func
    def _rhs(self, i):
        return self._lanes_of(self.rhs[i], self.rhs_err[i])

    @ti.func
    def _prologue(self):
        """The warm start (p, p_err) on unknowns and the Dirichlet values on the knowns,
        |b|^2 into cg_bb, q = A x."""
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 0:
                self.cg_x[i] = self._lanes_of(self.p_known[i], self.p_known[i])
            else:
                x = self._lanes_of(self.p[i], self.p_err[i])
                if self.clamp[i] == 1:
                    x[0] = 0.0
                self.cg_x[i] = x
        self.cg_bb[None] = ti.Vector.zero(ti.f64, self.lanes)
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1:
                b = self._rhs(i)
                if self.clamp[i] == 1:
                    b[0] = 0.0
                self.cg_bb[None] += ti.cast(b * b, ti.f64)
        for iq in range(self.N):
            i = self.order[iq]
            q = ti.Vector.zero(self.fp, self.lanes)
            if self.unknown[i] == 1:
                q = self.row_apply(i, self.cg_x)
            self.cg_q[i] = q

    @ti.func
    def _first_product(self):
        """w = A u (in cg_q), gamma = r.u, delta = w.u, |r|^2, lane by lane."""
        self.cg_rr[None] = ti.Vector.zero(ti.f64, self.lanes)
        self.cg_dq[None] = ti.Vector.zero(ti.f64, self.lanes)
        self.cg_r2[None] = ti.Vector.zero(ti.f64, self.lanes)
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1:
                w = self.row_apply(i, self.cg_u)
                if self.clamp[i] == 1:
                    w[0] = 0.0
                self.cg_q[i] = w
                self.cg_rr[None] += ti.cast(self.cg_r[i] * self.cg_u[i], ti.f64)
                self.cg_dq[None] += ti.cast(w * self.cg_u[i], ti.f64)
                self.cg_r2[None] += ti.cast(self.cg_r[i] * self.cg_r[i], ti.f64)
            else:
                self.cg_q[i] = ti.Vector.zero(self.fp, self.lanes)

    @ti.func
    def _stop_lane(self, l: ti.template(), code):
        """Lane l stops: its residual kept, its later steps of length 0."""
        self.cg_done[None][l] = code
        self.cg_res2[None][l] = self.cg_r2[None][l]
        self.cg_alpha[None][l] = 0.0
        self.cg_beta[None][l] = 0.0

    @ti.func
    def _epilogue(self, tol2a, tol2b, cap):
        """Each lane's stopping target and first step length.  cg_done per lane: 0 iterate,
        1 converged at the warm start, 3 no right-hand side (p = 0), 4 breakdown at the
        start."""
        self.cg_cap[None] = cap
        self.cg_idle[None] = 1
        for l in ti.static(range(self.lanes)):
            tol2 = tol2a if l == 0 else tol2b
            bb = self.cg_bb[None][l]
            self.cg_target2[None][l] = tol2 * bb
            self.cg_iters[None][l] = 0
            if bb == 0.0:
                self._stop_lane(l, 3)
            elif self.cg_r2[None][l] <= tol2 * bb:
                self._stop_lane(l, 1)
            elif not self.cg_dq[None][l] > 0.0:
                self._stop_lane(l, 4)
            else:
                self.cg_done[None][l] = 0
                self.cg_beta[None][l] = 0.0
                self.cg_alpha[None][l] = self.cg_rr[None][l] / self.cg_dq[None][l]
                self.cg_idle[None] = 0

    @ti.kernel
    def _cg_begin(self, tol2a: ti.f64, tol2b: ti.f64, cap: ti.i32,
                  multigrid: ti.template()) -> ti.i32:
        """The start of PCG in one launch: r = b - A x, u = M^-1 r (Jacobi, none, or the
        multigrid's V-cycle), w = A u, gamma, delta, the targets and alpha.  Returns
        cg_idle (1: no lane iterates)."""
        self._prologue()
        self.cg_idle[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            ri = ti.Vector.zero(self.fp, self.lanes)
            mi = 1.0
            if self.unknown[i] == 1:
                ri = self._rhs(i) - self.cg_q[i]
                if self.clamp[i] == 1:
                    ri[0] = 0.0
                if self.jacobi[None] == 1 and self.diag[i] > 0.0:
                    mi = 1.0 / self.diag[i]
            self.minv[i] = mi
            self.cg_r[i] = ri
            self.cg_d[i] = ti.Vector.zero(self.fp, self.lanes)
            self.cg_s[i] = ti.Vector.zero(self.fp, self.lanes)
            if ti.static(multigrid):
                self.multigrid.presmooth(i, ri)
            else:
                self.cg_u[i] = mi * ri
        if ti.static(multigrid):
            self.multigrid.vcycle(self.cg_r, self.cg_u, self.cg_idle)
        self._first_product()
        self._epilogue(tol2a, tol2b, cap)
        return self.cg_idle[None]

    @ti.kernel
    def _cg_iterations(self, n_iter: ti.template(), multigrid: ti.template()) -> ti.i32:
        """n_iter iterations of PCG in the single-reduction form of Chronopoulos & Gear (1989):
        one matrix-vector product and the dot products in one loop, so a Jacobi iteration is
        two parallel loops (the multigrid's V-cycle runs between them).  They all run in one
        launch; top-level loops run one after the other, the scalar statements between them
        once.  Once every lane has stopped the remaining iterations do nothing.
        State, lane by lane: r (cg_r), u = M^-1 r (cg_u), w = A u (cg_q), p (cg_d),
        s = A p (cg_s), gamma = r.u (cg_rr), delta = w.u (cg_dq), |r|^2 (cg_r2, the
        stopping test), alpha, beta.  Returns cg_idle."""
        for _ in ti.static(range(n_iter)):
            for iq in range(self.N):
                i = self.order[iq]
                if self.cg_idle[None] == 0 and self.unknown[i] == 1:
                    pi = self.cg_u[i] + self.cg_beta[None] * self.cg_d[i]
                    si = self.cg_q[i] + self.cg_beta[None] * self.cg_s[i]
                    self.cg_d[i] = pi
                    self.cg_s[i] = si
                    self.cg_x[i] += self.cg_alpha[None] * pi
                    ri = self.cg_r[i] - self.cg_alpha[None] * si
                    self.cg_r[i] = ri
                    if ti.static(multigrid):
                        self.multigrid.presmooth(i, ri)
                    else:
                        self.cg_u[i] = self.minv[i] * ri
            if ti.static(multigrid):
                self.multigrid.vcycle(self.cg_r, self.cg_u, self.cg_idle)
            gamma_old = self.cg_rr[None]
            if self.cg_idle[None] == 0:
                self.cg_rr[None] = ti.Vector.zero(ti.f64, self.lanes)
                self.cg_dq[None] = ti.Vector.zero(ti.f64, self.lanes)
                self.cg_r2[None] = ti.Vector.zero(ti.f64, self.lanes)
            for iq in range(self.N):
                i = self.order[iq]
                if self.cg_idle[None] == 0 and self.unknown[i] == 1:
                    w = self.row_apply(i, self.cg_u)
                    if self.clamp[i] == 1:
                        w[0] = 0.0
                    self.cg_q[i] = w
                    self.cg_rr[None] += ti.cast(self.cg_r[i] * self.cg_u[i], ti.f64)
                    self.cg_dq[None] += ti.cast(w * self.cg_u[i], ti.f64)
                    self.cg_r2[None] += ti.cast(self.cg_r[i] * self.cg_r[i], ti.f64)
            if self.cg_idle[None] == 0:
                going = 0
                for l in ti.static(range(self.lanes)):
                    if self.cg_done[None][l] == 0:
                        self.cg_iters[None][l] += 1
                        gamma = self.cg_rr[None][l]
                        if self.cg_r2[None][l] <= self.cg_target2[None][l] or \
                                self.cg_iters[None][l] >= self.cg_cap[None]:
                            self._stop_lane(l, 1)
                        else:
                            beta = gamma / gamma_old[l]
                            den = self.cg_dq[None][l] - beta * gamma / self.cg_alpha[None][l]
                            if den > 0.0:
                                self.cg_beta[None][l] = beta
                                self.cg_alpha[None][l] = gamma / den
                                going = 1
                            else:
                                self._stop_lane(l, 2)      # breakdown: not SPD here
                if going == 0:
                    self.cg_idle[None] = 1
        return self.cg_idle[None]

    @ti.kernel
    def _finish(self):
        """The lanes' results: p (the first; knowns keep their Dirichlet value), and with two
        lanes p_err (0 on particles without an unknown; a dummy takes its wall particle's
        value, no hydrostatic increment: the error solve has no gravity).  A lane without a
        right-hand side gives 0 on its unknowns."""
        for iq in range(self.N):
            i = self.order[iq]
            x = self.cg_x[i]
            if self.unknown[i] == 1 and self.cg_done[None][0] == 3:
                x[0] = 0.0
            self.p[i] = x[0]
            if ti.static(self.lanes == 2):
                e = x[1]
                if self.unknown[i] == 0 or self.cg_done[None][1] == 3:
                    e = 0.0
                self.p_err[i] = e
        if ti.static(self.lanes == 2):
            for iq in range(self.N):
                i = self.order[iq]
                if self.kind[i] == DUMMY:
                    w = self.wall_of[i]
                    e = 0.0
                    if self.unknown[w] == 1:
                        e = self.p_err[w]
                    self.p_err[i] = e

    @ti.kernel
    def _cg_result(self) -> ti.types.matrix(4, 2, ti.f64):
        """Per lane (a column): cg_done, iterations, |r|^2 at the stop, |b|^2, in one read."""
        out = ti.Matrix.zero(ti.f64, 4, 2)
        for l in ti.static(range(self.lanes)):
            out[0, l] = ti.cast(self.cg_done[None][l], ti.f64)
            out[1, l] = ti.cast(self.cg_iters[None][l], ti.f64)
            out[2, l] = self.cg_res2[None][l]
            out[3, l] = self.cg_bb[None][l]
        return out

    def solve(self, tol: float, max_iter: int, err_tol: float | None = None):
        """Conjugate gradients on A p = b (and A p_err = b_err to err_tol, default tol, with
        the position correction), warm-started from the current p (and p_err).  Returns a
        list with one (iterations, relative residual |r|/|b|, converged) per lane.  A launch
        and a read of a field each cost tens of microseconds here: the start is one kernel,
        each batch of iterations one kernel that returns the idle flag, the result one read."""
        mg = self.multigrid is not None
        if mg:                     # the hierarchy of this step's matrix
            self.multigrid.build()
        tols = [tol, tol if err_tol is None else err_tol]
        idle = self._cg_begin(tols[0] ** 2, tols[1] ** 2, max_iter, mg)
        while idle == 0:
            idle = self._cg_iterations(self.cg_batch, mg)
        self._finish()
        m = self._cg_result().to_numpy()
        out = []
        for lane in range(self.lanes):
            done, it, r2, bb = m[:, lane]
            if done == 3:
                out.append((0, 0.0, True))
                continue
            res = math.sqrt(max(r2, 0.0) / bb)
            if done == 4:
                out.append((0, res, False))
            else:
                out.append((int(it), res, bool(res <= tols[lane])))
        return out

    @ti.kernel
    def _largest_fluid_pressure(self) -> ti.f64:
        m = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1 and self.kind[i] == FLUID:
                ti.atomic_max(m, ti.abs(ti.cast(self.p[i], ti.f64)))
        return m

    @ti.kernel
    def _clear_clamp(self):
        for i in range(self.N):
            self.clamp[i] = 0
        self.n_clamped[None] = 0

    @ti.kernel
    def _update_active_set(self, delta: ti.f64, eps: ti.f64) -> ti.i32:
        """One step of the active set on the fluid rows: a free row with p < -eps joins, an
        active row with w = (A p - b) < -delta leaves (eps and delta: what the CG's tolerance
        leaves undecided, so that round-off does not move the set).  Returns how many rows
        changed; n_clamped counts the active ones."""
        changed = 0
        self.n_clamped[None] = 0
        for iq in range(self.N):
            i = self.order[iq]
            if self.unknown[i] == 1 and self.kind[i] == FLUID:
                if self.clamp[i] == 0:
                    if self.p[i] < -eps:
                        self.clamp[i] = 1
                        changed += 1
                else:
                    w = self.row_apply(i, self.p) - self.rhs[i]
                    if w < -delta:
                        self.clamp[i] = 0
                        changed += 1
                self.n_clamped[None] += self.clamp[i]
        return changed

    def solve_bounded(self, tol: float, max_iter: int, err_tol: float | None = None,
                      rounds: int = 20):
        """solve(), then the bound p >= 0 on the first lane's fluid rows by the active set
        (see the module's docstring), at most `rounds` further solves (each warm; the second
        lane stops at its warm start).  Returns (the lanes of solve(), the first lane's
        residual and convergence those of the last solve; the CG iterations the rounds
        added; the rounds)."""
        self._clear_clamp()
        lanes = self.solve(tol, max_iter, err_tol=err_tol)
        bb = float(self._cg_result().to_numpy()[3, 0])
        delta = tol * math.sqrt(max(bb, 0.0))
        eps = tol * self._largest_fluid_pressure()
        extra, n = 0, 0
        while n < rounds and self._update_active_set(delta, eps) > 0:
            it, res, ok = self.solve(tol, max_iter, err_tol=1e30)[0]
            lanes[0] = (lanes[0][0], res, ok)     # the residual of the last solve
            extra += it
            n += 1
        return lanes, extra, n

    def true_residual(self) -> float:
        """|b - A p| / |b| of the first lane, recomputed from scratch (tests)."""
        self._matvec(self.p, self.cg_tmp)
        r = self.rhs.to_numpy() - self.cg_tmp.to_numpy()
        b = self.rhs.to_numpy()
        mask = self.unknown.to_numpy() == 1
        return float(np.linalg.norm(r[mask]) / np.linalg.norm(b[mask]))
