"""The ozmen2014 scene: dam break onto a dry bed over a triangular hump, open end
(Ozmen-Cagatay et al. 2014; docs/method.md Case A).

Geometry, settings, hooks and the Table 1/2 comparison are checked on the particle set and
on a synthetic run folder (no Taichi); one coarse run (dx = 0.03, t = 3 s, ~30-60 s on two
cores) checks stability, containment, the front over the hump, the open end and the report.
"""
import json
import math
import os

import numpy as np
import pytest

from kernels.particles import DUMMY, FLUID, WALL
from kernels.sph_kernel import w_numpy
from scenes import get_scene
from scenes.base import SettingError

G = 9.81


@pytest.fixture(scope="module")
def scene():
    return get_scene("ozmen2014")


# ---------------------------------------------------------------- settings and particles
def test_defaults(scene):
    s = scene.resolve()
    assert (s["reservoir_length"], s["h0"], s["channel_length"], s["wall_height"]) == \
        (4.65, 0.25, 8.9, 0.3)
    assert (s["hump_start"], s["hump_base"], s["hump_height"]) == (1.5, 1.0, 0.075)
    assert (s["dx"], s["h_over_dx"], s["t_end"], s["gauge_interval"]) == (0.014, 1.2, 9.5, 0.01)
    assert s["profile_T_extra"] == []
    assert (s["wall_shear"], s["wall_roughness"]) == ("log_law", 0.0)   # smooth-bed wall function
    assert scene.channel_end(s) == pytest.approx(4.25)
    assert scene.gravity_scale(s) == 0.25


def test_counts_at_the_paper_resolution(scene):
    s = scene.resolve()
    ps = scene.create_particles(s)
    dx = s["dx"]
    assert ps.count(FLUID) == 5976 == 332 * 18            # the paper's count
    f = ps.x[ps.kind == FLUID]
    assert f[:, 0].min() == pytest.approx(-4.65 + dx / 2)
    assert f[:, 0].max() < 0.0                             # behind the gate
    assert f[:, 1].min() == pytest.approx(dx / 2)
    assert f[:, 1].max() == pytest.approx(17.5 * dx)
    # the wall row: left wall, bed before the hump (6.15 m), hump (1.011 m), bed after it
    w = ps.x[ps.kind == WALL]
    assert ((w[:, 0] < -4.65) & (w[:, 1] > 0)).sum() == 22
    assert ((w[:, 0] < 1.5) & (w[:, 1] < 0)).sum() == 440            # paper: 439
    assert ((w[:, 0] >= 1.5) & (w[:, 0] <= 2.5)).sum() == 73         # paper: 72
    assert (w[:, 0] > 2.5).sum() == 125
    assert ps.count(DUMMY) == 2 * ps.count(WALL) + 6  # two rows, a little longer outside corners
    # open end: no end wall and no gate, the outlet at the channel end
    b = ps.x[ps.kind != FLUID]
    assert ps.outlet_x == pytest.approx(4.25)
    assert b[:, 0].max() <= 4.25 + 1e-9
    above_bed = b[:, 1] > scene.bed_elevation(s, b[:, 0]) + 1e-9
    assert np.all(b[above_bed, 0] < -4.65)                # only the left wall stands up
    xmin, xmax, ymin, ymax = ps.domain
    assert xmax >= 4.25 + 3 * dx and ymax >= 2 * s["wall_height"]
    assert xmin <= b[:, 0].min() - 2 * dx and ymin <= b[:, 1].min() - 2 * dx


