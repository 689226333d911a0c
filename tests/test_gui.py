"""`isph gui` for real: a ti.GUI window on a virtual X display (Xvfb), stepped frame by
frame, keys through the GUI's own path and through the X server (xdotool), screenshots
checked for the particles' position; and the no-display exit."""
import io
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from app.gui import KEYS, NO_DISPLAY_EXIT, GuiApp
from app.render import BAR_BAND_PX, KIND_COLORS, Renderer
from kernels.particles import FLUID
from scenes import get_scene

COARSE = {"dx": 0.04}
WINDOW_TITLE = "isph gui: hydrostatic"


@pytest.fixture(scope="module")
def xdisplay():
    """A virtual X display (Xvfb) for this module; the tests skip only if Xvfb is absent."""
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed (.ci/run installs it)")
    rfd, wfd = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(wfd), "-screen", "0", "1280x1024x24",
                             "-nolisten", "tcp"], pass_fds=(wfd,),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(wfd)
    number = b""
    deadline = time.time() + 20
    while not number.endswith(b"\n") and time.time() < deadline:
        chunk = os.read(rfd, 16)          # Xvfb writes its display number, then a newline
        if not chunk:
            break
        number += chunk
    os.close(rfd)
    if not number.strip():
        proc.kill()
        pytest.fail("Xvfb did not start")
    yield f":{int(number)}"
    proc.terminate()
    proc.wait(timeout=10)


def fluid_pixel_box(png_path, color=KIND_COLORS[FLUID][0], tol=40):
    """(col_min, col_max, row_min, row_max) of the plot area's pixels within tol of
    `color` (the fluid's colour in the 'kind' view), and their count."""
    from matplotlib.image import imread
    img = imread(png_path)[:, :, :3] * 255.0
    img = img[:, :img.shape[1] - BAR_BAND_PX]            # leave out the legend
    want = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float)
    hit = np.all(np.abs(img - want) <= tol, axis=2)
    rows, cols = np.nonzero(hit)
    if not len(rows):
        return None, 0
    return (cols.min(), cols.max(), rows.min(), rows.max()), int(hit.sum())


def expected_fluid_box(renderer, x):
    """The pixel box of fluid particles at positions x, as the renderer maps them."""
    px = renderer.to_image_pixels(x)
    return px[:, 0].min(), px[:, 0].max(), px[:, 1].min(), px[:, 1].max()


def assert_box_matches(box, expected, slack):
    for got, want in zip(box, expected):
        assert abs(got - want) <= slack, (box, expected)


