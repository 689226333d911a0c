"""Verification scenes run for real: hydrostatic tank and Martin & Moyce dam break."""
import json
import os

import numpy as np
import pytest

from app.runner import run_scene
from scenes import get_scene


@pytest.fixture(scope="module")
def hydrostatic_run(tmp_path_factory):
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.02, "t_end": 2.0})
    out = str(tmp_path_factory.mktemp("hydrostatic"))
    summary = run_scene(sc, s, out, force=True, quiet=True)
    return sc, s, out, summary


def test_hydrostatic_pressure(hydrostatic_run):
    # at rest, p = rho0 g (H - y) in the interior (RMS over interior fluid, relative to rho0 g H).
    # The scene's default free_surface_pressure extrapolated puts p = 0 where the water ends
    # (docs/notes/archive/pressure_field.md): measured 0.18-0.76 % at dx = 0.02 over 3 runs at round-off
    # (isph validate --quality quick), 0.43 +- 0.04 % at dx 0.01; with the paper's p = 0 at
    # the surface particles' centres 2.05 +- 0.02 % (half a spacing's weight missing)
    m = hydrostatic_run[3]["metrics"]
    assert m["pressure_rms_error"] < 0.01


def test_hydrostatic_rest_and_containment(hydrostatic_run):
    sc, s, out, summary = hydrostatic_run
    m = summary["metrics"]
    # the largest speed anywhere over 2 s stays below 0.1 m/s = 0.05 sqrt(g H)
    # (measured 0.090 m/s at the free-surface corners; the median is ~0.015 m/s)
    assert m["max_speed_run"] < 0.1
    # no particle crossed a wall, none lost: count and mass (equal masses) exact
    assert m["fluid_outside_walls"] == 0
    assert m["n_fluid_final"] == summary["particles"]["fluid"]
    assert summary["cg_non_converged_steps"] == 0


def test_hydrostatic_level_kept(hydrostatic_run):
    # volume conservation seen by the gauge definition: the level stays at H within dx/4
    from app.gauges import surface_elevation
    from app.runner import load_snapshot
    sc, s, out, _ = hydrostatic_run
    st = load_snapshot(os.path.join(out, "final.npz"))
    h = s["h_over_dx"] * s["dx"]
    for x in (0.15, 0.3, 0.45):
        assert abs(surface_elevation(x, st, s["dx"], h) - s["depth"]) < 0.25 * s["dx"]


@pytest.fixture(scope="module")
def dambreak_run(tmp_path_factory):
    sc = get_scene("dambreak")
    s = sc.resolve({"t_end": 0.17})      # T = t sqrt(2g/a) = 3.15 > 3
    out = str(tmp_path_factory.mktemp("dambreak"))
    return sc, s, out, run_scene(sc, s, out, force=True, quiet=True)


def test_dambreak_front_against_martin_moyce(dambreak_run):
    # the surge front Z/a against Martin & Moyce's Table 2 up to T = 3 at dx = a/20 (800 fluid
    # particles): every point within -5 % .. +20 %, mean |difference| at most 12 %
    m = dambreak_run[3]["metrics"]
    err = np.array(m["front_rel_error"])
    assert len(err) == 13                    # Table 2 has 13 points with T <= 3
    assert err.min() >= -0.05 and err.max() <= 0.20, err
    assert m["front_mean_rel_error"] <= 0.12


def test_dambreak_residual_column_against_martin_moyce(dambreak_run):
    # the residual column at the left wall, eta/eta_0 against Martin & Moyce's Table 6 at
    # dx = a/20: its 10 points with tau = t sqrt(g/a) <= 2.23 (t_end 0.17 s); measured at
    # a/10, a/20, a/40 (t_end 0.2 s, 11 points): mean |difference| 2.3, 1.7, 1.6 %, the
    # largest 5 %
    m = dambreak_run[3]["metrics"]
    err = np.array(m["height_rel_error"])
    assert len(err) == 10
    assert np.all(np.abs(err) <= 0.08), err
    assert m["height_mean_rel_error"] <= 0.04


def test_height_errors_against_table_6():
    from scenes.dambreak import height_errors, martin_moyce_height
    a, eta0 = 0.05715, 0.1143
    tau, h = martin_moyce_height()
    assert len(tau) == 17 and np.all(np.diff(tau) > 0) and np.all(np.diff(h) < 0)
    t = tau / np.sqrt(9.81 / a)
    # the table itself: no difference; 10 % higher everywhere: +10 % at every point
    for scale, expect in ((1.0, 0.0), (1.1, 0.1)):
        tau_e, _, h_sim, err = height_errors(t, scale * h * eta0, a, eta0)
        np.testing.assert_allclose(err, expect, atol=1e-12)
        assert len(err) == 17
    # only the table's times that the run covers
    tau_e, _, _, err = height_errors(t[:5], h[:5] * eta0, a, eta0)
    assert len(err) == 5 and tau_e[-1] == tau[4]


