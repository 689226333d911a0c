"""Headless recording: the VTK writer read back, `isph run --record --vtk` frames, video and
ParaView series, and recorder errors that must never fail a run."""
import csv
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from app.recording import FrameRecorder, RecordingLog, VtkRecorder, assemble_video
from app.render import BAR_BAND_PX, KIND_COLORS, Renderer
from app.vtk import VtkSeries, particle_point_data, read_pvd, read_vtp, vtp_text, write_vtp
from kernels.particles import FLUID
from scenes import get_scene

COARSE = {"dx": 0.04, "t_end": 0.2}
FPS = 20.0


# ------------------------------------------------------------------ the VTK writer
@pytest.mark.parametrize("encoding", ["binary", "ascii"])
def test_vtp_round_trip(tmp_path, encoding):
    rng = np.random.default_rng(3)
    n = 57
    pts = rng.normal(size=(n, 2))
    data = {"pressure": rng.normal(scale=1e4, size=n), "velocity": rng.normal(size=(n, 3)),
            "kind": rng.integers(0, 3, size=n), "free_surface": rng.integers(0, 2, size=n)}
    path = str(tmp_path / "a.vtp")
    write_vtp(path, pts, data, encoding=encoding)
    root = ET.parse(path).getroot()                   # well-formed XML of a PolyData file
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    assert piece.get("NumberOfPoints") == str(n) and piece.get("NumberOfVerts") == str(n)
    assert {el.get("format") for el in root.iter("DataArray")} == {encoding}
    back = read_vtp(path)
    np.testing.assert_allclose(back["points"][:, :2], pts, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(back["points"][:, 2], 0.0)
    np.testing.assert_allclose(back["pressure"], data["pressure"], rtol=1e-15, atol=0)
    np.testing.assert_allclose(back["velocity"], data["velocity"], rtol=1e-15, atol=0)
    np.testing.assert_array_equal(back["kind"], data["kind"])
    np.testing.assert_array_equal(back["free_surface"], data["free_surface"])
    np.testing.assert_array_equal(back["verts"], np.arange(n))
    assert back["pressure"].dtype == np.float64 and back["kind"].dtype == np.int32


def test_vtp_rejects_a_wrong_length():
    with pytest.raises(ValueError, match="pressure"):
        vtp_text(np.zeros((4, 2)), {"pressure": np.zeros(3)})


def test_particle_point_data_leaves_out_removed_particles():
    st = {"x": np.arange(8.0).reshape(4, 2), "v": np.ones((4, 2)), "p": np.arange(4.0),
          "rho": np.full(4, 1000.0), "kind": np.array([0, 0, 1, 2]),
          "free_surface": np.array([1, 0, 0, 0]), "alive": np.array([1, 0, 1, 1])}
    pts, data = particle_point_data(st)
    np.testing.assert_array_equal(pts, st["x"][[0, 2, 3]])
    np.testing.assert_array_equal(data["pressure"], [0.0, 2.0, 3.0])
    assert data["velocity"].shape == (3, 3) and np.all(data["velocity"][:, 2] == 0)
    np.testing.assert_array_equal(data["kind"], [0, 1, 2])


def test_pvd_lists_every_file_with_its_time(tmp_path):
    st = {"x": np.zeros((3, 2)), "v": np.zeros((3, 2)), "p": np.zeros(3), "rho": np.ones(3),
          "kind": np.zeros(3, int), "free_surface": np.zeros(3, int), "alive": np.ones(3, int)}
    series = VtkSeries(str(tmp_path))
    times = [0.0, 0.125, 0.25]
    names = [series.write(dict(st, p=np.full(3, t)), t) for t in times]
    again = VtkSeries(str(tmp_path))                  # a resumed run appends to the series
    names.append(again.write(st, 0.375))
    entries = read_pvd(series.pvd_path)
    assert entries == list(zip(times + [0.375], names))
    assert len(set(names)) == 4
    for t, f in entries[:3]:
        np.testing.assert_array_equal(read_vtp(os.path.join(tmp_path, f))["pressure"], t)
    # resumed from a checkpoint at t = 0.2: the files after it go, the series goes on from it
    resumed = VtkSeries(str(tmp_path))
    resumed.cut_after(0.2)
    assert read_pvd(series.pvd_path) == list(zip(times[:2], names[:2]))
    assert not os.path.exists(os.path.join(tmp_path, names[2]))
    f = resumed.write(st, 0.25)
    assert read_pvd(series.pvd_path)[-1] == (0.25, f) and len(read_pvd(series.pvd_path)) == 3


def test_renderer_draws_a_state_with_nan_and_escaped_particles(tmp_path):
    import taichi as ti
    from matplotlib.image import imread
    sc = get_scene("hydrostatic")
    s = sc.resolve(COARSE)
    ps = sc.create_particles(s)
    renderer = Renderer.for_scene(sc, s, ps, hud_lines=2)
    x = ps.x.copy()
    x[0] = np.nan
    x[1] = (1e30, -1e30)
    n = ps.n
    st = {"x": x, "v": np.full((n, 2), np.nan), "p": np.full(n, np.nan), "kind": ps.kind,
          "alive": np.ones(n, int), "free_surface": np.zeros(n, int), "rho": np.ones(n)}
    gui = ti.GUI("nan", res=renderer.res, show_gui=False)
    try:
        for field in ("pressure", "speed", "kind"):
            renderer.draw(gui, st, field, hud=["t = nan"])
        gui.show(str(tmp_path / "f.png"))
    finally:
        gui.close()
    img = imread(str(tmp_path / "f.png"))
    assert img.shape[:2] == (renderer.res[1], renderer.res[0]) and img.std() > 0.01


# ------------------------------------------------------------------ a recorded run
def _csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    """`isph run hydrostatic --record --vtk` at a coarse dx for 0.2 s, in a subprocess."""
    out = tmp_path_factory.mktemp("rec") / "run"
    r = subprocess.run([sys.executable, "-m", "app.cli", "run", "hydrostatic",
                        "--set", f"dx={COARSE['dx']}", "--set", f"t_end={COARSE['t_end']}",
                        "--out", str(out), "--quiet", "--record", "--fps", str(FPS),
                        "--color-field", "kind", "--vtk", "--vtk-interval", "0.1"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return str(out), r


def test_record_writes_one_frame_per_frame_time(recorded_run):
    out, r = recorded_run
    rows = _csv_rows(os.path.join(out, "frames", "frames.csv"))
    pngs = sorted(f for f in os.listdir(os.path.join(out, "frames")) if f.endswith(".png"))
    assert pngs == [f"{i:06d}.png" for i in range(len(rows))]
    t = np.array([float(row["t"]) for row in rows])
    steps = [int(row["step"]) for row in rows]
    log = _csv_rows(os.path.join(out, "log.csv"))
    t_steps = {int(row["step"]): float(row["t"]) for row in log}
    t_steps[0] = 0.0
    # each frame is the first step at or after k / fps, and the last is the final state
    assert t[0] == 0.0 and steps[0] == 0
    for k in range(1, len(t) - 1):
        assert t[k] >= k / FPS - 1e-12
        assert t_steps[steps[k] - 1] < k / FPS - 1e-12
    last = max(t_steps)                               # the final state
    assert steps[-1] == last and t[-1] == t_steps[last] >= COARSE["t_end"] - 1e-9
    # one frame per multiple of 1/fps reached, and the final state if it is not one
    n_times = int(np.floor(t_steps[last] * FPS + 1e-9)) + 1
    assert len(rows) in (n_times, n_times + 1)
    assert f"{len(rows)} frames" in r.stderr and "ms per frame" in r.stderr


def test_recorded_frame_shows_the_water_where_it_is(recorded_run):
    from matplotlib.image import imread
    out, _ = recorded_run
    sc = get_scene("hydrostatic")
    s = sc.resolve(COARSE)
    ps = sc.create_particles(s)
    renderer = Renderer.for_scene(sc, s, ps, hud_lines=2)     # the recorder's layout
    img = imread(os.path.join(out, "frames", "000000.png"))
    assert img.shape[:2] == (renderer.res[1], renderer.res[0])
    rgb = img[:, :img.shape[1] - BAR_BAND_PX, :3] * 255.0
    c = KIND_COLORS[FLUID][0]
    hit = np.all(np.abs(rgb - [(c >> 16) & 255, (c >> 8) & 255, c & 255]) <= 40, axis=2)
    rows, cols = np.nonzero(hit)
    fluid = renderer.to_image_pixels(ps.x[ps.kind == FLUID])
    slack = renderer.particle_radius_px() + 2
    assert hit.sum() > 0.5 * len(fluid)
    for got, want in zip((cols.min(), cols.max(), rows.min(), rows.max()),
                         (fluid[:, 0].min(), fluid[:, 0].max(), fluid[:, 1].min(), fluid[:, 1].max())):
        assert abs(got - want) <= slack


def test_record_makes_the_video_when_ffmpeg_is_there(recorded_run):
    out, r = recorded_run
    video = os.path.join(out, "video.mp4")
    if shutil.which("ffmpeg") is None:
        assert not os.path.exists(video)
        assert "ffmpeg" in r.stderr and "-framerate" in r.stderr
        return
    with open(video, "rb") as f:
        head = f.read(12)
    assert head[4:8] == b"ftyp"                       # an MP4 container
    assert os.path.getsize(video) > 1000


def test_without_ffmpeg_the_frames_stay_and_the_command_is_given(recorded_run, tmp_path):
    out, _ = recorded_run
    d = tmp_path / "copy"
    shutil.copytree(os.path.join(out, "frames"), d / "frames")
    log = RecordingLog(str(d), stream=open(os.devnull, "w"))
    assert assemble_video(str(d), 25.0, log, ffmpeg=None) is None
    assert not os.path.exists(d / "video.mp4") and len(os.listdir(d / "frames")) > 2
    text = open(d / "recording.log").read()
    assert "ffmpeg -y -loglevel error -framerate 25 -i frames/%06d.png -pix_fmt yuv420p" in text


def test_vtk_series_of_the_run(recorded_run):
    out, _ = recorded_run
    entries = read_pvd(os.path.join(out, "vtk", "particles.pvd"))
    files = sorted(f for f in os.listdir(os.path.join(out, "vtk")) if f.endswith(".vtp"))
    assert sorted(f for _, f in entries) == files
    times = [t for t, _ in entries]
    t_final = float(np.load(os.path.join(out, "final.npz"))["t"])
    assert times[0] == 0.0 and times[-1] == t_final >= COARSE["t_end"] - 1e-9
    n_times = int(np.floor(t_final / 0.1 + 1e-9)) + 1     # multiples of --vtk-interval
    assert len(entries) in (n_times, n_times + 1)         # (+ the final state)
    assert all(b - a >= 0.1 - 1e-9 for a, b in zip(times[:-2], times[1:-1]))
    sc = get_scene("hydrostatic")
    ps = sc.create_particles(sc.resolve(COARSE))
    first = read_vtp(os.path.join(out, "vtk", entries[0][1]))
    np.testing.assert_allclose(first["points"][:, :2], ps.x, atol=1e-12)
    np.testing.assert_array_equal(first["kind"], ps.kind)
    last = read_vtp(os.path.join(out, "vtk", entries[-1][1]))
    assert set(last) >= {"pressure", "velocity", "density", "kind", "free_surface"}
    assert last["velocity"].shape == (ps.n, 3) and np.all(np.isfinite(last["pressure"]))


def test_bad_record_option_is_a_setting_error(tmp_path, capsys):
    from app.cli import main
    out = tmp_path / "run"
    assert main(["run", "hydrostatic", "--out", str(out), "--record", "--size", "10x10"]) == 2
    assert "--size" in capsys.readouterr().err and not out.exists()


# ------------------------------------------------------------------ errors stay warnings
def test_recorder_errors_never_fail_the_run(tmp_path, monkeypatch, capsys):
    from app.runner import run_scene

    def broken(*a, **k):
        raise RuntimeError("renderer exploded")
    monkeypatch.setattr(Renderer, "draw", broken)
    monkeypatch.setattr(VtkSeries, "write", broken)
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "t_end": 0.02})
    out = str(tmp_path / "run")
    frames, vtk = FrameRecorder(fps=200), VtkRecorder(interval=0.01)
    summary = run_scene(sc, s, out, quiet=True, attach=[frames, vtk])
    assert summary["status"] == "finished" and summary["steps"] > 0
    assert frames.failed and vtk.failed and frames.frames == 0
    log = open(os.path.join(out, "recording.log")).read()
    assert log.count("WARNING") == 2 and "renderer exploded" in log
    err = capsys.readouterr().err
    assert "warning: frame 0 failed" in err and "recording.log" in err
    assert os.path.exists(os.path.join(out, "final.npz"))


@pytest.mark.slow
def test_a_blown_up_run_keeps_its_frames_and_video(tmp_path):
    from app.runner import run_scene
    from app.simulation import BlowUp, IterationInterval

    def blow_up(sim):
        if sim.solver.step_count == 12:
            raise BlowUp("a test blow-up")
    sc = get_scene("hydrostatic")
    s = sc.resolve({"dx": 0.04, "t_end": 0.2})
    out = str(tmp_path / "run")
    frames = FrameRecorder(fps=500)
    with pytest.raises(BlowUp):
        run_scene(sc, s, out, quiet=True, attach=[frames],
                  extra_callbacks={"blow_up": (blow_up, IterationInterval(1))})
    rows = _csv_rows(os.path.join(out, "frames", "frames.csv"))
    assert len(rows) == frames.frames >= 3 and int(rows[-1]["step"]) <= 12
    assert (frames.video is not None) == (shutil.which("ffmpeg") is not None)
