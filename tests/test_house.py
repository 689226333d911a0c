"""The code's house: imports run one way (scenes -> particle set -> kernels -> app), no two
app modules import each other, no kernels file over 600 lines, files written with the
umask's mode, and the step's components work on their own."""
import ast
import os
import stat

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def imports_of(path):
    """Every module a file imports, at any depth (function-level imports included)."""
    tree = ast.parse(open(path).read(), filename=path)
    pkg = os.path.basename(os.path.dirname(path))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:                       # relative: within the file's package
                base = pkg + ("." + node.module if node.module else "")
                out.add(base)
                out.update(f"{base}.{a.name}" for a in node.names)
            elif node.module:
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def package_files(pkg):
    d = os.path.join(ROOT, pkg)
    return sorted(os.path.join(d, f) for f in os.listdir(d) if f.endswith(".py"))


def top(name):
    return name.split(".")[0]


def test_kernels_import_neither_app_nor_scenes():
    bad = {os.path.basename(f): sorted(m for m in imports_of(f) if top(m) in ("app", "scenes"))
           for f in package_files("kernels")}
    assert not {k: v for k, v in bad.items() if v}


def test_scenes_import_neither_taichi_nor_app():
    bad = {os.path.basename(f): sorted(m for m in imports_of(f) if top(m) in ("app", "taichi"))
           for f in package_files("scenes")}
    assert not {k: v for k, v in bad.items() if v}
    # and the only kernels module a scene reaches is the numpy particle set and kernel
    reached = {m for f in package_files("scenes") for m in imports_of(f) if top(m) == "kernels"}
    assert {m.split(".")[1] for m in reached if "." in m} <= {"particles", "sph_kernel", "settings"}


def app_import_graph():
    mods = {os.path.basename(f)[:-3]: f for f in package_files("app")}
    graph = {}
    for name, f in mods.items():
        deps = set()
        for m in imports_of(f):
            parts = m.split(".")
            if parts[0] == "app" and len(parts) > 1 and parts[1] in mods and parts[1] != name:
                deps.add(parts[1])
        graph[name] = deps
    return graph


def test_app_modules_have_no_import_cycle():
    graph = app_import_graph()
    assert "settings" in graph["cli"] and "settings" in graph["gui"] and "settings" in graph["sweep"]
    # depth-first search for a cycle of any length
    state, cycle = {}, []

    def visit(n, path):
        state[n] = 1
        for d in graph[n]:
            if state.get(d) == 1:
                cycle.append(path + [n, d])
            elif d not in state:
                visit(d, path + [n])
        state[n] = 2

    for n in graph:
        if n not in state:
            visit(n, [])
    assert not cycle, f"app modules that import each other: {cycle}"


def test_no_kernels_file_over_600_lines():
    long = {os.path.basename(f): n for f in package_files("kernels")
            if (n := len(open(f).read().splitlines())) > 600}
    assert not long


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_atomic_writes_take_the_umask_mode(tmp_path, umask):
    # Invariant: an atomically written file has the mode open() would give it, 0666 & ~umask
    from app.output import write_json, write_npz
    old = os.umask(umask)
    try:
        write_json(str(tmp_path / "a.json"), {"x": 1})
        write_npz(str(tmp_path / "b.npz"), x=np.zeros(3))
        with open(tmp_path / "c.txt", "w") as f:      # what a stream gets
            f.write("x")
    finally:
        os.umask(old)
    want = 0o666 & ~umask
    for name in ("a.json", "b.npz", "c.txt"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == want, name


def test_run_folder_files_share_one_mode(tmp_path):
    # Invariant: config.yaml, summary.json, final.npz, checkpoint.npz have the streams' mode
    from app.runner import run_scene
    from scenes import get_scene
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.05, "t_end": 0.01, "output_interval": 0.01})
    old = os.umask(0o022)
    try:
        out = str(tmp_path / "run")
        run_scene(sc, s, out, force=True, quiet=True, threads=1)
    finally:
        os.umask(old)
    modes = {}
    for dirpath, _, files in os.walk(out):
        for f in files:
            p = os.path.join(dirpath, f)
            modes[os.path.relpath(p, out)] = stat.S_IMODE(os.stat(p).st_mode)
    for must in ("config.yaml", "summary.json", "final.npz", "checkpoint.npz", "log.csv"):
        assert must in modes, must
    assert set(modes.values()) == {0o644}, modes


