"""Stability at the extremes of the knobs a user can turn (issue 6).

Every run here asserts the same four things: it finished (no NaN: the run loop's NaN checker
raises otherwise), no fluid particle crossed a wall (every alive fluid particle lies inside the
scene's boundary outline and above its bed), the largest speed stayed bounded, and the pressure
solve converged at every step.  The bound on speed is physical: a dam break's front runs at
2 sqrt(g H) (Ritter), so nothing should move faster than 2 sqrt(2 g H) with H the deepest water
(a particle falling freely from the top of the column reaches sqrt(2 g H)).

Where the solver refuses: dx, courant (<= 0.5), beta (0.5 .. 0.9999), h_over_dx (1 .. 2) are
range-checked settings; a fixed dt above dt_limit() (eq. 20 at Courant 0.5 and the force
criterion) is cut to it, or stops the run with fixed_dt_check=stop.
"""
import math
import os

import numpy as np
import pytest

from app.runner import RunData, run_scene
from app.simulation import BlowUp
from kernels.particles import FLUID
from scenes import get_scene

G = 9.81


def run(tmp_path, scene_name, threads=None, **over):
    sc = get_scene(scene_name)
    s = sc.resolve(over)
    out = str(tmp_path / f"{scene_name}")
    summary = run_scene(sc, s, out, force=True, quiet=True, make_report=False, threads=threads)
    return sc, s, summary, RunData(out)


def assert_stable(sc, s, summary, rd, depth):
    """Finished, contained, bounded, converged."""
    assert summary["status"] == "finished"
    assert summary["cg_non_converged_steps"] == 0
    assert np.all(rd.log["cg_converged"] == 1)
    vmax = float(np.max(rd.log["max_speed"]))
    assert math.isfinite(vmax) and vmax < 2.0 * math.sqrt(2.0 * G * depth), vmax
    ps = sc.create_particles(s)
    line = np.asarray(ps.outlines[0])
    st = rd.final_state
    fl = (st["kind"] == FLUID) & (st["alive"] == 1)
    x, y = st["x"][fl, 0], st["x"][fl, 1]
    assert np.all((x > line[:, 0].min()) & (x < line[:, 0].max()))
    assert np.all(y > np.asarray(sc.bed_elevation(s, x)))
    if ps.outlet_x is None:                   # a closed box keeps every particle
        assert int(fl.sum()) == ps.count(FLUID)
    return vmax


DAM = dict(t_end=0.17)                          # the surge front reaches x = 3.2 a
DAM_DEPTH = 0.1143


def front_moved(rd):
    return float(rd.probes["front"][-1]) > 2.5 * 0.05715


@pytest.mark.slow
def test_coarsest_dx_open_channel(tmp_path):
    """ozmen2014 at dx = 0.05 (5 particles deep, 465 fluid particles) for 2 s."""
    sc, s, summary, rd = run(tmp_path, "ozmen2014", dx=0.05, t_end=2.0, output_interval=1.0)
    assert_stable(sc, s, summary, rd, s["h0"])
    assert summary["particles"]["fluid"] == 93 * 5


@pytest.mark.slow
@pytest.mark.parametrize("over", [{"beta": 0.999}, {"h_over_dx": 1.0}])
def test_open_channel_extremes(tmp_path, over):
    """ozmen2014 (the position correction at Courant 0.4) at dx = 0.05 for 2 s at the
    free-surface threshold's and the smoothing length's extremes, where the dam break's
    error correction overshoots (docs/notes/archive/pressure_field.md, "The position correction's limit")."""
    sc, s, summary, rd = run(tmp_path, "ozmen2014", dx=0.05, t_end=2.0, output_interval=1.0,
                             **over)
    assert_stable(sc, s, summary, rd, s["h0"])