def xdotool(*args, display, timeout=30):
    return subprocess.run(["xdotool", *args], env=dict(os.environ, DISPLAY=display),
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_gui_app_keys_frames_and_screenshot(xdisplay, tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", xdisplay)
    sc = get_scene("hydrostatic")
    s = sc.resolve(COARSE)
    app = GuiApp(sc, s, steps_per_frame=2, screenshot_dir=str(tmp_path), field="kind",
                 out=io.StringIO(), step_budget_s=None)
    try:
        assert app.frame() and app.solver.step_count == 2
        assert app.handle_key(" ") == "pause" and app.paused
        app.frame()
        assert app.solver.step_count == 2                 # paused: no step
        assert app.handle_key("n") == "step"
        app.frame()
        assert app.solver.step_count == 3                 # one step while paused
        app.handle_key("Right")
        app.frame()
        assert app.solver.step_count == 4
        app.handle_key("=")
        assert app.steps_per_frame == 4
        app.handle_key("-")
        app.handle_key("minus")
        assert app.steps_per_frame == 1
        app.handle_key("space")                           # resume
        app.frame()
        assert app.solver.step_count == 5
        assert app.solver.t > 0
        fields = [app.field]
        for _ in range(4):
            app.handle_key("c")
            fields.append(app.field)
        assert fields == ["kind", "free_surface", "pressure", "speed", "kind"]

        app.handle_key("r")                               # restart, and stay at t = 0
        app.handle_key(" ")
        app.frame()
        assert app.solver.step_count == 0 and app.solver.t == 0.0
        np.testing.assert_array_equal(app.solver.state()["x"], app.ps.x)

        app.handle_key("s")
        app.frame()
        assert len(app.screenshots) == 1 and os.path.getsize(app.screenshots[0]) > 1000
        assert f"saved {app.screenshots[0]}" in app.out.getvalue()
        box, count = fluid_pixel_box(app.screenshots[0])
        fluid = app.ps.x[app.ps.kind == FLUID]
        assert count > 0.5 * len(fluid)                   # not blank: the particles are drawn
        r = app.renderer.particle_radius_px()
        assert_box_matches(box, expected_fluid_box(app.renderer, fluid), slack=r + 2)

        # the window's own event path: a key pressed on the X display reaches the app
        if shutil.which("xdotool"):
            win = xdotool("search", "--sync", "--name", WINDOW_TITLE, display=xdisplay)
            assert win.returncode == 0, win.stderr
            xdotool("key", "--window", win.stdout.split()[0], "c", display=xdisplay)
            seen, deadline = [], time.time() + 10
            while "color" not in seen and time.time() < deadline:
                app.frame()
                seen += app.poll_events()
            assert "color" in seen and app.field == "free_surface"
        assert app.handle_key("q") == "quit"
        assert not app.frame()
    finally:
        app.close()


@pytest.mark.slow
def test_isph_gui_end_to_end_with_xdotool(xdisplay, tmp_path):
    """`isph gui hydrostatic` on Xvfb: s saves a PNG of the window, q quits with code 0."""
    if shutil.which("xdotool") is None:
        pytest.skip("xdotool is not installed (.ci/run installs it)")
    env = dict(os.environ, DISPLAY=xdisplay)
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "gui", "hydrostatic",
                             "--set", "dx=0.04", "--color-field", "kind",
                             "--screenshot-dir", str(tmp_path)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        wid, deadline = None, time.time() + 120
        while wid is None and time.time() < deadline:
            assert proc.poll() is None, proc.communicate()[0]     # it died before its window
            win = xdotool("search", "--name", WINDOW_TITLE, display=xdisplay)
            wid = win.stdout.split()[0] if win.returncode == 0 and win.stdout.strip() else None
            time.sleep(0.2)
        assert wid, "the window did not appear"
        xdotool("key", "--window", wid, "s", display=xdisplay)
        deadline = time.time() + 60
        shots = []
        while not shots and time.time() < deadline and proc.poll() is None:
            time.sleep(0.2)
            shots = [f for f in os.listdir(tmp_path) if f.endswith(".png")]
        assert shots, "no screenshot after pressing s"
        time.sleep(0.3)                                   # let the PNG be written out
        xdotool("key", "--window", wid, "q", display=xdisplay)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert "saved" in out
    sc = get_scene("hydrostatic")
    s = sc.resolve(COARSE)
    ps = sc.create_particles(s)
    renderer = Renderer.for_scene(sc, s, ps, hud_lines=4)      # the layout `isph gui` uses
    box, count = fluid_pixel_box(os.path.join(tmp_path, shots[0]))
    fluid = ps.x[ps.kind == FLUID]
    assert count > 0.5 * len(fluid)
    # a few steps of water at rest: the block is where it started, to a pixel or two
    assert_box_matches(box, expected_fluid_box(renderer, fluid),
                       slack=renderer.particle_radius_px() + 3)


def test_gui_without_display_exits_with_a_message(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    r = subprocess.run([sys.executable, "-m", "app.cli", "gui", "hydrostatic"], cwd=tmp_path,
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == NO_DISPLAY_EXIT
    assert "DISPLAY" in r.stderr and "isph run SCENE --record" in r.stderr


def test_gui_with_an_unreachable_display_exits_with_a_message(tmp_path):
    free = next(n for n in range(240, 300) if not os.path.exists(f"/tmp/.X11-unix/X{n}"))
    env = dict(os.environ, DISPLAY=f":{free}")
    r = subprocess.run([sys.executable, "-m", "app.cli", "gui", "hydrostatic", "--set",
                        "dx=0.04"], cwd=tmp_path, env=env, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == NO_DISPLAY_EXIT, r.stderr
    assert "could not be created" in r.stderr and "--record" in r.stderr


def test_gui_help_lists_the_keys(capsys):
    from app.cli import build_parser
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["gui", "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    for key, what in KEYS:
        assert key in text and what in text


class TankWithRecord:
    """The tank at rest with one gauge, a measured level drawn at (0.3, 0.4) until
    t = 1 s, and a record for the gauge (built on the hydrostatic scene)."""

    @staticmethod
    def make():
        from scenes.hydrostatic import Hydrostatic

        class Tank(Hydrostatic):
            def gauges(self, s):
                return {"mid": 0.3}

            def experiment_overlay(self, s):
                return {"points": [(0.0, 1.0, 0.3, 0.4, "level"), (5.0, 6.0, 0.1, 0.2, "later")],
                        "records": {"mid": (np.array([0.0, 0.01, 0.02]),
                                            np.array([0.4, 0.401, 0.4]))}}
        return Tank()


def colour_pixels(png_path, color, tol=30):
    from matplotlib.image import imread
    img = imread(png_path)[:, :, :3] * 255.0
    want = np.array([(color >> 16) & 255, (color >> 8) & 255, color & 255], dtype=float)
    rows, cols = np.nonzero(np.all(np.abs(img - want) <= tol, axis=2))
    return cols, rows


@pytest.mark.slow
def test_gui_experiment_overlay_markers_panel_and_keys(xdisplay, tmp_path, monkeypatch):
    # the measured point is drawn where the renderer maps it, only while it is due; the
    # panel's live line lies inside the panel; h hides the panel, g cycles gauge -> probe
    from app.render import MARKER_COLOR, PANEL_LIVE
    monkeypatch.setenv("DISPLAY", xdisplay)
    sc = TankWithRecord.make()
    s = sc.resolve({**COARSE, "t_end": 0.05})
    app = GuiApp(sc, s, steps_per_frame=2, screenshot_dir=str(tmp_path), field="kind",
                 out=io.StringIO(), step_budget_s=None)
    try:
        for _ in range(4):
            app.frame()
        assert [k for k, _, _ in app.overlay.items] == ["gauge", "probe"]
        assert len(app.overlay.history["mid"][0]) == 4
        app.handle_key("s")
        app.frame()
        shot = app.screenshots[-1]
        cols, rows = colour_pixels(shot, MARKER_COLOR)
        mx, my = app.renderer.to_image_pixels([[0.3, 0.4]])[0]
        near = (np.abs(cols - mx) <= app.renderer.MARKER_PX + 2) & \
            (np.abs(rows - my) <= app.renderer.MARKER_PX + 2)
        assert near.sum() >= 20                        # the marker, a filled disc
        c0, c1, r0, r1 = app.renderer.panel_box_image()
        in_panel = (cols >= c0 - 2) & (cols <= c1 + 2) & (rows >= r0 - 2) & (rows <= r1 + 2)
        assert np.all(near | in_panel)                 # no marker of t = 5 s drawn; record in panel
        gc, gr = colour_pixels(shot, PANEL_LIVE)
        assert len(gc) >= 10
        assert np.all((gc >= c0 - 2) & (gc <= c1 + 2) & (gr >= r0 - 2) & (gr <= r1 + 2))
        assert app.handle_key("h") == "panel" and not app.overlay.visible
        app.handle_key("s")
        app.frame()
        gc2, _ = colour_pixels(app.screenshots[-1], PANEL_LIVE)
        assert len(gc2) == 0                           # hidden
        app.handle_key("h")
        assert app.handle_key("g") == "next_gauge" and app.overlay.current[1] == "bed_middle"
        assert app.overlay.frame(app.solver.t)["panel"]["title"].startswith("bed_middle (pressure")
        app.handle_key("g")
        assert app.overlay.current[1] == "mid"
        app.handle_key("r")                            # a restart starts the histories over
        app.frame()
        assert len(app.overlay.history["mid"][0]) == 1
    finally:
        app.close()


@pytest.mark.slow
def test_recorded_frames_with_overlay(tmp_path):
    # --record --overlay: the frames carry the measured point (headless ti.GUI, no display)
    from app.recording import FrameRecorder
    from app.render import MARKER_COLOR
    from app.runner import run_scene
    sc = TankWithRecord.make()
    s = sc.resolve({**COARSE, "t_end": 0.02})
    out = str(tmp_path / "rec")
    rec = FrameRecorder(fps=100, make_video=False, field="kind", overlay=True)
    run_scene(sc, s, out, force=True, quiet=True, threads=1, attach=[rec], make_report=False)
    frames = sorted(f for f in os.listdir(os.path.join(out, "frames")) if f.endswith(".png"))
    assert frames
    cols, rows = colour_pixels(os.path.join(out, "frames", frames[-1]), MARKER_COLOR)
    mx, my = rec.renderer.to_image_pixels([[0.3, 0.4]])[0]
    assert np.sum((np.abs(cols - mx) <= 7) & (np.abs(rows - my) <= 7)) >= 20
    plain = FrameRecorder(fps=100, make_video=False, field="kind")
    out2 = str(tmp_path / "plain")
    run_scene(sc, s, out2, force=True, quiet=True, threads=1, attach=[plain], make_report=False)
    f2 = sorted(f for f in os.listdir(os.path.join(out2, "frames")) if f.endswith(".png"))
    assert len(colour_pixels(os.path.join(out2, "frames", f2[-1]), MARKER_COLOR)[0]) == 0