def _lattice_state(side, dx=0.01):
    """A square lattice of side x side fluid particles in a 0.3 m box, loaded into a
    ParticleState, with its neighbour grid (not built): (positions, prm, state, grid)."""
    from kernels.neighbours import NeighbourGrid
    from kernels.particles import FLUID, ParticleSet
    from kernels.solver import SolverParams
    from kernels.state import ParticleState
    k = np.arange(side)
    x = np.column_stack([a.ravel() for a in np.meshgrid(k * dx, k * dx)]) + 0.05
    n = len(x)
    ps = ParticleSet(x=x, v=np.zeros_like(x), kind=np.full(n, FLUID), wall_of=np.full(n, -1),
                     dx=dx, domain=(0.0, 0.3, 0.0, 0.3))
    prm = SolverParams()
    st = ParticleState(ps, prm)
    st.load(ps)
    return x, prm, st, NeighbourGrid(st, ps.domain, prm.skin_over_dx, prm.max_neighbours)


def test_components_on_their_own(ti_debug):
    # Law: the neighbour grid and the summation density, built without the solver, give a
    # lattice interior particle the lattice density (eq. 14) and exactly the lattice's
    # neighbours within r_list
    from kernels.density import SummationDensity
    from kernels.state import lattice_density
    dx = 0.01
    x, prm, st, grid = _lattice_state(20, dx)
    grid.build(st.x)
    dens = SummationDensity(st, grid)
    dens.compute(st.x, st.rho)
    mid = np.flatnonzero((np.abs(x[:, 0] - x[:, 0].mean()) < 2 * dx) &
                         (np.abs(x[:, 1] - x[:, 1].mean()) < 2 * dx))
    rho = st.rho.to_numpy()
    assert np.allclose(rho[mid], lattice_density(prm.rho0, dx, st.h_val), rtol=1e-12)
    d2 = ((x[mid, None, :] - x[None, :, :]) ** 2).sum(-1)
    want = (d2 < grid.r_list ** 2).sum(1) - 1
    assert np.array_equal(grid.nbr_count.to_numpy()[mid], want)


def test_neighbour_list_is_kept_while_it_covers(ti_debug):
    # Law (a Verlet list): the list built at r0 holds every pair within 2h at r as long as
    # no particle has moved more than skin/2 from r0, so `ensure` keeps it then; it builds
    # again past skin/2, after a particle is removed, or at a NaN position.  Kept or built,
    # the pairs within 2h are exactly the ones a fresh build finds.
    from kernels.neighbours import NeighbourGrid
    from kernels.state import SolverError
    x0, prm, st, grid = _lattice_state(16)
    n = len(x0)
    fresh = NeighbourGrid(st, grid.domain, prm.skin_over_dx, prm.max_neighbours)
    two_h = 2.0 * st.h_val

    def pairs_within_2h(g, x):
        cnt, nbr = g.nbr_count.to_numpy(), g.nbr.to_numpy()
        return {(i, j) for i in range(n) for j in nbr[i, :cnt[i]]
                if np.linalg.norm(x[i] - x[j]) < two_h}

    assert grid.ensure(st.x) is True and grid.builds == 1        # nothing built yet
    rng = np.random.default_rng(3)
    half = grid.half_skin
    step = rng.normal(size=x0.shape)
    step *= 0.95 * half / np.linalg.norm(step, axis=1).max()     # everyone under skin/2
    x1 = x0 + step
    st.x.from_numpy(x1)
    assert grid.ensure(st.x) is False and grid.builds == 1
    fresh.build(st.x)
    assert pairs_within_2h(grid, x1) == pairs_within_2h(fresh, x1)
    x2 = x1.copy()
    x2[7] = x0[7] + [1.05 * half, 0.0]                            # one particle past skin/2
    st.x.from_numpy(x2)
    assert grid.ensure(st.x) is True and grid.builds == 2
    assert grid.ensure(st.x) is False and grid.builds == 2        # built where it stands
    alive = st.alive.to_numpy()
    alive[11] = 0                                                 # a particle removed
    st.alive.from_numpy(alive)
    assert grid.ensure(st.x) is True and grid.builds == 3
    assert all(11 not in pair for pair in pairs_within_2h(grid, x2))
    x3 = x2.copy()
    x3[5, 0] = np.nan
    st.x.from_numpy(x3)
    with pytest.raises(SolverError):                              # the build reports it
        grid.ensure(st.x)


