"""Headless recording of a run (`isph run SCENE --record [--vtk]`).

- FrameRecorder: PNG frames OUT/frames/NNNNNN.png at `fps` frames per simulated second,
  drawn by app.render (the renderer of `isph gui`) on a ti.GUI(show_gui=False) canvas, an
  index OUT/frames/frames.csv (frame, step, t), and OUT/video.mp4 assembled by ffmpeg at
  the end when ffmpeg is on the PATH (else the command to make it is printed).
- VtkRecorder: ParaView files OUT/vtk/particles_NNNNNN.vtp and OUT/vtk/particles.pvd.

Both attach to app.runner.run_scene through its `attach` hook.  A recorder never fails a
run: its errors are reported as warnings (stderr and OUT/recording.log) and it stops.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import traceback

import numpy as np

from app.render import COLOR_FIELDS, Renderer, hud_lines, parse_size, text_bar, time_scale_depth
from app.simulation import TimeInterval

LOG_NAME = "recording.log"
VIDEO_NAME = "video.mp4"
FRAME_PATTERN = "%06d.png"


class RecordingLog:
    """Lines to OUT/recording.log; warnings also to stderr."""

    def __init__(self, out_dir: str, stream=None):
        self.path = os.path.join(out_dir, LOG_NAME)
        self.stream = stream or sys.stderr

    def _write(self, line: str):
        try:
            with open(self.path, "a") as f:
                f.write(line.rstrip("\n") + "\n")
        except OSError:
            pass

    def info(self, msg: str, echo: bool = False):
        self._write(msg)
        if echo:
            self._echo(f"isph record: {msg}")

    def warning(self, msg: str, exc: BaseException | None = None):
        self._write(f"WARNING: {msg}")
        if exc is not None:
            self._write("".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
        self._echo(f"isph record: warning: {msg} (details in {self.path})")

    def _echo(self, line: str):
        try:
            tty = hasattr(self.stream, "isatty") and self.stream.isatty()
            # a progress line may be drawn on this terminal line: start a fresh one
            self.stream.write(("\n" if tty else "") + line + "\n")
            self.stream.flush()
        except Exception:
            pass


def ffmpeg_command(fps: float, frames_dir: str = "frames", video: str = VIDEO_NAME,
                   ffmpeg: str = "ffmpeg") -> list:
    """The ffmpeg command that turns frames_dir/NNNNNN.png into an H.264 MP4."""
    return [ffmpeg, "-y", "-loglevel", "error", "-framerate", f"{fps:g}",
            "-i", os.path.join(frames_dir, FRAME_PATTERN), "-pix_fmt", "yuv420p",
            "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", video]


def assemble_video(out_dir: str, fps: float, log: RecordingLog, ffmpeg: str | None = "auto") -> str | None:
    """OUT/frames/*.png -> OUT/video.mp4; returns its path, or None (no ffmpeg, or ffmpeg
    failed: the frames stay and the command is reported)."""
    if ffmpeg == "auto":
        ffmpeg = shutil.which("ffmpeg")
    shown = " ".join(ffmpeg_command(fps))
    shown = shown.replace("pad=ceil(iw/2)*2:ceil(ih/2)*2", "'pad=ceil(iw/2)*2:ceil(ih/2)*2'")
    if not ffmpeg:
        log.info(f"ffmpeg is not on the PATH: the frames stay in {os.path.join(out_dir, 'frames')}; "
                 f"to make the video: cd {out_dir} && {shown}", echo=True)
        return None
    partial = "video.partial.mp4"
    cmd = ffmpeg_command(fps, ffmpeg=ffmpeg, video=partial)
    n = len([f for f in os.listdir(os.path.join(out_dir, "frames")) if f.endswith(".png")])
    try:
        r = subprocess.run(cmd, cwd=out_dir, capture_output=True, text=True,
                           timeout=120 + 0.5 * n)
    except (OSError, subprocess.TimeoutExpired) as e:
        log.warning(f"ffmpeg did not make the video ({e}); to retry: cd {out_dir} && {shown}")
        return None
    if r.returncode != 0 or not os.path.exists(os.path.join(out_dir, partial)):
        log.warning(f"ffmpeg failed (exit {r.returncode}): {r.stderr.strip()[-500:]}; "
                    f"the frames stay; to retry: cd {out_dir} && {shown}")
        return None
    path = os.path.join(out_dir, VIDEO_NAME)
    os.replace(os.path.join(out_dir, partial), path)
    return path


class FrameRecorder:
    """PNG frames of a run at `fps` frames per simulated second, and the MP4 at the end
    (played at video_fps, default fps: real time)."""

    def __init__(self, fps: float = 25.0, size=None, field: str = "pressure",
                 video_fps: float | None = None, make_video: bool = True, ffmpeg="auto",
                 overlay: bool = False):
        if fps <= 0:
            raise ValueError(f"--fps must be > 0, got {fps}")
        if field not in COLOR_FIELDS:
            raise ValueError(f"colour field must be one of {', '.join(COLOR_FIELDS)}")
        self.fps, self.size, self.field = float(fps), size, field
        self.video_fps = float(video_fps or fps)
        self.make_video, self.ffmpeg = make_video, ffmpeg
        self.frames = 0
        self.failed = False
        self.video = None
        self.seconds = {"state": 0.0, "draw": 0.0, "png": 0.0}
        self.last_step = None
        self.overlay = overlay       # draw the experiment (app.overlay) over the frames
        self.exp = None

    def __call__(self, sim, scene, s, ps, out_dir):
        """The run_scene attach hook: set up, add the frame callback and the finalizer."""
        self.out_dir = out_dir
        self.log = RecordingLog(out_dir)
        self.sim = sim
        try:
            import taichi as ti
            from app.output import CsvStream
            self.frames_dir = os.path.join(out_dir, "frames")
            os.makedirs(self.frames_dir, exist_ok=True)
            self.frames = self._cut_back(sim.solver.t)
            if self.overlay:
                from app.overlay import ExperimentOverlay
                self.exp = ExperimentOverlay(scene, s)
            from app.render import PANEL_BAND_PX
            band = PANEL_BAND_PX if self.exp is not None and self.exp.items else 0
            self.renderer = Renderer.for_scene(scene, s, ps, res=self.size, hud_lines=2,
                                               panel_band=band)
            self.gui = ti.GUI(f"isph record: {scene.name}", res=self.renderer.res, show_gui=False)
            self.gui.fps_limit = None          # headless: never wait between frames
            self.index = CsvStream(os.path.join(self.frames_dir, "frames.csv"),
                                   ["frame", "step", "t"], append=self.frames > 0)
            self.scene_name, self.t_end = scene.name, s["t_end"]
            self.depth = time_scale_depth(scene, s)
            self.n_fluid = ps.count(0)
        except Exception as e:
            self._fail("could not start the frame recorder", e)
            return
        sim.add_callback("record_frames", self.capture, TimeInterval(1.0 / self.fps))
        sim.finalizers.append(self.finish)
        self.log.info(f"frames: {self.fps:g} per simulated second, {self.renderer.res[0]}x"
                      f"{self.renderer.res[1]}, colour field {self.field}")

    def _cut_back(self, t_now: float) -> int:
        """Frames already there (a resumed run): keep those at or before the restored time
        t_now, delete later ones (taken after the checkpoint), return how many are kept."""
        index = os.path.join(self.frames_dir, "frames.csv")
        if not os.path.exists(index):
            return 0
        from app.output import atomic_write_text
        with open(index) as f:
            lines = f.read().splitlines()
        keep = [ln for ln in lines[1:] if ln and float(ln.split(",")[2]) <= t_now + 1e-12]
        for fname in os.listdir(self.frames_dir):
            if fname.endswith(".png") and fname[:-4].isdigit() and int(fname[:-4]) >= len(keep):
                os.remove(os.path.join(self.frames_dir, fname))
        atomic_write_text(index, "\n".join(lines[:1] + keep) + "\n")
        return len(keep)

    def _fail(self, what: str, e: BaseException):
        self.failed = True
        self.log.warning(f"{what}: {type(e).__name__}: {e}; the run goes on without frames", e)
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.callbacks.pop("record_frames", None)

    def capture(self, sim):
        """Draw the current state into the next frame file."""
        if self.failed:
            return
        try:
            solver = sim.solver
            t0 = time.perf_counter()
            st = solver.state()
            if not np.all(np.isfinite(st["x"][st["alive"] == 1])):
                return                         # a blowing-up state: nothing to draw
            t1 = time.perf_counter()
            wall = sim.wall_time
            rate = self.n_fluid * solver.step_count / wall if wall > 0 else None
            frac = solver.t / self.t_end if self.t_end > 0 else 1.0
            hud = hud_lines(self.scene_name, solver.t, self.depth, solver.params.g,
                            solver.step_count, sim.last_info, rate, extra=text_bar(frac, 20))
            ov = None
            if self.exp is not None:
                self.exp.update(solver.t, st)
                ov = self.exp.frame(solver.t)
            self.renderer.draw(self.gui, st, self.field, hud=hud, overlay=ov)
            t2 = time.perf_counter()
            name = FRAME_PATTERN % self.frames
            tmp = os.path.join(self.frames_dir, ".partial_" + name)
            self.gui.show(tmp)
            os.replace(tmp, os.path.join(self.frames_dir, name))
            t3 = time.perf_counter()
            self.index.write({"frame": self.frames, "step": solver.step_count, "t": solver.t})
            self.index.flush()
            self.frames += 1
            self.last_step = solver.step_count
            for k, dt in (("state", t1 - t0), ("draw", t2 - t1), ("png", t3 - t2)):
                self.seconds[k] += dt
        except Exception as e:
            self._fail(f"frame {self.frames} failed", e)

    def finish(self, sim):
        """Finalizer: a last frame of the final state, the video, a summary line."""
        try:
            blew_up = str(sim.stop_reason or "").startswith("blow-up") or sim.stop_reason is None
            if not self.failed and not blew_up and self.last_step != sim.solver.step_count:
                self.capture(sim)
            self.index.close()
            self.gui.close()
            if self.frames:
                ms = 1e3 * sum(self.seconds.values()) / self.frames
                parts = ", ".join(f"{1e3 * v / self.frames:.1f} {k}" for k, v in self.seconds.items())
                self.log.info(f"{self.frames} frames in {self.frames_dir} ({ms:.1f} ms per frame: "
                              f"{parts})", echo=True)
                if self.make_video:
                    self.video = assemble_video(self.out_dir, self.video_fps, self.log, self.ffmpeg)
                    if self.video:
                        self.log.info(f"video {self.video} ({self.video_fps:g} frames/s)", echo=True)
        except Exception as e:
            self._fail("finishing the recording failed", e)


class VtkRecorder:
    """ParaView snapshots OUT/vtk/particles_NNNNNN.vtp every `interval` of simulated time
    (default: the scene's output_interval) and the final state, listed in particles.pvd."""

    def __init__(self, interval: float | None = None, encoding: str = "binary"):
        self.interval, self.encoding = interval, encoding
        self.failed = False
        self.files = 0
        self.last_step = None

    def __call__(self, sim, scene, s, ps, out_dir):
        from app.vtk import VtkSeries
        self.log = RecordingLog(out_dir)
        self.sim = sim
        try:
            self.series = VtkSeries(os.path.join(out_dir, "vtk"), self.encoding)
            self.series.cut_after(sim.solver.t)      # resumed: later files are re-made
            interval = float(self.interval or s["output_interval"])
        except Exception as e:
            self._fail("could not start the VTK writer", e)
            return
        sim.add_callback("record_vtk", self.write, TimeInterval(interval))
        sim.finalizers.append(self.finish)

    def _fail(self, what, e):
        self.failed = True
        self.log.warning(f"{what}: {type(e).__name__}: {e}; the run goes on without VTK files", e)
        self.sim.callbacks.pop("record_vtk", None)

    def write(self, sim):
        if self.failed:
            return
        try:
            self.series.write(sim.solver.state(), sim.solver.t)
            self.files += 1
            self.last_step = sim.solver.step_count
        except Exception as e:
            self._fail("writing a VTK snapshot failed", e)

    def finish(self, sim):
        blew_up = str(sim.stop_reason or "").startswith("blow-up") or sim.stop_reason is None
        if not self.failed and not blew_up and self.last_step != sim.solver.step_count:
            self.write(sim)
        if self.files and not self.failed:
            self.log.info(f"{self.files} VTK snapshots, series {self.series.pvd_path}", echo=True)


def add_record_options(parser):
    """--record and --vtk options of `isph run`."""
    g = parser.add_argument_group("recording", "PNG frames, an MP4 (with ffmpeg) and ParaView files; "
                                  "a recording error is a warning, never a failed run")
    g.add_argument("--record", action="store_true",
                   help="write PNG frames to OUT/frames/ (the live view's renderer) and "
                        "OUT/video.mp4 when ffmpeg is on the PATH")
    g.add_argument("--fps", type=float, default=25.0,
                   help="frames per simulated second (default 25)")
    g.add_argument("--video-fps", type=float, default=None,
                   help="playback frame rate of the MP4 (default --fps: real time)")
    g.add_argument("--size", metavar="WxH", default=None,
                   help="frame size in pixels (default 960 wide, up to 1600 for a long flume, "
                        "the height fitted to the domain)")
    g.add_argument("--color-field", default="pressure", choices=list(COLOR_FIELDS),
                   help="colour of the fluid particles (default pressure)")
    g.add_argument("--overlay", action="store_true",
                   help="with --record: draw the experiment over the frames (the measured "
                        "points while due, a gauge's live history against its record)")
    g.add_argument("--vtk", action="store_true",
                   help="write ParaView particle files OUT/vtk/particles_NNNNNN.vtp and particles.pvd")
    g.add_argument("--vtk-interval", type=float, default=None, metavar="SECONDS",
                   help="simulated time between VTK files (default: the output_interval setting)")
    g.add_argument("--vtk-ascii", action="store_true", help="ASCII VTK files (default base64 binary)")


def recording_attachments(a) -> list:
    """The run_scene attach hooks the parsed `isph run` options ask for.
    A bad option value raises SettingError (the CLI reports it, exit 2, before the run)."""
    from scenes.base import SettingError
    out = []
    if getattr(a, "record", False):
        try:
            size = parse_size(a.size) if a.size else None
        except ValueError as e:
            raise SettingError(f"--size: {e}")
        for opt, v in (("--fps", a.fps), ("--video-fps", a.video_fps)):
            if v is not None and not (0 < v <= 1e6):
                raise SettingError(f"{opt} must be > 0, got {v}")
        out.append(FrameRecorder(fps=a.fps, size=size, field=a.color_field, video_fps=a.video_fps,
                                 overlay=getattr(a, "overlay", False)))
    elif getattr(a, "overlay", False):
        raise SettingError("--overlay draws over the recorded frames: give --record too")
    if getattr(a, "vtk", False):
        if a.vtk_interval is not None and not a.vtk_interval > 0:
            raise SettingError(f"--vtk-interval must be > 0, got {a.vtk_interval}")
        out.append(VtkRecorder(interval=a.vtk_interval, encoding="ascii" if a.vtk_ascii else "binary"))
    return out
