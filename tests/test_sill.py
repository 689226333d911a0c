"""The sill scene: dam break over a triangular sill in a closed flume, pool at rest behind it.

Geometry and settings at the default dx; one short coarse run (dx = 0.05, 3.6 s: the front
passes G4 at about 1.0 s and G10 at about 3.2 s) checked for stability, exact mass, the pool at
rest before the bore, the front reaching G10, metrics and the report.
"""
import json
import os

import numpy as np
import pytest

from kernels.particles import DUMMY, FLUID, WALL
from scenes import get_scene
from scenes.base import SettingError
from scenes.geometry import nearest

RHO_G = 1000.0 * 9.81


@pytest.fixture(scope="module")
def scene():
    return get_scene("sill")


@pytest.fixture(scope="module")
def default_set(scene):
    s = scene.resolve()
    return s, scene.create_particles(s)


# ------------------------------------------------------------------ settings and geometry
def test_defaults(scene):
    s = scene.resolve()
    assert (s["flume_length"], s["gate_x"], s["reservoir_depth"]) == (38.0, 15.5, 0.75)
    assert (s["sill_toe"], s["sill_base"], s["sill_height"], s["pool_level"]) == \
        (25.5, 6.0, 0.4, 0.15)
    assert s["dx"] == 0.025 and s["t_end"] == 40.0 and s["gauge_interval"] == 0.02
    assert scene.gauges(s) == {"G4": 19.5, "G10": 25.5, "G13": 28.5, "G20": 35.5}
    bed = scene.bed_elevation(s, np.array([10.0, 25.5, 27.0, 28.5, 30.375, 31.5, 35.5]))
    np.testing.assert_allclose(bed, [0.0, 0.0, 0.2, 0.4, 0.15, 0.0, 0.0], atol=1e-12)
    assert scene.wet_edge_x(s) == pytest.approx(30.375)


def test_particle_counts_default_dx(scene, default_set):
    s, ps = default_set
    dx = s["dx"]
    n_res = round(15.5 / dx) * round(0.75 / dx)
    assert n_res == 18600 == scene.reservoir_count(s)
    n_pool = ps.count(FLUID) - n_res
    # pool area: level 0.15 from the wet edge 30.375 m to the end wall, less the sill face
    # under it (a triangle 1.125 m long, 0.15 m high)
    area = (38.0 - 30.375) * 0.15 - 0.5 * (31.5 - 30.375) * 0.15
    assert area / dx ** 2 == pytest.approx(1695.0)
    assert n_pool > 0
    assert abs(n_pool - area / dx ** 2) < 0.1 * area / dx ** 2    # 1695 measured (0 %)
    assert ps.outlet_x is None
    # one wall row and two dummy rows along the boundary: 1 m + 38 m + 1 m of walls and bed,
    # plus 0.054 m for the sill faces' slope (1605 wall particles measured)
    length = 40.0 + 2 * np.hypot(3.0, 0.4) - 6.0
    assert abs(ps.count(WALL) - length / dx) < 10
    assert 1.9 < ps.count(DUMMY) / ps.count(WALL) < 2.1


def test_pool_geometry(scene, default_set):
    s, ps = default_set
    dx = s["dx"]
    n_res = scene.reservoir_count(s)
    fluid = ps.x[ps.kind == FLUID]
    res, pool = fluid[:n_res], fluid[n_res:]
    # reservoir: the fluid block behind the gate
    assert res[:, 0].min() == pytest.approx(dx / 2) and res[:, 0].max() < 15.5
    assert res[:, 1].max() == pytest.approx(0.75 - dx / 2)
    # pool: downstream of the wet edge, below the level, above the bed by dx/2 or more
    assert pool[:, 0].min() > 30.375 and pool[:, 0].max() < 38.0
    assert pool[:, 1].max() < 0.15
    bed = scene.bed_elevation(s, pool[:, 0])
    assert np.all(pool[:, 1] - bed >= 0.49 * dx)
    # over the flat bed the pool is the lattice: 6 rows at dx = 0.025
    flat = pool[pool[:, 0] > 31.5 + dx]
    np.testing.assert_allclose(np.unique(np.round(flat[:, 1] / dx - 0.5, 9)), np.arange(6))


def test_no_fluid_near_boundary(default_set):
    s, ps = default_set
    dx = s["dx"]
    fluid = ps.x[ps.kind == FLUID]
    solid = ps.x[ps.kind != FLUID]
    d = np.linalg.norm(fluid - solid[nearest(fluid, solid)], axis=1)
    assert d.min() >= 0.5 * dx
    assert d.min() > 0.99 * dx      # measured: 1.0 dx (the wall row is dx/2 beyond the line)