def test_martin_moyce_measures_only_for_their_column():
    # Tables 2 and 6 are of a column twice as high as wide: a column half as high (the
    # lobovsky2014 scene's) gets no comparison with them
    from types import SimpleNamespace
    sc = get_scene("dambreak")
    t = np.linspace(0.0, 0.2, 101)
    probes = {"t": t, "front": 0.05715 * (1.0 + 18.5 * t), "column_height": 0.1143 * (1 - 2 * t)}
    run = SimpleNamespace(probes=probes)
    m = sc.metrics(sc.resolve({}), run)
    assert m["front_mean_rel_error"] > 0 and m["height_mean_rel_error"] > 0
    assert sc.metrics(sc.resolve({"column_height": 0.05}), run) == {}


def test_dambreak_output_contract(dambreak_run):
    sc, s, out, summary = dambreak_run
    for f in ("config.yaml", "log.csv", "summary.json", "final.png", "gauges.csv"):
        assert os.path.isfile(os.path.join(out, f)), f
    assert not os.path.exists(os.path.join(out, "INCOMPLETE"))
    snaps = sorted(os.listdir(os.path.join(out, "snapshots")))
    assert len(snaps) >= 8
    z = np.load(os.path.join(out, "snapshots", snaps[-1]))
    for k in ("t", "x", "y", "u", "v", "p", "rho", "kind", "free_surface"):
        assert k in z.files
    assert set(np.unique(z["kind"])) == {0, 1, 2}
    with open(os.path.join(out, "gauges.csv")) as f:
        header = f.readline().strip().split(",")
    assert header == ["t", "x=0.1143", "x=0.2286"]
    js = json.load(open(os.path.join(out, "summary.json")))
    assert js["particles"]["fluid"] == 800 and js["steps"] > 100
    assert js["mean_cg_iterations"] > 0 and js["particle_steps_per_s"] > 0
    log = np.genfromtxt(os.path.join(out, "log.csv"), delimiter=",", names=True)
    assert len(log) == js["steps"]
    assert np.all(log["cg_residual"] <= s["cg_tol"])
    # mass: a closed tank keeps every particle
    assert np.all(log["n_fluid"] == 800)


def test_cg_failure_stops_run_and_keeps_last_good_state(tmp_path):
    # a solve capped at 1 iteration never meets 1e-6: after 10 such steps in a row the run
    # stops with a diagnostic, marks the folder INCOMPLETE and keeps the last good state
    from app.simulation import BlowUp
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "t_end": 1.0, "cg_max_iter": 1, "cg_tol": 1e-6})
    out = str(tmp_path / "run")
    with pytest.raises(BlowUp) as e:
        run_scene(sc, s, out, quiet=True)
    assert "CG did not converge for 10 steps" in str(e.value)
    assert os.path.exists(os.path.join(out, "INCOMPLETE"))
    assert os.path.exists(os.path.join(out, "last_good.npz"))
    js = json.load(open(os.path.join(out, "summary.json")))
    assert js["status"] == "failed" and js["steps"] == 10
    assert "metrics" not in js


def test_runaway_speed_stops_run_and_keeps_last_good_state(tmp_path):
    # a particle thrown at 10 times the free fall over the domain's height (sqrt(2 g L_y))
    # is a blow-up: the run stops with a diagnostic instead of creeping on at a vanishing dt
    from app.simulation import BlowUp, Simulation
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "t_end": 1.0})
    out = str(tmp_path / "run")
    kicked = {}

    def kick(sim):
        if sim.solver.step_count == 3 and not kicked:
            v = sim.solver.v.to_numpy()
            f = np.flatnonzero(sim.solver.kind.to_numpy() == 0)
            v[f[len(f) // 2]] = [0.0, 1.2 * sim.speed_limit]
            sim.solver.v.from_numpy(v)
            kicked["limit"] = sim.speed_limit
    with pytest.raises(BlowUp) as e:
        run_scene(sc, s, out, quiet=True, extra_callbacks={"kick": (kick, lambda sim: True)})
    dom = sc.create_particles(s).domain
    assert kicked["limit"] == pytest.approx(10 * np.sqrt(2 * 9.81 * (dom[3] - dom[2])))
    assert "free fall" in str(e.value)
    assert os.path.exists(os.path.join(out, "INCOMPLETE"))
    assert os.path.exists(os.path.join(out, "last_good.npz"))


@pytest.mark.slow
def test_cli_blow_up_exit_code(tmp_path):
    from app.cli import main
    out = str(tmp_path / "run")
    rc = main(["run", "hydrostatic", "--out", out, "--quiet", "--set", "dx=0.04",
               "--set", "cg_max_iter=1", "--set", "cg_tol=1e-6"])
    assert rc == 3