@pytest.mark.slow
def test_finest_dx_tank(tmp_path):
    """The hydrostatic tank at dx = 0.004 (15,000 fluid particles) for 0.1 s."""
    sc, s, summary, rd = run(tmp_path, "hydrostatic", dx=0.004, t_end=0.1, output_interval=0.1)
    vmax = assert_stable(sc, s, summary, rd, s["depth"])
    assert vmax < 0.1


@pytest.mark.slow
def test_largest_courant(tmp_path):
    sc, s, summary, rd = run(tmp_path, "dambreak", courant=0.5, **DAM)
    assert_stable(sc, s, summary, rd, DAM_DEPTH)
    assert front_moved(rd)


@pytest.mark.slow
def test_fixed_dt_above_limit_is_cut_and_said(tmp_path, capsys):
    sc, s, summary, rd = run(tmp_path, "dambreak", dt=0.01, **DAM)
    assert_stable(sc, s, summary, rd, DAM_DEPTH)
    assert summary["dt_cut_steps"] == len(rd.log["dt"]) > 0
    assert np.all(rd.log["dt"] < 0.01)
    assert "above the stability limit" in capsys.readouterr().err


def test_fixed_dt_above_limit_refused_with_stop(tmp_path):
    with pytest.raises(BlowUp) as e:
        run(tmp_path, "dambreak", dt=0.01, fixed_dt_check="stop", **DAM)
    assert "'dt'" in str(e.value) and "stability limit" in str(e.value)
    assert os.path.exists(tmp_path / "dambreak" / "INCOMPLETE")


@pytest.mark.slow
@pytest.mark.parametrize("nu", [0.0, 1e-4])        # inviscid, 100 x water
def test_viscosity_extremes(tmp_path, nu):
    sc, s, summary, rd = run(tmp_path, "dambreak", nu=nu, **DAM)
    assert_stable(sc, s, summary, rd, DAM_DEPTH)
    assert front_moved(rd)


@pytest.mark.slow
@pytest.mark.parametrize("beta", [0.93, 0.999])
def test_free_surface_threshold_extremes(tmp_path, beta):
    sc, s, summary, rd = run(tmp_path, "dambreak", beta=beta, **DAM)
    assert_stable(sc, s, summary, rd, DAM_DEPTH)
    assert front_moved(rd)


def test_free_surface_threshold_below_limit_refused():
    """beta = 0.9 blew the dam break up (t = 0.11 s, a particle through the wall): refused."""
    from scenes.base import SettingError
    with pytest.raises(SettingError) as e:
        get_scene("dambreak").resolve({"beta": 0.9})
    assert "'beta'" in str(e.value) and "0.93" in str(e.value)


@pytest.mark.slow
@pytest.mark.parametrize("h_over_dx", [1.0, 2.0])
def test_smoothing_length_extremes(tmp_path, h_over_dx):
    """h = l0 and h = 2 l0 (the neighbour capacity grows with h: 104 per particle at 2 l0)."""
    sc, s, summary, rd = run(tmp_path, "dambreak", h_over_dx=h_over_dx, **DAM)
    assert_stable(sc, s, summary, rd, DAM_DEPTH)
    assert front_moved(rd)


