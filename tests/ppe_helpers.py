"""Steps 1-5 of the ISPH step up to the assembled PPE, for the tests that inspect its rows."""


def step_to_ppe(sol, dt):
    """Neighbours and rho at r_t, the predictor, rho* and the free surface at r*, the PPE
    rows (ppe.assemble raises SolverError on a row overflow)."""
    sol.build_neighbours(sol.x)
    sol.summation_density(sol.x, sol.rho)
    sol.predict(dt)
    sol.summation_density(sol.xs, sol.rho_star)
    sol.classify()
    sol.assemble_ppe(dt)