def test_initial_pressure_hydrostatic(scene, default_set):
    s, ps = default_set
    n_res = scene.reservoir_count(s)
    p, y = ps.pressure, ps.x[:, 1]
    assert p is not None and np.all(p >= 0.0)
    f = np.flatnonzero(ps.kind == FLUID)
    np.testing.assert_allclose(p[f[:n_res]], RHO_G * (0.75 - y[f[:n_res]]))
    np.testing.assert_allclose(p[f[n_res:]], RHO_G * (0.15 - y[f[n_res:]]))
    solid = ps.kind != FLUID
    x = ps.x[:, 0]
    under_res = solid & (x < 15.5) & (y < 0.75)
    np.testing.assert_allclose(p[under_res], RHO_G * (0.75 - y[under_res]))
    dry = solid & (x > 16.0) & (x < 28.5)
    assert np.all(p[dry] == 0.0)
    under_pool = solid & (x > 32.0) & (y < 0.0)
    np.testing.assert_allclose(p[under_pool], RHO_G * (0.15 - y[under_pool]))


def test_dry_bed_has_no_pool(scene):
    s = scene.resolve({"dx": 0.1, "pool_level": 0.0})
    ps = scene.create_particles(s)
    assert ps.count(FLUID) == scene.reservoir_count(s) == 155 * 8


@pytest.mark.parametrize("override, name", [
    ({"gate_x": 40.0}, "gate_x"),
    ({"sill_toe": 10.0}, "sill_toe"),
    ({"sill_base": 20.0}, "sill_base"),
    ({"sill_toe": 36.0}, "sill_base"),
    ({"sill_height": 1.2}, "sill_height"),
    ({"pool_level": 0.5}, "pool_level"),
    ({"pool_level": 0.4}, "pool_level"),
    ({"pool_level": -0.1}, "pool_level"),
    ({"reservoir_depth": 1.0}, "reservoir_depth"),
    ({"gauges": [19.5, 40.0]}, "gauges"),
    ({"gauges": [0.0]}, "gauges"),
    ({"gauges": [19.5, 19.6]}, "gauges"),
    ({"dx": 0.3}, "dx"),
    ({"flume_length": -1.0}, "flume_length"),
    ({"sill_hieght": 0.3}, "sill_hieght"),
])
def test_bad_settings(scene, override, name):
    with pytest.raises(SettingError) as e:
        scene.resolve(override)
    assert name in str(e.value) and ("allowed" in str(e.value) or "unknown" in str(e.value))


# ------------------------------------------------------------------ a short coarse run
DX_RUN, T_RUN = 0.05, 3.6


@pytest.fixture(scope="module")
def run(scene, tmp_path_factory):
    from app.runner import RunData, run_scene
    s = scene.resolve({"dx": DX_RUN, "t_end": T_RUN, "output_interval": 0.1})
    out = str(tmp_path_factory.mktemp("sill"))
    summary = run_scene(scene, s, out, force=True, quiet=True)
    return s, out, summary, RunData(out)


def _snapshots(rd):
    from app.runner import load_snapshot
    return [load_snapshot(f) for f in rd.snapshot_files()]


@pytest.mark.slow
def test_run_stable(scene, run):
    s, out, summary, rd = run
    assert summary["status"] == "finished"
    assert summary["t_end_reached"] >= T_RUN - 1e-9
    for st in _snapshots(rd) + [rd.final_state]:
        f = (st["kind"] == FLUID) & (st["alive"] == 1)
        x, y = st["x"][f, 0], st["x"][f, 1]
        assert np.all(np.isfinite(st["x"][f]))
        assert np.all((x > 0.0) & (x < 38.0))
        assert np.all(y > scene.bed_elevation(s, x))


@pytest.mark.slow
def test_run_mass_exact(scene, run):
    s, out, summary, rd = run
    n0 = summary["particles"]["fluid"]
    assert n0 == scene.reservoir_count(s) + 424     # 310 x 15 + the pool at dx = 0.05
    assert np.all(rd.log["n_fluid"] == n0)
    assert summary["removed_particles"] == 0
    assert int((rd.final_state["kind"] == FLUID).sum()) == n0


@pytest.mark.slow
def test_pool_at_rest_before_bore(scene, run):
    """The pool is settled before t = 0 (settle_time 3 s: run alone, damped, velocities then
    zeroed).  Measured at dx = 0.05 over the first 0.5 s at the scene's defaults (scheme isph,
    one run, docs/notes/2026-12-24d_consistent_rows.md): the pool's fastest particle 0.078 m/s
    over every step, 0.016 m/s over the flat bed, median <= 0.0023 m/s, 0.7 % faster than
    0.05 m/s (before the rows exact for water at rest and the dry walls' dummies, isph kept
    the film on the sill face at 0.15-0.18 m/s and ran the sill on a scheme of its own; without
    settling: 0.43 m/s, 0.14 m/s over the flat bed, 7 % faster than 0.05 m/s).  The front is
    then still 5 m from the sill.  Later the 3-particle-deep pool stirs up (a known defect,
    see the docstring of scenes/sill.py)."""
    s, out, summary, rd = run
    n_res = scene.reservoir_count(s)
    snaps = [st for st in _snapshots(rd) if st["t"] <= 0.5 + 1e-9]
    assert len(snaps) >= 5
    for st in snaps:
        f = np.flatnonzero(st["kind"] == FLUID)
        pool = f[f >= n_res]
        sp = np.linalg.norm(st["v"][pool], axis=1)
        assert np.median(sp) < 0.01
        assert np.mean(sp > 0.05) < 0.02
        flat = st["x"][pool, 0] > 31.5
        assert sp[flat].max() < 0.05
        assert sp.max() < 0.1
    pr = rd.probes
    early = pr["t"] <= 0.5 + 1e-9
    assert pr["pool_flat_max_speed"][early].max() < 0.05
    assert pr["pool_max_speed"][early].max() < 0.1
    assert pr["front"][early].max() < 20.0
    m = summary["metrics"]
    assert m["pool_flat_max_speed_first_0.5s"] < 0.05
    assert rd.config["settling"]["steps"] > 0


