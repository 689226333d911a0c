"""`isph gui SCENE`: watch a simulation live in a ti.GUI window (X11, no Vulkan needed).

GuiApp holds the solver, the renderer (app.render, shared with the recorder) and the
window; `frame()` advances and draws one frame and `handle_key(key)` acts on one key, so a
test can drive the loop frame by frame.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from app.render import COLOR_FIELDS, Renderer, hud_lines, parse_size, text_bar, time_scale_depth

# (keys as ti.GUI names them, what they do); shown on screen and in `isph gui --help`
KEYS = [
    ("space", "pause / resume"),
    ("n or Right", "one step (while paused)"),
    ("r", "restart from the initial particles"),
    ("c", "next colour field (" + ", ".join(COLOR_FIELDS) + ")"),
    ("s", "save a PNG of the window"),
    ("+ / -", "more / fewer steps per frame (x2, /2)"),
    ("g", "the history panel: next gauge or pressure probe"),
    ("h", "hide / show the history panel"),
    ("q or Esc", "quit"),
]
KEY_HELP = ("keys: space pause  n step  r restart  c colour  s PNG  +/- steps/frame  "
            "g gauge  h panel  q quit")
NO_DISPLAY_EXIT = 4
MAX_STEPS_PER_FRAME = 256
STEP_BUDGET_S = 0.25      # stepping per frame stops after this long, so keys stay responsive

_ACTIONS = {
    " ": "pause", "space": "pause",
    "n": "step", "Right": "step",
    "r": "restart", "c": "color", "s": "screenshot",
    "+": "faster", "=": "faster", "plus": "faster", "KP_Add": "faster",
    "-": "slower", "_": "slower", "minus": "slower", "KP_Subtract": "slower",
    "g": "next_gauge", "h": "panel",
    "q": "quit", "Escape": "quit", "WMClose": "quit",
}


class WindowError(RuntimeError):
    """The GUI window could not be opened (no X display)."""


def no_display_message(reason: str) -> str:
    return (f"isph gui: cannot open a window: {reason}.\n"
            f"isph gui: to watch a run headless, record it instead: "
            f"isph run SCENE --record (PNG frames, an MP4 when ffmpeg is present; "
            f"--vtk adds ParaView files)")


def display_problem() -> str | None:
    """Why no window can open here (None if an X display is named)."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        return "no X display (the DISPLAY environment variable is not set)"
    return None


def open_window(title: str, res) -> object:
    """A visible ti.GUI window; WindowError if there is no display to open it on."""
    import taichi as ti
    problem = display_problem()
    if problem:
        raise WindowError(problem)
    try:
        return ti.GUI(title, res=tuple(res), show_gui=True)
    except RuntimeError as e:
        raise WindowError(f"the window could not be created on DISPLAY="
                          f"{os.environ.get('DISPLAY', '')!r} ({str(e).splitlines()[0]})")


def reset_solver(solver, ps):
    """Back to the initial particles at t = 0 (what ISPHSolver.__init__ sets)."""
    solver.load(ps)
    solver.t = 0.0
    solver.step_count = 0
    solver.removed_total = 0
    solver.reset_step_memory()


