"""Step 5 (method.md): the PPE solved by preconditioned conjugate gradients, matrix-free
in the sense that the matrix is never formed globally: the operator is the PPE's row_apply.

Own implementation (ti.linalg.MatrixFreeCG rebuilds its kernels every call): persistent
work vectors, a warm start from the last pressure, the single-reduction form of Chronopoulos
& Gear (1989), several iterations per kernel launch.  Preconditioners: Jacobi (1/diag) or
none, or the background-cell multigrid V-cycle of kernels/multigrid.py (the
cg_preconditioner setting).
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
        self.cg_batch = batch    # CG iterations per kernel launch
        self.multigrid = None
        if preconditioner == "multigrid":
            if grid is None:
                raise ValueError("cg_preconditioner 'multigrid' needs the neighbour grid")
            self.multigrid = CellMultigrid(state, ppe, grid)
            self.cg_batch = 1    # a V-cycle is ~20 loops: one iteration a launch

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
    def _set_knowns(self):
        """Particles without an unknown take their Dirichlet value (0 but on an
        extrapolated free surface)."""
        for i in range(self.N):
            if self.unknown[i] == 0:
                self.p[i] = self.p_known[i]

    @ti.kernel
    def _zero_unknowns(self):
        for i in range(self.N):
            if self.unknown[i] == 1:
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

    @ti.kernel
    def _cg_start_mg(self):
        """As _cg_start with u = M r by the multigrid V-cycle."""
        for i in range(self.N):
            ri = 0.0
            if self.unknown[i] == 1:
                ri = self.rhs[i] - self.cg_q[i]
            self.cg_r[i] = ri
            self.cg_d[i] = 0.0
            self.cg_s[i] = 0.0
            self.multigrid.presmooth(i, ri)
        self.multigrid.vcycle(self.cg_r, self.cg_u, self.cg_done)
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
    def _cg_iterations_mg(self, n_iter: ti.template()):
        """As _cg_iterations with u = M r by the multigrid V-cycle between the update of r
        and the product w = A u."""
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
                    self.multigrid.presmooth(i, ri)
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

    def solve(self, tol: float, max_iter: int):
        """Conjugate gradients on A p = b, warm-started from the current p.
        Returns (iterations, relative residual |r|/|b|, converged)."""
        self._set_knowns()
        bb = self._dot_rhs()
        if bb == 0.0:
            self._zero_unknowns()
            return 0, 0.0, True
        self._matvec(self.p, self.cg_q)
        mg = self.multigrid
        if mg is not None:
            mg.build()
            self.cg_done[None] = 0
            self._cg_start_mg()
        else:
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
            if mg is not None:
                self._cg_iterations_mg(self.cg_batch)
            else:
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
