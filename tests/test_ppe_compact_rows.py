"""The PPE's compact rows (kernels/ppe.py, compact_rows): the products read a compressed-sparse-
row copy of the padded rows the assembly writes.  It must hold every entry of every row, in
the row's order (so a product is bit for bit the padded one's), and a copy that would not fit
its capacity stops the step with an error that says so."""
import numpy as np
import pytest

pytestmark = pytest.mark.slow     # whole-scene PPEs in debug mode: minutes

from ppe_helpers import dense_matrix, step_to_ppe

DT = 2e-3


def assembled(scene_name, settings, steps=3, **solver_kw):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes import get_scene
    sc = get_scene(scene_name)
    s = sc.resolve(settings)
    ps = sc.create_particles(s)
    sol = ISPHSolver(ps, SolverParams(h_over_dx=s["h_over_dx"], **solver_kw))
    for _ in range(steps):
        sol.step(DT)
    step_to_ppe(sol, DT)
    return sol


@pytest.mark.parametrize("scene,settings,kw", [
    ("sill", {"dx": 0.05}, {}),                       # wet wall rows with their dummies' edges
    ("ozmen2014", {"dx": 0.05}, {"density_error_correction": "position"}),  # two lanes
])
def test_compact_rows_hold_the_padded_rows_in_order(ti_debug, scene, settings, kw):
    sol = assembled(scene, settings, **kw)
    ppe = sol.ppe
    cnt = ppe.row_count.to_numpy()
    col, coef = ppe.row_col.to_numpy(), ppe.row_coef.to_numpy()
    start = ppe.row_start.to_numpy()
    ccol, ccoef = ppe.csr_col.to_numpy(), ppe.csr_coef.to_numpy()
    assert start[0] == 0
    np.testing.assert_array_equal(np.diff(start), cnt)          # a prefix sum of the counts
    assert start[-1] == cnt.sum() > 0
    unknown = sol.unknown.to_numpy() == 1
    assert (cnt[~unknown] == 0).all()                          # a Dirichlet row has no entry
    for i in np.flatnonzero(cnt):
        np.testing.assert_array_equal(ccol[start[i]:start[i + 1]], col[i, :cnt[i]])
        np.testing.assert_array_equal(ccoef[start[i]:start[i + 1]], coef[i, :cnt[i]])
    # the mean row the capacity is sized for (capacity.CSR_MEAN_ROW_CAPACITY = 40)
    assert cnt.mean() < 25


def test_product_of_the_compact_rows_is_the_matrix(ti_debug):
    import taichi as ti
    sol = assembled("sill", {"dx": 0.05})
    ppe, n = sol.ppe, sol.N
    A, unknown = dense_matrix(sol)           # from the padded rows
    v, out = ti.field(ti.f64, shape=n), ti.field(ti.f64, shape=n)

    @ti.kernel
    def product():
        for i in range(n):
            out[i] = 0.0
            if ppe.unknown[i] == 1:
                out[i] = ppe.row_apply_stored(i, v)

    x = np.random.default_rng(5).standard_normal(n) * unknown
    v.from_numpy(x)
    product()
    ref = A @ x
    assert np.abs(out.to_numpy() - ref)[unknown].max() <= 1e-12 * np.abs(ref).max()


def test_compact_rows_overflow_stops_the_step(ti_debug):
    from kernels.ppe import PressurePoisson
    from kernels.state import SolverError, write_pending_values
    sol = assembled("sill", {"dx": 0.05}, steps=1)
    # a second PPE on the same state whose compact rows hold 2 entries a particle on
    # average: the sill's rows need about 14
    small = PressurePoisson(sol.particle_state, sol.grid, sol.params, csr_mean_row_capacity=2)
    write_pending_values()
    with pytest.raises(SolverError, match="compact rows hold"):
        small.assemble(DT)
