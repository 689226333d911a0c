"""The fluid's memory order refilled in the cells' Z order (kernels/spatial_order.py): a pure
relabelling.  The Morton key against hand-worked values; the order a permutation of the
fluid slots that leaves walls and dummies where they are, with neighbours near in memory;
a run with sorts every 3 steps the same flow as one without, to the solves' round-off; and
a checkpoint taken in a sorted order restoring the same state."""
import numpy as np
import pytest

from kernels.particles import FLUID, WALL


@pytest.fixture(scope="module")
def ti_one_thread():
    """Debug Taichi on one CPU thread: the cell insertion's atomics in a fixed order, so a
    restored run is bit-equal to the one that was not stopped."""
    from kernels.runtime import init_taichi
    return init_taichi(arch="cpu", precision="f64", debug=True, threads=1)


def test_morton_key_interleaves_the_cells_bits():
    from kernels.spatial_order import morton_key
    cx = np.array([0, 1, 0, 1, 2, 3, 2 ** 20])
    cy = np.array([0, 0, 1, 1, 0, 5, 0])
    # (3, 5): x = 011, y = 101 -> y2 x2 y1 x1 y0 x0 = 1 0 0 1 1 1 = 39; x bit 20 -> bit 40
    assert morton_key(cx, cy).tolist() == [0, 1, 2, 3, 4, 39, 2 ** 40]


def test_fluid_cell_order_is_a_permutation_of_the_fluid_slots():
    from kernels.spatial_order import fluid_cell_order
    rng = np.random.default_rng(7)
    n, dx = 3000, 0.01
    kind = np.where(rng.random(n) < 0.7, FLUID, WALL)
    # a 40 x 75 lattice in a shuffled memory order
    ij = np.stack(np.meshgrid(np.arange(40), np.arange(75), indexing="ij"), -1).reshape(-1, 2)
    x = (ij[rng.permutation(n)] + 0.5) * dx
    alive = np.ones(n, dtype=np.int32)
    fluid = np.flatnonzero(kind == FLUID)
    gone = fluid[::17]
    alive[gone] = 0
    x[gone[0]] = np.nan                                  # a particle that left, its x NaN
    cell = 0.027
    src = fluid_cell_order(x, alive, fluid, (0.0, 0.0), cell)
    assert np.array_equal(np.sort(src), fluid)           # each fluid particle once
    n_alive = len(fluid) - len(gone)
    assert set(src[n_alive:].tolist()) == set(gone.tolist())    # those that left: last
    assert np.all(np.diff(src[n_alive:]) > 0)                   # in their present order
    # the alive ones in nondecreasing Morton key of their cell
    from kernels.spatial_order import morton_key
    c = np.floor(x[src[:n_alive]] / cell).astype(np.int64)
    assert np.all(np.diff(morton_key(c[:, 0], c[:, 1]).astype(np.float64)) >= 0)
    # neighbours in space are near in memory: the median index distance of pairs within
    # 2.5 dx falls from about a third of the set to tens
    def median_gap(pos):
        d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        i, j = np.nonzero(np.triu(d < 2.5 * dx, 1))
        return np.median(j - i)
    before = median_gap(x[fluid[alive[fluid] == 1]])
    after = median_gap(x[src[:n_alive]])
    assert before > 300 and after < 40, (before, after)


def _dambreak(ti_one_thread, interval, **extra):
    from kernels.solver import ISPHSolver, SolverParams
    from scenes import get_scene
    sc = get_scene("dambreak")
    s = sc.resolve({"dx": 0.01})
    from kernels.settings import solver_arguments
    prm = SolverParams(**{**solver_arguments(s), "cg_tol": 1e-12, "error_cg_tol": 1e-12,
                          "particle_sort_interval": interval, **extra})
    return ISPHSolver(sc.create_particles(s), prm)


@pytest.mark.slow
def test_sorted_run_is_the_same_flow(ti_one_thread):
    # the same steps with the fluid re-sorted every 3 steps and never: equal to round-off
    # (the CG stopped at 1e-12, so the solves' tolerance does not hide a relabelling error),
    # walls and dummies never moved in memory, state() in the scene's order
    plain, sorted_ = _dambreak(ti_one_thread, 0), _dambreak(ti_one_thread, 3)
    kind = sorted_.kind.to_numpy()
    for k in range(10):
        a = plain.step()
        b = sorted_.step(a.dt)
        # the iterations to within one: the stopping test |r| <= 1e-12 |b| can be crossed one
        # iteration apart by round-off alone (measured 2026-12-25 at step 9: 35 and 34
        # iterations, final residuals 8.27e-13 and 8.28e-13); the states below are the check
        assert abs(a.cg_iterations - b.cg_iterations) <= 1 and \
            a.n_free_surface == b.n_free_surface
    co = sorted_.cell_order
    assert co.sorts == 3 and not co.identity
    assert np.array_equal(co.scene_index[kind != FLUID], np.flatnonzero(kind != FLUID))
    sa, sb = plain.state(), sorted_.state()
    assert np.array_equal(sa["kind"], sb["kind"]) and np.array_equal(sa["alive"], sb["alive"])
    assert np.array_equal(sa["free_surface"], sb["free_surface"])
    assert np.abs(sa["x"] - sb["x"]).max() < 1e-14
    assert np.abs(sa["v"] - sb["v"]).max() < 1e-12
    p_scale = np.abs(sa["p"]).max()
    assert np.abs(sa["p"] - sb["p"]).max() < 1e-10 * p_scale
    # the fields themselves are in slot order: different from the scene's
    assert not np.array_equal(sorted_.x.to_numpy(), sb["x"])


@pytest.mark.slow
def test_checkpoint_in_sorted_order_restores_the_run(ti_one_thread):
    # a checkpoint written after sorts, restored into a fresh solver, continues exactly
    a = _dambreak(ti_one_thread, 2)
    for _ in range(5):
        a.step()
    ck = {k: np.copy(v) for k, v in a.checkpoint().items()}
    b = _dambreak(ti_one_thread, 2)
    b.restore(ck)
    assert np.array_equal(b.cell_order.scene_index, a.cell_order.scene_index)
    for _ in range(4):
        ia, ib = a.step(), b.step()
        assert ia.dt == ib.dt and ia.cg_iterations == ib.cg_iterations
    assert a.cell_order.sorts == 4 and b.cell_order.sorts == 2
    sa, sb = a.state(), b.state()
    for q in ("x", "v", "p"):
        assert np.array_equal(sa[q], sb[q]), q
    bad = dict(ck, scene_index=np.zeros_like(ck["scene_index"]))
    with pytest.raises(ValueError, match="scene_index"):
        _dambreak(ti_one_thread, 2).restore(bad)
