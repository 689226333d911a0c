"""The matrix-free PPE product (ppe_operator: matrix_free) against the stored rows: the same
operator to round-off on scenes with wet walls, corners and a free surface, and the same
pressure from CG."""
import numpy as np
import pytest

pytestmark = pytest.mark.slow     # whole-scene PPEs in debug mode: minutes

from ppe_helpers import step_to_ppe

DT = 2e-3


def built(scene_name, settings, operator, preconditioner, steps=3):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes import get_scene
    sc = get_scene(scene_name)
    s = sc.resolve(settings)
    ps = sc.create_particles(s)
    sol = ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], ppe_operator=operator,
                                      cg_preconditioner=preconditioner))
    for _ in range(steps):
        sol.step(DT)
    step_to_ppe(sol, DT)
    return sol


@pytest.mark.parametrize("scene,settings", [
    ("dambreak", {"dx": 0.006}),                   # a column against two walls, a dry bed
    ("sill", {"dx": 0.05}),                        # a wet bed, a sill's corners, an end wall
    ("ozmen2014", {"dx": 0.05}),                   # the hump's sloped walls, the open end
])
def test_matrix_free_product_equals_the_stored_rows(ti_debug, scene, settings):
    import taichi as ti
    from kernels.particles import WALL
    # multigrid keeps the rows stored, so both products can be taken on one assembly
    sol = built(scene, settings, "matrix_free", "multigrid")
    ppe = sol.ppe
    n = sol.N
    v, free, stored = (ti.field(ti.f64, shape=n) for _ in range(3))

    @ti.kernel
    def both():
        for i in range(n):
            free[i] = 0.0
            stored[i] = 0.0
            if ppe.unknown[i] == 1:
                free[i] = ppe.row_apply_free(i, v)
                stored[i] = ppe.row_apply_stored(i, v)

    unknown = sol.unknown.to_numpy() == 1
    wall = sol.kind.to_numpy() == WALL
    assert (unknown & wall).sum() >= 5            # wet wall rows, with their dummies' edges
    rng = np.random.default_rng(3)
    for _ in range(2):
        v.from_numpy(rng.standard_normal(n) * unknown)
        both()
        f, st = free.to_numpy(), stored.to_numpy()
        scale = np.abs(st).max()
        assert np.abs(f - st).max() <= 1e-11 * scale
        assert np.abs(f - st)[unknown & wall].max() <= 1e-11 * scale


def test_matrix_free_cg_gives_the_stored_pressure(ti_debug):
    # Jacobi CG on the same step with either product: the same pressure to the tolerance;
    # without multigrid the matrix-free assembly stores no row at all
    out = {}
    for op in ["stored", "matrix_free"]:
        sol = built("dambreak", {"dx": 0.006}, op, "jacobi")
        if op == "matrix_free":
            assert sol.ppe.row_count.to_numpy().max() == 0
        sol.p.fill(0.0)
        it, res, ok = sol.solve_pressure(1e-9, 3000)
        assert ok
        out[op] = (it, sol.p.to_numpy()[sol.unknown.to_numpy() == 1])
    (it_s, p_s), (it_f, p_f) = out["stored"], out["matrix_free"]
    assert abs(it_s - it_f) <= 2
    assert np.abs(p_f - p_s).max() <= 1e-6 * np.abs(p_s).max()
