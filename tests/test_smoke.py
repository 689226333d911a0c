"""Every scene runs a few steps at a coarse spacing, and the step stays finite."""
import numpy as np
import pytest

from app.runner import make_solver
from scenes import get_scene, scene_names

COARSE = {"hydrostatic": {"dx": 0.04}, "dambreak": {"dx": 0.008},
          "ozmen2014": {"dx": 0.05}, "sill": {"dx": 0.1}, "lobovsky2014": {"dx": 0.03}}
SLOW = {"ozmen2014", "sill", "lobovsky2014"}          # their first steps compile the open end / settle: a minute


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
                                  for n in scene_names()])
def test_scene_steps(name):
    sc = get_scene(name)
    s = sc.resolve(COARSE.get(name, {}))
    solver, ps, _ = make_solver(sc, s)
    n0 = ps.count(0)
    for _ in range(5):
        info = solver.step()
        assert info.cg_converged
        assert np.isfinite(info.max_speed)
    st = solver.state()
    assert np.all(np.isfinite(st["x"])) and np.all(np.isfinite(st["p"]))
    assert info.n_fluid + solver.removed_total == n0