@pytest.mark.slow
def test_front_reaches_G10(scene, run):
    s, out, summary, rd = run
    depth = rd.gauges["G10"] - scene.bed_elevation(s, 25.5)
    assert depth[0] == 0.0
    assert depth[-1] > 0.05          # measured 0.13 m at t = 3.5 s
    g4 = rd.gauges["G4"]
    assert g4[-1] > 0.1               # the reservoir's outflow passes G4
    # G20 in the pool: still at its initial depth, 0.15 m, within a centimetre
    assert np.all(np.abs(rd.gauges["G20"] - 0.15) < 0.01)


@pytest.mark.slow
def test_metrics(run):
    s, out, summary, rd = run
    m = summary["metrics"]
    json.dumps(m)
    assert m["G4_arrival_exp_s"] == pytest.approx(1.34)
    assert m["G20_arrival_exp_s"] == pytest.approx(7.43)
    assert 0.7 < m["G4_arrival_sim_s"] < 1.6          # measured 1.04 s
    assert m["G4_rms_depth_error_m"] < 0.1             # measured 0.044 m
    assert m["G20_arrival_sim_s"] is None              # the bore has not reached the pool
    assert m["G20_rms_depth_error_m"] < 0.02           # the pool at rest: 0.007 m
    g20 = m["gauges"]["G20"]
    labels = [p["peak"] for p in g20["peaks"]]
    assert any("reflected bore" in x for x in labels)
    refl = [p for p in g20["peaks"] if "reflected bore" in p["peak"]][0]
    assert refl["t"] == pytest.approx(10.87) and refl["h_exp"] == pytest.approx(0.53)
    assert refl["h_sim"] is None                       # not reached in 3.6 s
    assert m["n_fluid_min"] == m["n_fluid_max"]


@pytest.mark.slow
def test_report(scene, run):
    s, out, summary, rd = run
    text = open(os.path.join(out, "report.md")).read()
    assert "## Metrics" in text and "| G4 |" in text and "| G20 |" in text
    assert "RMS depth error" in text and "gauges_depth.png" in text
    assert os.path.getsize(os.path.join(out, "gauges_depth.png")) > 10000
    pics = [f for f in os.listdir(out) if f.startswith("pressure_t")]
    assert pics == ["pressure_t03.00s.png"]            # of 3, 6, 10, 20 s only 3 s is reached
    from app.report_context import ReportContext
    files = scene.report(s, rd, ReportContext(out))
    assert files[0] == "report.md" and "gauges_depth.png" in files
    assert all(os.path.exists(os.path.join(out, f)) for f in files)


# ------------------------------------------------------------------ the flume's bed friction
@pytest.mark.parametrize("dx", [0.05, 0.025])
def test_bed_friction_is_the_flumes_manning(ti_debug, scene, dx):
    """The sill's wall shear (its YAML's physics) on a plug stream over the bed, the way the
    water moves in this model without a turbulence closure (the first particle at about the
    depth mean): its shear read as Manning's n = u* h^(1/6) / (U sqrt(g)) at the flume's
    depths 0.15-0.5 m and speeds 1-2 m/s lies within 25 % of the n = 0.0125 s m^-1/3 that
    the data's source gives the flume.  The rough law with Strickler's ks for that n
    (1.1 mm) gives a plug 1.3-1.6 times that n (docs/validation/sill.md)."""
    from test_solver import _stream_over_bed
    s = scene.resolve({})
    n_flume, g = 0.0125, 9.81
    kw = dict(nu=s["nu"], wall_shear=s["wall_shear"], wall_roughness=s["wall_roughness"])
    for U in (1.0, 2.0):
        tau, _, _ = _stream_over_bed(ti_debug, kw, U=U, dx=dx)
        us = np.sqrt(tau / 1000.0)
        for h in (0.15, 0.3, 0.5):
            n = us * h ** (1 / 6) / (U * np.sqrt(g))
            assert 0.75 * n_flume < n < 1.25 * n_flume, (dx, U, h, n)   # 0.0097-0.0137
        rough, _, _ = _stream_over_bed(ti_debug, dict(kw, wall_roughness=0.0011), U=U, dx=dx)
        n_rough = np.sqrt(rough / 1000.0) * 0.3 ** (1 / 6) / (U * np.sqrt(g))
        assert n_rough > 1.2 * n_flume, (dx, U, n_rough)
