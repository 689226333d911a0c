"""Step 5 (method.md): the PPE solved by preconditioned conjugate gradients on the PPE's
row_apply (stored rows, or recomputed matrix-free: the ppe_operator setting); the matrix is
never formed globally.

Own implementation (ti.linalg.MatrixFreeCG rebuilds its kernels every call): persistent
work vectors, a warm start from the last pressure, the single-reduction form of Chronopoulos
& Gear (1989), the start in one launch and several iterations per launch.  Preconditioners
(the cg_preconditioner setting): the background-cell multigrid V-cycle of
kernels/multigrid.py (default), Jacobi (1/diag) or none.
"""

import math

import numpy as np
import taichi as ti

from .multigrid import CellMultigrid
from .neighbours import NeighbourGrid
from .ppe import PressurePoisson
from .state import ParticleState, scalar_field


@ti.data_oriented
class ConjugateGradient:
    """Solves A p = b for the state's pressure on the rows that carry an unknown."""

    def __init__(self, state: ParticleState, ppe: PressurePoisson, preconditioner: str = "jacobi",
                 batch: int = 8, grid: NeighbourGrid | None = None):
        fp = state.fp
        n = self.N = state.N
        self.p, self.unknown, self.p_known = state.p, state.unknown, state.p_known
        self.diag, self.rhs = ppe.diag, ppe.rhs
        self.row_apply = ppe.row_apply
        sca = lambda: ti.field(fp, shape=n)  # noqa: E731
        self.cg_r, self.cg_d, self.cg_q, self.cg_s, self.cg_u = sca(), sca(), sca(), sca(), sca()
        self.minv = sca()        # Jacobi preconditioner 1/diag (1 when preconditioning is off)
        self.jacobi = scalar_field(ti.i32, 1 if preconditioner == "jacobi" else 0)
        self.cg_rr = ti.field(ti.f64, shape=())
        self.cg_dq = ti.field(ti.f64, shape=())
        self.cg_target2 = ti.field(ti.f64, shape=())
        self.cg_cap = ti.field(ti.i32, shape=())
        self.cg_iters = ti.field(ti.i32, shape=())
        self.cg_done = ti.field(ti.i32, shape=())
        self.cg_alpha = ti.field(ti.f64, shape=())
        self.cg_r2 = ti.field(ti.f64, shape=())
        self.cg_beta = ti.field(ti.f64, shape=())
        self.cg_bb = ti.field(ti.f64, shape=())
        self.cg_batch = batch    # CG iterations per kernel launch
        self.multigrid = None
        if preconditioner == "multigrid":
            if grid is None:
                raise ValueError("cg_preconditioner 'multigrid' needs the neighbour grid")
            self.multigrid = CellMultigrid(state, ppe, grid)
            self.cg_batch = 2    # an iteration with its V-cycle is ~12 loops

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
    def _zero_unknowns(self):
        for i in range(self.N):
            if self.unknown[i] == 1:
                self.p[i] = 0.0

    @ti.func
    def _prologue(self):
        """Dirichlet values on the knowns, |b|^2 into cg_bb, q = A p (the warm start)."""
        for i in range(self.N):
            if self.unknown[i] == 0:
                self.p[i] = self.p_known[i]
        self.cg_bb[None] = 0.0
        for i in range(self.N):
            if self.unknown[i] == 1:
                self.cg_bb[None] += ti.cast(self.rhs[i] * self.rhs[i], ti.f64)
        for i in range(self.N):
            q = 0.0
            if self.unknown[i] == 1:
                q = self.row_apply(i, self.p)
            self.cg_q[i] = q

    @ti.func
    def _first_product(self):
        """w = A u (in cg_q), gamma = r.u, delta = w.u, |r|^2."""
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

    @ti.func
    def _epilogue(self, tol2, cap):
        """The stopping target and the first step length.  cg_done: 0 iterate, 1 converged
        at the warm start, 3 no right-hand side (p = 0), 4 breakdown at the start."""
        bb = self.cg_bb[None]
        self.cg_target2[None] = tol2 * bb
        self.cg_cap[None] = cap
        self.cg_iters[None] = 0
        self.cg_beta[None] = 0.0
        if bb == 0.0:
            self.cg_done[None] = 3
        elif self.cg_r2[None] <= tol2 * bb:
            self.cg_done[None] = 1
        elif not self.cg_dq[None] > 0.0:
            self.cg_done[None] = 4
        else:
            self.cg_done[None] = 0
            self.cg_alpha[None] = self.cg_rr[None] / self.cg_dq[None]

    @ti.kernel
    def _cg_begin(self, tol2: ti.f64, cap: ti.i32, multigrid: ti.template()) -> ti.i32:
        """The start of PCG in one launch: r = b - A p, u = M^-1 r (Jacobi, none, or the
        multigrid's V-cycle), w = A u, gamma, delta, the target and alpha.  Returns cg_done."""
        self._prologue()
        self.cg_done[None] = 0
        for i in range(self.N):
            ri = 0.0
            mi = 1.0
            if self.unknown[i] == 1:
                ri = self.rhs[i] - self.cg_q[i]
                if self.jacobi[None] == 1 and self.diag[i] > 0.0:
                    mi = 1.0 / self.diag[i]
            self.minv[i] = mi
            self.cg_r[i] = ri
            self.cg_d[i] = 0.0
            self.cg_s[i] = 0.0
            if ti.static(multigrid):
                self.multigrid.presmooth(i, ri)
            else:
                self.cg_u[i] = mi * ri
        if ti.static(multigrid):
            self.multigrid.vcycle(self.cg_r, self.cg_u, self.cg_done)
        self._first_product()
        self._epilogue(tol2, cap)
        return self.cg_done[None]

    @ti.kernel
    def _cg_result(self) -> ti.types.vector(4, ti.f64):
        """(cg_done, iterations, |r|^2, |b|^2) in one read."""
        return ti.Vector([ti.cast(self.cg_done[None], ti.f64), ti.cast(self.cg_iters[None], ti.f64),
                          self.cg_r2[None], self.cg_bb[None]])

    @ti.kernel
    def _cg_iterations(self, n_iter: ti.template(), multigrid: ti.template()) -> ti.i32:
        """n_iter iterations of PCG in the single-reduction form of Chronopoulos & Gear (1989):
        one matrix-vector product and both dot products in one loop, so a Jacobi iteration is
        two parallel loops (the multigrid's V-cycle runs between them).  They all run in one
        launch; top-level loops run one after the other, the scalar statements between them
        once.  After convergence the remaining iterations of the launch do nothing.
        State: r (cg_r), u = M^-1 r (cg_u), w = A u (cg_q), p (cg_d), s = A p (cg_s),
        gamma = r.u (cg_rr), delta = w.u (cg_dq), |r|^2 (cg_r2, the stopping test), alpha,
        beta.  Returns cg_done."""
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
                    if ti.static(multigrid):
                        self.multigrid.presmooth(i, ri)
                    else:
                        self.cg_u[i] = self.minv[i] * ri
            if ti.static(multigrid):
                self.multigrid.vcycle(self.cg_r, self.cg_u, self.cg_done)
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
        return self.cg_done[None]

    def solve(self, tol: float, max_iter: int, build: bool = True):
        """Conjugate gradients on A p = b, warm-started from the current p.
        Returns (iterations, relative residual |r|/|b|, converged).  A launch and a read of
        a field each cost tens of microseconds here: the start is one kernel, each batch of
        iterations one kernel that returns the done flag, the result one read."""
        mg = self.multigrid is not None
        if mg and build:           # build False: the matrix is the last solve's
            self.multigrid.build()
        done = self._cg_begin(tol * tol, max_iter, mg)
        while done == 0:
            done = self._cg_iterations(self.cg_batch, mg)
        if done == 3:
            self._zero_unknowns()
            return 0, 0.0, True
        _, it, r2, bb = self._cg_result()
        res = math.sqrt(max(r2, 0.0) / bb)
        if done == 4:
            return 0, res, False
        return int(it), res, bool(res <= tol)

    def true_residual(self) -> float:
        """|b - A p| / |b| recomputed from scratch (tests)."""
        self._matvec(self.p, self.cg_q)
        r = self.rhs.to_numpy() - self.cg_q.to_numpy()
        b = self.rhs.to_numpy()
        mask = self.unknown.to_numpy() == 1
        return float(np.linalg.norm(r[mask]) / np.linalg.norm(b[mask]))