def test_departed_particles_leave_the_lists_without_a_build(ti_debug):
    # Law (drop_departed, the open end): a particle that leaves is taken out of every list,
    # each list keeping its order (a subsequence of the one built); the lists then equal a
    # fresh build's pairs among the particles still there, so `ensure` keeps them.  A
    # particle that comes back (added) still makes it build.
    from kernels.neighbours import NeighbourGrid
    x0, prm, st, grid = _lattice_state(16)
    n = len(x0)
    fresh = NeighbourGrid(st, grid.domain, prm.skin_over_dx, prm.max_neighbours)
    grid.build(st.x)
    builds = grid.builds
    before = [list(r[:c]) for r, c in zip(grid.nbr.to_numpy(), grid.nbr_count.to_numpy())]
    gone = [3, 40, 41, 120, 200]
    alive = st.alive.to_numpy()
    alive[gone] = 0
    st.alive.from_numpy(alive)
    grid.drop_departed()
    cnt, nbr = grid.nbr_count.to_numpy(), grid.nbr.to_numpy()
    assert all(cnt[g] == 0 for g in gone)
    for i in range(n):
        if alive[i]:
            assert list(nbr[i, :cnt[i]]) == [j for j in before[i] if alive[j]]
    assert sum(len(b) for b in before) - cnt.sum() > 5 * 20      # a real removal
    assert grid.ensure(st.x) is False and grid.builds == builds
    fresh.build(st.x)
    fc, fn = fresh.nbr_count.to_numpy(), fresh.nbr.to_numpy()
    assert all(set(nbr[i, :cnt[i]]) == set(fn[i, :fc[i]]) for i in range(n))
    alive[40] = 1                                                # one comes back
    st.alive.from_numpy(alive)
    assert grid.ensure(st.x) is True and grid.builds == builds + 1


@pytest.mark.slow
def test_a_solver_takes_one_snode_tree(ti_debug):
    # Taichi allows 512 SNode trees a runtime, and writing a field closes the tree being
    # filled: written one by one at construction, a solver's constants took ~26 trees and the
    # 22nd solver of a process crashed (segmentation fault).  The constants are written after
    # every field is made, so a solver, built and stepped, adds one tree.
    from taichi.lang import impl

    from kernels.solver import ISPHSolver, SolverParams
    from scenes import get_scene
    sc = get_scene("ozmen2014")
    s = sc.resolve({"dx": 0.05})
    trees = impl.get_runtime().prog.get_snode_tree_size
    before = trees()
    sol = ISPHSolver(sc.create_particles(s), SolverParams(h_over_dx=s["h_over_dx"]))
    sol.step(1e-3)
    assert trees() - before == 1
    assert sol.linear_solver.multigrid.omega[None] == 0.9       # the deferred values arrived
    assert sol.grid.cell_size[None] == sol.grid.r_list


@pytest.mark.parametrize("threads", [1, 2, 3, 16])
def test_loop_order_balances_the_threads_shares(threads):
    # Taichi's CPU backend gives each thread one contiguous share of a parallel loop;
    # loop_order must be a permutation (every particle visited once), the identity on one
    # thread, and give every share about its part of any contiguous run of busy particles
    # (the fluid first, and on the open-end hump only the fluid behind the front alive)
    from kernels.state import loop_order
    n = 7962
    order = loop_order(n, threads)
    assert order.dtype == np.int32
    assert np.array_equal(np.sort(order), np.arange(n))
    if threads == 1:
        assert np.array_equal(order, np.arange(n))
        return
    share = -(-n // threads)
    for busy in (np.arange(n) < 3600, np.arange(n) >= 5976, (np.arange(n) > 2000) & (np.arange(n) < 5000)):
        per_share = [busy[order[t * share:(t + 1) * share]].sum() for t in range(threads)]
        assert max(per_share) - min(per_share) <= 64 + busy.sum() * 0.02, per_share
    # blocks of 64 consecutive particles are visited in consecutive slots (one thread
    # writes a cache line)
    slot = np.argsort(order)
    for b in range(0, n, 64):
        block = np.arange(b, min(n, b + 64))
        assert np.array_equal(order[slot[b]:slot[b] + len(block)], block)