@pytest.mark.slow
def test_hydrostatic_long_hold(tmp_path):
    """10 s at rest: the level and the bulk stay put; the surface layer is the known defect.

    Measured at dx = 0.02 (600 particles), largest speed per second of simulated time: with
    dt = 0.002 s (0.044 sqrt(l0/g)) the surface layer's kinetic energy grew 50-fold between 3 and
    5 s (0.47 m/s); at the default surface_coef 0.02 (dt 0.0009 s) four runs of five stayed
    under 0.091 m/s for 10 s (one to 12 s) and one had its top row break up at 9-10 s
    (0.23 m/s); with surface_coef 0.015 it broke up at 8 s (0.44 m/s), with
    density_relaxation 0.5 at 10 s (0.30 m/s).  In every run the level stayed within 0.2 dx and
    the bulk below the top three rows at rest (median speed 0.005-0.027 m/s).  The bound below
    is the worst seen plus a margin.

    On one thread: with two, the atomic cell insertion makes every run a different round-off
    realisation of this defect, and one in several ends with the top row broken up (a CI run
    of 2026-12-16 had the level 0.27 dx low at x = 0.15 m); one thread makes the run the
    same every time, so the bound tests the scheme, not the draw.  For the same reason the
    preconditioner is pinned to Jacobi, the run this bound was set on: another preconditioner
    solves to the same tolerance but is another draw.  Measured 2026-12-17 (the largest level
    error at the three x after 10 s, in dx; the unperturbed run, then perturbation 1e-6 dx
    with seeds 1-3): Jacobi at cg_tol 1e-4: 0.11 (this test's run), 0.10, 0.30, 0.12;
    multigrid at 1e-4: 0.32, 0.14, 0.19, 0.08; multigrid at 1e-5: 0.07, 0.22, 0.08, 0.06.
    One draw in four leaves the bound with either preconditioner at 1e-4: the defect is
    the scheme's (the free surface, issue 11), not the solver's."""
    sc, s, summary, rd = run(tmp_path, "hydrostatic", threads=1, t_end=10.0, output_interval=5.0,
                             cg_preconditioner="jacobi")
    vmax = assert_stable(sc, s, summary, rd, s["depth"])
    assert vmax < 0.5
    st = rd.final_state
    fl = st["kind"] == FLUID
    y, sp = st["x"][fl, 1], np.linalg.norm(st["v"][fl], axis=1)
    assert np.median(sp[y < s["depth"] - 3 * s["dx"]]) < 0.05       # the bulk has not drifted
    from app.gauges import surface_elevation
    h = s["h_over_dx"] * s["dx"]
    for x in (0.15, 0.3, 0.45):
        assert abs(surface_elevation(x, st, s["dx"], h) - s["depth"]) < 0.25 * s["dx"]


@pytest.mark.slow
def test_tank_surface_row_holds_at_the_large_step(tmp_path):
    """The tank at rest at a step of 0.005 s (0.11 sqrt(l0/g), 2,000 steps for 10 s) with the
    surface particles' pressure gradient along their normal (surface_pressure_gradient
    normal): the top row stays one row of 30, evenly spaced, and the water at rest.

    With the full gradient (the paper's) the top row pairs: its particles' horizontal
    positions are weakly anti-restored (the one-step map's largest eigenvalue 1.0052 at
    dt 0.003 s, a real mode of the top row's horizontal positions, e-folding in 0.6 s; with
    the normal gradient 1.0002, the tank's sloshing), and at dt 0.003 s its gaps went to
    0.0-1.8 dx within 3 s and the row broke up by 4 s (0.18 m/s at 4.5 s).  Measured with
    the normal gradient at dt_max 0.005 for 60 s (12,000 steps): gaps 0.88-1.02 dx, 30
    surface particles throughout, the largest speed 0.013-0.016 m/s after the start's
    0.08 m/s, interior error 0.42 % (docs/notes/archive/pressure_field.md, "The surface row pairs")."""
    sc, s, summary, rd = run(tmp_path, "hydrostatic", threads=1, t_end=10.0, output_interval=1.0,
                             surface_coef=0.0, dt_max=0.005)
    assert_stable(sc, s, summary, rd, s["depth"])
    assert summary["steps"] == 2000
    t, v = rd.log["t"], rd.log["max_speed"]
    assert v[t > 1.0].max() < 0.05 * math.sqrt(G * s["depth"])     # 0.099 m/s; measured 0.016
    assert summary["metrics"]["pressure_rms_error"] < 0.01
    from app.runner import load_snapshot
    for f in rd.snapshot_files()[1:]:
        st = load_snapshot(f)
        fs = (st["kind"] == FLUID) & (st["free_surface"] == 1)
        assert fs.sum() == round(s["tank_length"] / s["dx"])          # the top row, whole
        gaps = np.diff(np.sort(st["x"][fs, 0])) / s["dx"]
        assert gaps.min() > 0.75 and gaps.max() < 1.25, (st["t"], gaps.min(), gaps.max())