class GuiApp:
    """The live view of one scene: solver, renderer, window and the key actions."""

    def __init__(self, scene, s: dict, gui=None, res=None, field: str = "pressure",
                 steps_per_frame: int = 4, screenshot_dir: str = ".", paused: bool = False,
                 arch: str = "cpu", threads: int | None = None, out=None,
                 step_budget_s: float | None = STEP_BUDGET_S):
        from app.runner import make_solver
        if field not in COLOR_FIELDS:
            raise ValueError(f"colour field must be one of {', '.join(COLOR_FIELDS)}")
        self.scene, self.s = scene, s
        self.out = out or sys.stdout
        self.solver, self.ps, _ = make_solver(scene, s, arch=arch, threads=threads)
        from app.overlay import ExperimentOverlay
        from app.render import PANEL_BAND_PX
        self.overlay = ExperimentOverlay(scene, s)
        self.renderer = Renderer.for_scene(scene, s, self.ps, res=res, hud_lines=4,
                                           panel_band=PANEL_BAND_PX if self.overlay.items else 0)
        self.gui = gui if gui is not None else open_window(f"isph gui: {scene.name}",
                                                           self.renderer.res)
        self.gui.fps_limit = 60
        self.field = field
        self.steps_per_frame = int(min(max(steps_per_frame, 1), MAX_STEPS_PER_FRAME))
        self.screenshot_dir = screenshot_dir
        self.paused = paused
        self.step_budget_s = step_budget_s     # None: always steps_per_frame steps
        self.quit = False
        self.depth = time_scale_depth(scene, s)
        self.n_fluid = self.ps.count(0)
        self.screenshots = []          # paths written
        self._pending_shot = None
        self._single_step = False
        self.restart()

    # ------------------------------------------------------------ state
    def restart(self):
        if self.solver.step_count:
            reset_solver(self.solver, self.ps)
        self.overlay.reset()
        self.info = None
        self.error = None
        self.finished = False
        self.cg_misses = 0
        self._rate_steps, self._rate_time, self._rate_mark = 0, 0.0, time.perf_counter()
        self.particle_steps_per_s = None

    def handle_key(self, key: str) -> str | None:
        """Act on one key (a ti.GUI key name); returns the action taken, or None."""
        action = _ACTIONS.get(key)
        if action == "pause":
            self.paused = not self.paused
        elif action == "step":
            if self.paused:
                self._single_step = True
        elif action == "restart":
            self.restart()
        elif action == "color":
            names = list(COLOR_FIELDS)
            self.field = names[(names.index(self.field) + 1) % len(names)]
        elif action == "screenshot":
            os.makedirs(self.screenshot_dir, exist_ok=True)
            self._pending_shot = os.path.join(
                self.screenshot_dir,
                f"{self.scene.name}_{len(self.screenshots):03d}_step{self.solver.step_count:06d}.png")
        elif action == "faster":
            self.steps_per_frame = min(self.steps_per_frame * 2, MAX_STEPS_PER_FRAME)
        elif action == "slower":
            self.steps_per_frame = max(self.steps_per_frame // 2, 1)
        elif action == "next_gauge":
            self.overlay.next_item()
        elif action == "panel":
            self.overlay.toggle()
        elif action == "quit":
            self.quit = True
        return action

    def poll_events(self) -> list:
        """Handle the window's pending key presses (and its close button); returns the
        actions taken."""
        import taichi as ti
        actions = [self.handle_key(e.key) for e in self.gui.get_events(ti.GUI.PRESS)]
        if not self.gui.running:
            self.quit = True
        return actions

    # ------------------------------------------------------------ stepping
    def _advance(self, n: int):
        from kernels.solver import SolverError
        t0 = time.perf_counter()
        done = 0
        for _ in range(n):
            if self.solver.t >= self.s["t_end"] - 1e-12:
                self.finished = True
                break
            try:
                info = self.solver.step()
            except SolverError as e:
                self.error = f"the run stopped at t = {self.solver.t:.4g} s: {e}"
                break
            done += 1
            self.info = info
            if not np.isfinite(info.max_speed) or not np.isfinite(info.cg_residual):
                self.error = f"NaN at step {info.step}, t = {info.t:.4g} s"
                break
            self.cg_misses += 0 if info.cg_converged else 1
            if self.step_budget_s is not None and time.perf_counter() - t0 > self.step_budget_s:
                break
        self._rate_steps += done
        self._rate_time += time.perf_counter() - t0
        if time.perf_counter() - self._rate_mark > 0.5 and self._rate_time > 0:
            self.particle_steps_per_s = self.n_fluid * self._rate_steps / self._rate_time
            self._rate_steps, self._rate_time, self._rate_mark = 0, 0.0, time.perf_counter()
        return done

    def status(self) -> str:
        if self.error:
            return "STOPPED"
        if self.finished:
            return "t_end reached"
        return "PAUSED" if self.paused else "running"

    def hud(self) -> list:
        extra = (f"{text_bar(self.solver.t / self.s['t_end'], 20)}   {self.steps_per_frame} "
                 f"steps/frame   colour: {self.field}   {self.status()}")
        if self.cg_misses:
            extra += f"   CG missed tol {self.cg_misses}x"
        lines = hud_lines(self.scene.name, self.solver.t, self.depth, self.solver.params.g,
                          self.solver.step_count, self.info, self.particle_steps_per_s, extra)
        return lines + [KEY_HELP]

    def message(self) -> str | None:
        if self.error:
            return self.error + "   (r restarts)"
        if self.finished:
            return f"t_end = {self.s['t_end']:g} s reached   (r restarts; --set t_end=... runs longer)"
        return None

    def frame(self) -> bool:
        """Advance (unless paused: then one step if asked) and draw one frame; saves the
        pending screenshot. Returns False once quit was asked."""
        if self.quit:
            return False
        n = 0
        if not (self.finished or self.error):
            n = 1 if (self.paused and self._single_step) else (0 if self.paused else self.steps_per_frame)
        self._single_step = False
        if n:
            self._advance(n)
        st = self.solver.state()
        self.overlay.update(self.solver.t, st)
        self.renderer.draw(self.gui, st, self.field, hud=self.hud(), message=self.message(),
                           overlay=self.overlay.frame(self.solver.t))
        shot, self._pending_shot = self._pending_shot, None
        self.gui.show(shot)
        if shot:
            self.screenshots.append(shot)
            print(f"isph gui: saved {shot}", file=self.out, flush=True)
        return True

    def run(self):
        """The window's loop until q, Esc or the close button."""
        while not self.quit:
            self.poll_events()
            if not self.frame():
                break

    def close(self):
        if self.gui is not None:
            self.gui.close()
            self.gui = None


def cmd_gui(a) -> int:
    from app.settings import load_config, parse_sets
    from scenes import get_scene
    scene = get_scene(a.scene)
    s = scene.resolve(load_config(a.config), parse_sets(a.set))
    from app.preflight import check_size
    check_size(scene, s, allow_large=a.allow_large)     # before any window or field exists
    problem = display_problem()
    if problem:
        print(no_display_message(problem), file=sys.stderr)
        return NO_DISPLAY_EXIT
    try:
        res = parse_size(a.size) if a.size else None
    except ValueError as e:
        print(f"isph: error: --size: {e}", file=sys.stderr)
        return 2
    try:
        app = GuiApp(scene, s, res=res, field=a.color_field, steps_per_frame=a.steps_per_frame,
                     screenshot_dir=a.screenshot_dir, paused=a.paused, arch=a.arch,
                     threads=a.threads)
    except WindowError as e:
        print(no_display_message(str(e)), file=sys.stderr)
        return NO_DISPLAY_EXIT
    try:
        app.run()
    finally:
        app.close()
    return 0


def add_gui_parser(sub):
    """The `isph gui` subcommand (argparse subparsers `sub`)."""
    epilog = "keys in the window:\n" + "\n".join(f"  {k:<12} {what}" for k, what in KEYS) + \
        ("\n\nWith no X display it exits with code 4; record headless instead:\n"
         "  isph run SCENE --record")
    g = sub.add_parser("gui", help="watch a scene run live in a window (keys: isph gui -h)",
                       description="Run a scene and show its particles live in a ti.GUI window.",
                       epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    g.add_argument("scene", help="scene name (isph scenes) or a path to a scene .py file")
    g.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a setting (YAML value)")
    g.add_argument("--config", metavar="FILE.yaml", help="settings file")
    g.add_argument("--size", metavar="WxH", help="window size in pixels (default: 960 wide, up to "
                   "1600 for a long flume, the height fitted to the domain)")
    g.add_argument("--color-field", default="pressure", choices=list(COLOR_FIELDS),
                   help="colour field at start (default pressure; c cycles)")
    g.add_argument("--steps-per-frame", type=int, default=4, metavar="N",
                   help="solver steps per drawn frame (default 4; + and - change it)")
    g.add_argument("--screenshot-dir", default=".", metavar="DIR",
                   help="where s saves PNGs (default: the current folder)")
    g.add_argument("--paused", action="store_true", help="start paused")
    g.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    g.add_argument("--threads", type=int, default=None, help="CPU threads (default: all)")
    g.add_argument("--allow-large", action="store_true",
                   help="run even where the memory estimate exceeds 80 %% of what is available")
    g.set_defaults(fn=cmd_gui)
    return g
