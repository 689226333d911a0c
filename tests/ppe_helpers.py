"""Steps 1-5 of the ISPH step up to the assembled PPE, for the tests that inspect its rows."""
import numpy as np


def step_to_ppe(sol, dt):
    """Neighbours and rho at r_t, the predictor, rho* and the free surface at r*, the PPE
    rows (ppe.assemble raises SolverError on a row overflow)."""
    sol.build_neighbours(sol.x)
    sol.summation_density(sol.x, sol.rho)
    sol.predict(dt)
    sol.summation_density(sol.xs, sol.rho_star)
    sol.classify()
    sol.assemble_ppe(dt)


def dense_matrix(sol):
    """Row i of the PPE: diag_i p_i - sum_k coef_ik p_col(ik) (duplicate columns summed)."""
    n = sol.N
    unknown = sol.unknown.to_numpy() == 1
    diag = sol.ppe.diag.to_numpy()
    cnt = sol.ppe.row_count.to_numpy()
    col = sol.ppe.row_col.to_numpy()
    coef = sol.ppe.row_coef.to_numpy()
    A = np.zeros((n, n))
    for i in np.flatnonzero(unknown):
        A[i, i] += diag[i]
        np.add.at(A[i], col[i, :cnt[i]], -coef[i, :cnt[i]])
    return A, unknown
