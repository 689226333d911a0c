"""The load on a named wall segment: force, mean pressure and impulse (app/wall_loads.py)."""
import json
import os

import numpy as np
import pytest

from kernels.particles import FLUID, WALL

RHO0, G = 1000.0, 9.81


def test_hydrostatic_wall_force_of_a_synthetic_wall():
    # a vertical wall row dx/2 outside x = 1, one particle a spacing, p = rho0 g (H - y):
    # F = sum p dx = rho0 g H^2 / 2 (the midpoint rule is exact for a linear p)
    from app.wall_loads import segment_walls, wall_loads
    dx, H = 0.01, 0.3
    y = (np.arange(60) + 0.5) * dx                 # the wall is 0.6 m high
    x = np.column_stack([np.full_like(y, 1.0 + 0.5 * dx), y])
    p = np.maximum(RHO0 * G * (H - y), 0.0)
    fluid = np.array([[0.5, 0.1]])
    st = {"x": np.vstack([x, fluid]), "p": np.concatenate([p, [5.0]]),
          "kind": np.array([WALL] * len(y) + [FLUID]), "alive": np.ones(len(y) + 1, int)}
    seg = [[1.0, 0.0], [1.0, 0.6]]
    assert len(segment_walls(seg, st["x"], st["kind"], dx)) == 60
    out = wall_loads({"far": seg}, st, dx)
    assert out["far_force"] == pytest.approx(RHO0 * G * H * H / 2, rel=1e-9)
    assert out["far_pressure"] == pytest.approx(out["far_force"] / 0.6)
    # a segment on the lower half only takes the particles whose foot lies on it
    low = wall_loads({"low": [[1.0, 0.0], [1.0, 0.15]]}, st, dx)["low_force"]
    assert low == pytest.approx(np.sum(p[:15]) * dx)


def test_impulse_is_the_trapezoid_integral():
    from app.wall_loads import impulse
    t = np.linspace(0.0, 2.0, 21)
    assert impulse(t, 3.0 * np.ones_like(t))[-1] == pytest.approx(6.0)
    assert impulse(t, t)[-1] == pytest.approx(2.0)


def test_segment_setting_is_checked():
    from scenes import get_scene
    from scenes.base import SettingError
    sc = get_scene("hydrostatic")
    with pytest.raises(SettingError, match="segment 'w' must be"):
        sc.resolve({"wall_segments": {"w": [0.6, 0.0]}})
    with pytest.raises(SettingError, match="zero length"):
        sc.resolve({"wall_segments": {"w": [[0.6, 0.0], [0.6, 0.0]]}})


def test_tank_at_rest_loads_its_side_wall_hydrostatically(tmp_path):
    # the tank at rest (0.4 m deep, dx 0.04): the right wall's force is rho0 g H^2 / 2
    # = 784.8 N/m within 5 %, steady, and the impulse is F t
    from app.runner import read_csv, run_scene
    from scenes import get_scene
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "t_end": 0.3, "output_interval": 0.1, "gauge_interval": 0.02,
                    "wall_segments": {"right": [[0.6, 0.0], [0.6, 0.6]]}})
    out = str(tmp_path / "tank")
    run_scene(sc, s, out, force=True, quiet=True, threads=1)
    d = read_csv(os.path.join(out, "wall_loads.csv"))
    assert list(d) == ["t", "right_force", "right_pressure"] and len(d["t"]) >= 14
    want = RHO0 * G * 0.4 ** 2 / 2
    F = d["right_force"][d["t"] > 0.05]
    assert np.all(np.abs(F / want - 1.0) < 0.05), (F.min(), F.max(), want)
    summ = json.load(open(os.path.join(out, "summary.json")))["wall_loads"]["right"]
    assert summ["impulse_n_s_per_m"] == pytest.approx(want * d["t"][-1], rel=0.06)
    assert os.path.getsize(os.path.join(out, "wall_loads.png")) > 5000