@pytest.mark.slow
@pytest.mark.parametrize("gradient, consistent", [("full", False), ("full", True),
                                                  ("normal", True)])
def test_tank_one_step_map_surface_modes(gradient, consistent):
    """Linear stability of the tank at rest (dx 0.04, 150 fluid particles, its defaults at a
    step of 0.003 s) under one step: the eigenvalues of the Jacobian of (x, v) -> (x', v')
    (tests/stability_helpers.py).  Without the rows exact for water at rest (method.md,
    departure 7: `consistent` False) the full pressure gradient on the surface particles
    (the paper's) has a real eigenvalue above 1 that belongs to the top row's horizontal
    positions: they pair (measured 1.0076, 80 % of the mode in the top row; at dx 0.02
    1.0052), which is why the surface particles take the normal component (departure 3).
    With the consistent rows that mode is gone under either gradient (measured with the full
    one: 0.99968, 2026-12-24); with the normal gradient no mode grows faster than the tank's
    sloshing, a complex pair within 4e-4 of the unit circle (measured |lambda| 1.00038), and
    none is static."""
    from kernels.runtime import init_taichi
    from kernels.settings import solver_arguments
    from kernels.solver import ISPHSolver, SolverParams
    from stability_helpers import one_step_jacobian
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "surface_coef": 0.0, "cg_tol": 1e-12, "cg_max_iter": 5000})
    init_taichi(arch="cpu", precision="f64", threads=1)
    rows = {} if consistent else {"wall_gravity_flux": False, "hydrostatic_consistency": False,
                                  "gradient_renormalisation": False}
    # the full gradient's cases under the density test, as they were measured (the paper's
    # surface); with the support test their largest static eigenvalue is 1.0030 (not
    # consistent) and 1.00087 (consistent), both still above 1; the normal gradient's case
    # (the isph scheme) runs its defaults
    if gradient == "full":
        rows = {**rows, "surface_test": "density"}
    prm = SolverParams(**{**solver_arguments(s), "surface_pressure_gradient": gradient, **rows})
    solver = ISPHSolver(sc.create_particles(s), prm)
    dt = 0.003
    for _ in range(100):                      # past the start's transient (0.3 s)
        solver.step(dt)
    fluid = np.flatnonzero(solver.kind.to_numpy() == FLUID)
    top = solver.x.to_numpy()[fluid, 1] > s["depth"] - s["dx"]
    lam, vec = np.linalg.eig(one_step_jacobian(solver, dt, fluid))
    # the static modes: eigenvalues on the real axis (a period of 2,000 steps or more)
    static = np.flatnonzero(np.abs(lam.imag) < 3e-3)
    if not consistent:
        k = static[np.argmax(lam.real[static])]
        w = np.abs(vec[:, k]) ** 2
        nf = len(fluid)
        per_particle = w[:2 * nf].reshape(-1, 2).sum(1) + w[2 * nf:].reshape(-1, 2).sum(1)
        share_top = per_particle[top].sum() / per_particle.sum()
        assert lam.real[k] > 1.004 and share_top > 0.6, (lam[k], share_top)
    else:
        assert np.all(lam.real[static] < 1.0005), lam[static]
        if gradient == "normal":
            # measured: no static mode at all (every eigenvalue 0.0089 or more off the
            # real axis: each displacement is restored, as an oscillation)
            assert np.abs(lam).max() < 1.001, np.abs(lam).max()


SMALL_SILL = dict(flume_length=6.0, gate_x=1.0, reservoir_depth=0.3, sill_toe=2.0,
                  sill_base=1.0, sill_height=0.1, wall_height=0.5, gauges=[1.5, 5.0],
                  dx=0.02, t_end=1.0, output_interval=0.5)


