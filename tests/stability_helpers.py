"""The one-step map's Jacobian: linear stability of a particle state under the scheme."""
import numpy as np


def one_step_jacobian(solver, dt: float, fluid, rel_eps: float = 1e-6):
    """J of (x, v) -> (x', v') over the particles `fluid` for one step of length dt, by
    one-sided differences from the solver's current state (checkpoint / restore: each column
    is the same step from a state that differs in one coordinate).  Scaled so that x is in
    units of e_x = rel_eps dx and v in e_x / dt: an eigenvalue lambda is the growth of its
    mode in one step, ln|lambda| / dt its rate in time.  The state is restored at the end.
    Use a tight CG tolerance: the columns are differences of 1e-6 of a spacing."""
    ck = solver.checkpoint()
    x0, v0 = ck["x"].copy(), ck["v"].copy()
    ex = rel_eps * solver.dx
    ev = ex / dt
    nf = len(fluid)

    def step_from(x, v):
        c = dict(ck)
        c["x"], c["v"] = x, v
        solver.restore(c)
        solver.step(dt)
        return (solver.x.to_numpy()[fluid].ravel() / ex,
                solver.v.to_numpy()[fluid].ravel() / ev)

    X1, V1 = step_from(x0, v0)
    J = np.zeros((4 * nf, 4 * nf))
    for col in range(4 * nf):
        x, v = x0.copy(), v0.copy()
        part, rest = divmod(col, 2 * nf)
        i, c = divmod(rest, 2)
        if part == 0:
            x[fluid[i], c] += ex
        else:
            v[fluid[i], c] += ev
        X, V = step_from(x, v)
        J[:2 * nf, col] = X - X1
        J[2 * nf:, col] = V - V1
    solver.restore(ck)
    return J