@pytest.mark.parametrize("dx", [0.014, 0.03])
def test_boundary_has_no_gaps_or_doubles(scene, dx):
    s = scene.resolve({"dx": dx})
    ps = scene.create_particles(s)
    h = s["h_over_dx"] * dx
    b = ps.x[ps.kind != FLUID]
    d2 = ((b[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    nn = np.sqrt(d2.min(axis=1))
    assert nn.min() > 0.9 * dx                 # no doubles at corners, toes, crest
    assert nn.max() < 1.1 * dx                 # no holes in any row
    # points on the boundary line every dx/4, away from its two free ends
    line = scene.boundary(s)
    pts = np.vstack([a + np.linspace(0, 1, int(np.ceil(np.linalg.norm(c - a) / (dx / 4))),
                                     endpoint=False)[:, None] * (c - a)
                     for a, c in zip(line[:-1], line[1:])])
    pts = pts[(pts[:, 1] < s["wall_height"] - 2 * h) & (pts[:, 0] < scene.channel_end(s) - 2 * h)]
    r = np.hypot(pts[:, None, 0] - b[None, :, 0], pts[:, None, 1] - b[None, :, 1])
    shepard = (w_numpy(r, h) * dx * dx).sum(axis=1)
    assert shepard.min() >= 0.45               # a full half support everywhere
    assert r.min(axis=1).max() <= 0.75 * dx    # a wall particle beside every point
    flat = (np.abs(pts[:, 0] + 4.65) > 2 * h) & ((pts[:, 0] < 1.5 - 2 * h) |
                                                 (pts[:, 0] > 2.5 + 2 * h))
    assert np.all(np.abs(shepard[flat] - 0.5) < 0.01)
    # at the corners the sum is the solid's share of the kernel's disc
    slope = math.degrees(math.atan2(s["hump_height"], s["hump_base"] / 2))
    for x0, y0, frac in ((-4.65, 0.0, 0.75), (1.5, 0.0, (180 + slope) / 360),
                         (2.0, 0.075, (180 - 2 * slope) / 360), (2.5, 0.0, (180 + slope) / 360)):
        k = np.argmin(np.hypot(pts[:, 0] - x0, pts[:, 1] - y0))
        assert abs(shepard[k] - frac) < 0.01, (x0, shepard[k], frac)


@pytest.mark.parametrize("over, name", [
    ({"hump_start": 3.5}, "hump_start"),                    # hump past the channel end
    ({"hump_start": -0.5}, "hump_start"),                   # hump in the reservoir
    ({"hump_base": 5.0}, "hump_start"),
    ({"hump_height": 0.3}, "hump_height"),                  # as tall as the wall
    ({"hump_height": 0.5}, "hump_height"),
    ({"reservoir_length": 8.9}, "reservoir_length"),        # no channel left
    ({"reservoir_length": 10.0}, "reservoir_length"),
    ({"h0": 0.3}, "h0"),                                    # water over the wall
    ({"dx": -0.01}, "dx"),
    ({"dx": 0.0}, "dx"),
    ({"dx": 0.1}, "dx"),                                    # too coarse
    ({"profile_T_extra": [-1.0]}, "profile_T_extra"),
    ({"hump_lenght": 1.0}, "hump_lenght"),
])
def test_bad_settings(scene, over, name):
    with pytest.raises(SettingError) as e:
        scene.resolve(over)
    msg = str(e.value)
    assert f"'{name}'" in msg
    if name not in ("hump_lenght", "profile_T_extra"):
        assert "allowed" in msg


def test_hooks(scene):
    s = scene.resolve()
    assert scene.gauges(s) == pytest.approx(
        {"P1": -0.15, "P2": 0.15, "P3": 0.75, "P4": 1.5, "P5": 1.75, "P6": 2.0})
    assert scene.bed_elevation(s, [-3.0, 1.5, 1.75, 2.0, 2.25, 2.5, 4.0]) == pytest.approx(
        [0.0, 0.0, 0.0375, 0.075, 0.0375, 0.0, 0.0])
    ts = scene.profile_times(s)
    assert ts == pytest.approx([2.420, 2.800, 3.300, 3.680, 4.740, 5.720, 6.680, 7.981],
                               abs=2e-3)
    assert scene.profile_times(scene.resolve({"t_end": 3.0})) == pytest.approx(ts[:2])
    extra = scene.profile_times(scene.resolve({"t_end": 3.0, "profile_T_extra": [5.0, 40.0]}))
    assert extra == pytest.approx([5.0 / math.sqrt(G / 0.25)] + ts[:2])
    x = scene.profile_x(s)
    assert x[0] == pytest.approx(-4.65 + s["dx"] / 2)
    assert 4.25 - s["dx"] < x[-1] <= 4.25
    assert np.allclose(np.diff(x), s["dx"])
    row = scene.profile_row(s, 4.74, 0.8725, 0.1525)
    assert list(row) == ["T", "t", "x", "x_over_h0", "h", "h_over_h0"]
    assert row["T"] == pytest.approx(29.69, abs=0.01)
    assert row["x_over_h0"] == pytest.approx(3.49) and row["h_over_h0"] == pytest.approx(0.61)


# ---------------------------------------------------------------- tables on a synthetic run
def _write_fake_run(scene, s, d):
    """A run folder whose profiles are 1.1 x and gauges 0.9 x the experiment (10 % off),
    with one snapshot at t = 4.74 s: the initial particles with hydrostatic pressure."""
    from app.output import CsvStream, snapshot_arrays, write_npz, write_yaml
    from scenes.ozmen2014 import TABLE1, TABLE2
    h0 = s["h0"]
    write_yaml(os.path.join(d, "config.yaml"), {"scene": scene.name, "settings": s})
    log = CsvStream(os.path.join(d, "log.csv"), ["step", "t", "removed"])
    for k, t in enumerate(np.arange(0.0, 9.5001, 0.5)):
        log.write({"step": k, "t": float(t), "removed": 0})
    log.close()
    pr = CsvStream(os.path.join(d, "profiles.csv"), ["T", "t", "x", "x_over_h0", "h", "h_over_h0"])
    for T, xr, hexp, _, _ in TABLE1:
        t = scene.t_of_T(s, T) + 0.001          # written at the first step after the time
        for x in scene.profile_x(s):
            pr.write(scene.profile_row(s, t, float(x), 1.1 * hexp * h0))
    pr.close()
    tt = np.arange(0.0, 9.5001, 0.01)
    g = CsvStream(os.path.join(d, "gauges.csv"), ["t"] + [r[0] for r in TABLE2])
    for t in tt:
        g.write({"t": float(t), **{r[0]: 0.9 * r[2] * h0 for r in TABLE2}})
    g.close()
    ps = scene.create_particles(s)
    st = {"x": ps.x, "v": ps.v, "kind": ps.kind, "alive": np.ones(ps.n, np.int32),
          "p": np.where(ps.kind == FLUID, 1000 * G * (h0 - ps.x[:, 1]), 0.0),
          "rho": np.full(ps.n, 1000.0), "free_surface": np.zeros(ps.n, np.int32)}
    os.makedirs(os.path.join(d, "snapshots"))
    for k, t in enumerate((4.5, 4.75, 5.0)):
        write_npz(os.path.join(d, "snapshots", f"{k:06d}.npz"), **snapshot_arrays(st, t))


def test_tables_and_report_on_a_synthetic_run(scene, tmp_path):
    from app.runner import RunData
    s = scene.resolve({"dx": 0.03})
    d = str(tmp_path)
    _write_fake_run(scene, s, d)
    run = RunData(d)
    m = scene.metrics(s, run)
    json.dumps(m)                                        # JSON-serialisable
    assert m["table1_n_reached"] == 8 and m["table2_n_reached"] == 6
    assert [r["T"] for r in m["table1"]] == [15.16, 17.54, 20.67, 23.05, 29.69, 35.83,
                                             41.84, 49.99]
    assert [r["gauge"] for r in m["table2"]] == ["P1", "P2", "P3", "P4", "P5", "P6"]
    for key in ("table1", "table2"):
        assert all(r["err_run"] == pytest.approx(10.0) for r in m[key])
        assert m[f"{key}_mean_err_run"] == pytest.approx(10.0)
    # the paper's errors by eq. 22 from its tabulated values
    assert [round(r["err_paper"], 2) for r in m["table1"]] == \
        [3.39, 16.56, 10.06, 6.08, 11.31, 11.54, 10.77, 5.92]
    assert [round(r["err_paper"], 2) for r in m["table2"]] == \
        [15.30, 11.39, 11.78, 10.99, 9.57, 11.66]
    assert m["table1_mean_err_paper"] == pytest.approx(9.4543, abs=1e-3)
    assert m["table2_mean_err_paper"] == pytest.approx(11.7814, abs=1e-3)
    assert m["table1_mean_err_paper_printed"] == 9.24
    assert m["table2_mean_err_paper_printed"] == 12.42

    from app.report_context import ReportContext
    files = scene.report(s, run, ReportContext(d))
    assert files == ["report.md", "profiles.png", "gauges.png", "pressure_T29.69.png"]
    for f in files:
        assert os.path.getsize(os.path.join(d, f)) > 1000
    md = open(os.path.join(d, "report.md")).read()
    assert "## Table 1" in md and "## Table 2" in md and "not reached" not in md
    assert "| T = 29.69, x/h0 = 3.49 | 0.610 | 0.541 | 0.671 | 11.31 | 10.00 | 11.31 | never |" in md
    # a flat 10 % high profile never takes the measured value: no shift
    assert all(r["shift_x_over_h0"] is None for r in m["table1"])
    assert all(r["shift_T"] is None for r in m["table2"])
    assert "| P4 (x/h0 = 6), T = 23.11 | 0.819 | 0.729 | 0.737 | 10.99 | 10.00 |" in md
    assert "| **mean** (8 of 8 points reached) | | | | 9.45 | 10.00 |" in md
    assert "| **mean** (6 of 6 points reached) | | | | 11.78 | 10.00 |" in md
    assert "t = 4.750 s" in md                            # the snapshot nearest 4.74 s


def test_nearest_crossing_measures_a_late_front():
    """The shift to the nearest place where a curve takes a value (linear between samples)."""
    from scenes.ozmen2014 import nearest_crossing
    x = np.linspace(0.0, 10.0, 101)
    front = np.where(x < 3.7, 0.45, 0.75)            # a bore 0.21 behind x = 3.49, 0.1 wide
    assert nearest_crossing(x, front, 3.49, 0.61) == pytest.approx(3.6 + 0.1 * 16 / 30 - 3.49)
    assert nearest_crossing(x, front, 3.49, 0.9) is None          # never that high
    assert nearest_crossing(x, 0.1 * x, 5.0, 0.5) == pytest.approx(0.0, abs=1e-12)
    wave = np.sin(x)                                 # many crossings: the nearest one counts
    assert nearest_crossing(x, wave, 6.0, 0.0) == pytest.approx(2 * np.pi - 6.0, abs=2e-3)
    assert nearest_crossing(x, wave, 4.0, 0.0) == pytest.approx(np.pi - 4.0, abs=2e-3)
    assert nearest_crossing([], [], 0.0, 1.0) is None


# ---------------------------------------------------------------- a coarse run
T_END = 3.0


@pytest.fixture(scope="module")
def coarse_run(scene, tmp_path_factory):
    from app.runner import run_scene
    s = scene.resolve({"dx": 0.03, "t_end": T_END, "output_interval": 0.1})
    out = str(tmp_path_factory.mktemp("ozmen2014"))
    return s, out, run_scene(scene, s, out, force=True, quiet=True)


def _snapshots(out):
    from app.runner import load_snapshot
    d = os.path.join(out, "snapshots")
    return [load_snapshot(os.path.join(d, f)) for f in sorted(os.listdir(d))]


@pytest.mark.slow
def test_coarse_run_is_stable_and_contained(scene, coarse_run):
    s, out, summary = coarse_run
    assert summary["status"] == "finished"
    assert summary["t_end_reached"] >= T_END - 1e-9
    assert not os.path.exists(os.path.join(out, "INCOMPLETE"))
    assert summary["particles"]["fluid"] == 1240            # 155 x 8 at dx = 0.03
    assert summary["cg_non_converged_steps"] == 0
    log = np.genfromtxt(os.path.join(out, "log.csv"), delimiter=",", names=True)
    # the fastest water stays near the dam-break front speed 2 sqrt(g h0) = 3.1 m/s
    assert log["max_speed"].max() < 1.5 * 2 * math.sqrt(G * s["h0"])
    dx = s["dx"]
    snaps = _snapshots(out)
    assert len(snaps) >= 30
    for st in snaps:
        f = (st["kind"] == FLUID) & (st["alive"] == 1)
        x, y = st["x"][f, 0], st["x"][f, 1]
        assert np.all(np.isfinite(st["x"][f]))
        assert x.min() > -s["reservoir_length"], st["t"]      # right of the left wall
        # above the bed and the hump: at most half a spacing into the boundary's volume
        assert np.all(y > scene.bed_elevation(s, x) - 0.5 * dx), st["t"]
        assert y.max() < s["wall_height"]


@pytest.mark.slow
def test_coarse_run_front_passes_the_crest(coarse_run):
    s, out, summary = coarse_run
    from app.output import read_csv
    pr = read_csv(os.path.join(out, "probes.csv"))
    t, front = pr["t"], pr["front"]
    assert front[0] == pytest.approx(0.0, abs=0.02)           # the gate
    crest = s["hump_start"] + s["hump_base"] / 2
    passed = t[np.argmax(front > crest)]
    assert front.max() > crest + 0.5 and 0.8 < passed < 2.0, passed
    assert summary["metrics"]["front_final"] > 3.5


@pytest.mark.slow
def test_coarse_run_outflow_leaves_for_good(scene, coarse_run):
    s, out, summary = coarse_run
    end = scene.channel_end(s)
    log = np.genfromtxt(os.path.join(out, "log.csv"), delimiter=",", names=True)
    assert np.all(np.diff(log["removed"]) >= 0)                # never comes back
    assert log["removed"][-1] > 0 and summary["removed_particles"] == log["removed"][-1]
    assert np.all(log["n_fluid"] + log["removed"] == 1240)      # mass: in = alive + out
    assert log["removed_mass"][-1] == pytest.approx(log["removed"][-1] * 1000 * s["dx"] ** 2)
    snaps = _snapshots(out)
    gone = np.zeros(len(snaps[0]["kind"]), bool)
    for st in snaps:
        f = st["kind"] == FLUID
        alive = (st["alive"] == 1) & f
        assert not np.any(alive & gone), st["t"]                 # none revived
        # removal closes every step: no alive particle is ever past the outlet
        assert np.all(st["x"][alive, 0] <= end), st["t"]
        gone |= f & (st["alive"] == 0)
    assert gone.sum() == log["removed"][np.searchsorted(log["t"], snaps[-1]["t"] - 1e-9)]


@pytest.mark.slow
def test_coarse_run_report(coarse_run):
    s, out, summary = coarse_run
    m = summary["metrics"]
    # T = 15.16 and 17.54 (t = 2.42, 2.80 s) of Table 1 and P5 at T = 18.31 (t = 2.92 s)
    assert m["table1_n_reached"] == 2 and m["table2_n_reached"] == 1
    assert [r["T"] for r in m["table1"]] == [15.16, 17.54]
    assert m["table2"][0]["gauge"] == "P5"
    for r in m["table1"] + m["table2"]:
        assert 0.0 < r["h_run"] < 1.0 and r["err_run"] < 100.0
    # where the water is several particles deep the coarse run is already close (runs differ
    # by a few % from one to the next: parallel sums are not reproducible); the thin sheet at
    # x/h0 = 12.31 is one or two particles deep at dx = 0.03 (errors of 5-55 % seen)
    assert m["table1"][0]["err_run"] < 30.0 and m["table2"][0]["err_run"] < 30.0
    assert m["table1_mean_err_run"] == pytest.approx(np.mean([r["err_run"] for r in m["table1"]]))
    md = open(os.path.join(out, "report.md")).read()
    assert "## Table 1" in md and "## Table 2" in md
    assert md.count("not reached") >= 6 + 5 * 2      # rows of times after t = 3 s
    assert "**mean** (2 of 8 points reached)" in md and "**mean** (1 of 6 points reached)" in md
    assert "t = 4.74 s (T = 29.69) not reached" in md
    for f in ("profiles.png", "gauges.png", "profiles.csv", "gauges.csv"):
        assert os.path.getsize(os.path.join(out, f)) > 1000, f
    assert not os.path.exists(os.path.join(out, "pressure_T29.69.png"))
    prof = np.genfromtxt(os.path.join(out, "profiles.csv"), delimiter=",", names=True)
    assert len(np.unique(prof["t"])) == 2
    assert set(prof.dtype.names) == {"T", "t", "x", "x_over_h0", "h", "h_over_h0"}
    assert np.all(prof["h"] >= np.interp(prof["x"], [1.5, 2.0, 2.5], [0, 0.075, 0]) - 1e-12)