@pytest.mark.slow
@pytest.mark.parametrize("pool_level, layers", [(0.02, 1), (0.04, 2)])
def test_thin_pool_layer(tmp_path, pool_level, layers):
    """A pool one or two particles deep, settled, stays in place while the bore comes."""
    sc, s, summary, rd = run(tmp_path, "sill", pool_level=pool_level, **SMALL_SILL)
    assert sc.pool_level_discrete(s) == pytest.approx(layers * s["dx"])
    assert_stable(sc, s, summary, rd, s["reservoir_depth"])
    pr = rd.probes
    before = pr["front"] < s["sill_toe"]
    assert before.sum() > 5
    assert pr["pool_flat_max_speed"][before].max() < 0.1


def _tank_dt(depth, dx=0.02):
    from kernels.runtime import init_taichi
    from kernels.solver import ISPHSolver, SolverParams
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": dx, "depth": depth, "tank_height": depth + 0.2})
    init_taichi(arch="cpu", precision="f64")
    sol = ISPHSolver(sc.create_particles(s), SolverParams(h_over_dx=s["h_over_dx"]))
    return sol, s


def test_pressure_bound_sets_the_step_under_deep_water():
    """dt <= pressure_coef l0 / sqrt(p_max / rho0) (kernels/solver.py, stable_dt): under 1.6 m
    of water it is the step (before the first step p_max is the hydrostatic pressure over
    the fluid's height), under 0.4 m the largest step is; it moves with the depth, not with
    sqrt(l0/g) as the free-surface bound does."""
    sol, s = _tank_dt(1.6)
    prm = sol.params
    x, kind = sol.x.to_numpy(), sol.kind.to_numpy()
    y = x[kind == FLUID, 1]
    p_max = prm.rho0 * G * (y.max() - y.min())
    assert sol.stable_dt() == pytest.approx(prm.pressure_coef * s["dx"] / math.sqrt(p_max / prm.rho0),
                                            rel=1e-12)
    assert sol.stable_dt() < 0.8 * prm.dt_max
    sol.last_pmax = 4.0 * p_max                    # an impact: four times that pressure
    assert sol.stable_dt() == pytest.approx(0.5 * prm.pressure_coef * s["dx"] /
                                            math.sqrt(p_max / prm.rho0), rel=1e-12)
    shallow, _ = _tank_dt(0.4)
    assert shallow.stable_dt() == shallow.params.dt_max
    # the step grows by at most dt_growth (1.2) a step
    shallow.last_dt = 1e-4
    assert shallow.stable_dt() == pytest.approx(shallow.params.dt_growth * 1e-4, rel=1e-12)


@pytest.mark.slow
def test_deep_tank_holds_at_the_pressure_bound(tmp_path):
    """1.6 m of water at rest, dx 0.02 (6,400 particles), 4 s at the defaults: the step is the
    pressure bound's (0.5 l0/sqrt(g H) = 2.5 ms).  At twice that step (5 ms, the largest step
    of the defaults, with the bound off) the bed row oscillates and the run blew up at 0.97 s
    (89.7 m/s); at 0.7 of it (3.5 ms) it held 10 s under 0.021 m/s after the start
    (docs/notes/2026-12-24g_pressure_step_bound.md)."""
    sc, s, summary, rd = run(tmp_path, "hydrostatic", threads=1, t_end=4.0, output_interval=2.0,
                             depth=1.6, tank_height=2.0)
    assert_stable(sc, s, summary, rd, s["depth"])
    dt = rd.log["dt"]
    assert np.median(dt) == pytest.approx(0.5 * s["dx"] / math.sqrt(G * (s["depth"] - s["dx"])),
                                          rel=0.02)
    t, v = rd.log["t"], rd.log["max_speed"]
    assert v[t > 1.0].max() < 0.02 * math.sqrt(G * s["depth"]), v[t > 1.0].max()   # 0.079 m/s
