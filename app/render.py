"""One renderer for the live view (`isph gui`) and the recording (`isph run --record`): it
draws a solver state onto a `ti.GUI` canvas (a visible window, or show_gui=False headless),
so a recorded frame looks like the live view.

Layout: a text band at the top (time, dt, CG, speed), a colour bar on the right, the domain
(fitted, aspect kept) in the rest; walls and the scene's outlines drawn, gauges marked with
vertical ticks above and below the domain.
"""
from __future__ import annotations

import math

import numpy as np

from kernels.particles import DUMMY, FLUID, WALL

# colour fields a user can pick: name -> (label on the bar, kind of field)
COLOR_FIELDS = {
    "pressure": ("pressure [Pa]", "continuous"),
    "speed": ("speed [m/s]", "continuous"),
    "kind": ("kind", "categorical"),
    "free_surface": ("free surface", "categorical"),
}
BACKGROUND = 0x101418
TEXT = 0xE8E8E8
OUTLINE = 0xF0F0F0
WALL_COLOR = 0x8A8A8A
DUMMY_COLOR = 0x4A4A4A
GAUGE_COLOR = 0xFFB000
WARN_COLOR = 0xFF5050
MARKER_COLOR = 0xFF00FF    # measured points over the particles (in no colour map used)
PANEL_BG = 0x1C232B
PANEL_AXIS = 0x7A7A7A
PANEL_LIVE = 0x00FF66      # the run's live history in the panel
PANEL_RECORD = 0xFF00FF    # the record (measured)
KIND_COLORS = {FLUID: (0x3C8CE6, "fluid"), WALL: (0xD08A3A, "wall"), DUMMY: (0x6A6A6A, "dummy")}
SURFACE_COLORS = ((0x3C8CE6, "interior"), (0xF03C3C, "free surface"))

HUD_LINE_PX = 18      # height of one line of text in the top band
BAR_BAND_PX = 110     # width of the colour-bar band on the right
MARGIN_PX = 12
GAUGE_LABEL_PX = 20   # room above the domain for the gauge ticks and names
PANEL_BAND_PX = 120   # the history panel's band under the domain (app.overlay)


def parse_size(text: str) -> tuple:
    """'WxH' -> (W, H) in pixels (each 64..8192)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"size must be WxH in pixels (e.g. 960x540), got {text!r}")
    if not (64 <= w <= 8192 and 64 <= h <= 8192):
        raise ValueError(f"size {text!r}: each side must be 64..8192 pixels")
    return w, h


def scene_bounds(ps, pad_dx: float = 1.0) -> tuple:
    """(xmin, xmax, ymin, ymax) of the initial particles (walls and dummies included) and
    the outlines, padded by pad_dx particle spacings."""
    pts = [ps.x] + [np.asarray(o, dtype=float).reshape(-1, 2) for o in ps.outlines]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - pad_dx * ps.dx, allp.max(axis=0) + pad_dx * ps.dx
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def fit_size(bounds, width: int | None = None, hud_lines: int = 3, min_height: int = 240,
             max_height: int = 900, panel_band: int = 0) -> tuple:
    """A window size whose plot area has the domain's aspect ratio: `width` pixels wide
    (default 960, up to 1600 for a long flume), the height clamped to min..max_height."""
    xmin, xmax, ymin, ymax = bounds
    aspect = (xmax - xmin) / max(ymax - ymin, 1e-12)
    if width is None:
        width = int(960 * min(max(aspect / 3.0, 1.0), 1600 / 960))
    plot_w = width - BAR_BAND_PX - 2 * MARGIN_PX
    plot_h = plot_w / aspect
    h = int(round(plot_h + hud_lines * HUD_LINE_PX + 3 * MARGIN_PX + GAUGE_LABEL_PX)) + panel_band
    return int(width), int(min(max(h, min_height + panel_band), max_height + panel_band))


def time_scale_depth(scene, s: dict) -> float | None:
    """The depth h0 of T = t sqrt(g / h0): the scene's gravity_scale, else its setting h0,
    reservoir_depth or column_height; None if it has none."""
    try:
        d = scene.gravity_scale(s)
    except Exception:
        d = None
    if d is None:
        for key in ("h0", "reservoir_depth", "column_height"):
            if isinstance(s.get(key), (int, float)) and s[key] > 0:
                d = s[key]
                break
    return float(d) if d else None


def text_bar(frac: float, width: int = 30) -> str:
    """A text progress bar, '[#######.......]  47 %'."""
    frac = 0.0 if not math.isfinite(frac) else min(max(frac, 0.0), 1.0)
    n = int(round(frac * width))
    return "[" + "#" * n + "." * (width - n) + f"] {100 * frac:3.0f} %"


def _colormap_lut(name: str = "viridis", n: int = 256) -> np.ndarray:
    """n colours of a matplotlib colormap as 0xRRGGBB integers."""
    from matplotlib import colormaps
    rgb = (colormaps[name](np.linspace(0.0, 1.0, n))[:, :3] * 255 + 0.5).astype(np.uint32)
    return (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]


def format_value(v: float) -> str:
    if v == 0 or 1e-3 <= abs(v) < 1e5:
        return f"{v:.4g}"
    return f"{v:.2e}"


class Renderer:
    """Draws particle states of one scene onto ti.GUI canvases of size `res`.

    bounds: the world rectangle shown; outlines: solid boundary polylines; gauges:
    {name: x} marked by ticks."""

    def __init__(self, bounds, res, dx: float, outlines=(), gauges=None, hud_lines: int = 3,
                 pressure_range=None, panel_band: int = 0):
        self.bounds = tuple(float(b) for b in bounds)
        self.res = (int(res[0]), int(res[1]))
        self.dx = float(dx)
        self.outlines = [np.asarray(o, dtype=float).reshape(-1, 2) for o in outlines]
        self.gauges = dict(gauges or {})
        self.hud_lines = hud_lines
        self.lut = _colormap_lut()
        # a fixed, symmetric pressure scale (lo, hi) on a diverging map, so that tension
        # shows in blue; None: each frame's 1st..99th percentile on viridis
        self.pressure_range = pressure_range
        self.lut_diverging = _colormap_lut("RdBu_r")
        w, h = self.res
        xmin, xmax, ymin, ymax = self.bounds
        # the plot area in pixels (origin bottom-left, as ti.GUI's unit coordinates)
        area_w = w - BAR_BAND_PX - 2 * MARGIN_PX
        # a band under the domain for the history panel (0: the panel, if drawn, goes into
        # the plot area's upper right)
        self.panel_band = int(panel_band)
        area_h = h - hud_lines * HUD_LINE_PX - 3 * MARGIN_PX - GAUGE_LABEL_PX - self.panel_band
        if area_w < 16 or area_h < 16:
            raise ValueError(f"window {w}x{h} is too small for the plot")
        self.scale = min(area_w / (xmax - xmin), area_h / (ymax - ymin))   # px per m
        used_w, used_h = self.scale * (xmax - xmin), self.scale * (ymax - ymin)
        self.origin_px = (MARGIN_PX + 0.5 * (area_w - used_w),
                          MARGIN_PX + self.panel_band + 0.5 * (area_h - used_h))

    @classmethod
    def for_scene(cls, scene, s: dict, ps, res=None, width: int | None = None, hud_lines: int = 3,
                  panel_band: int = 0):
        """A renderer of a scene's particle set; res None fits the domain's aspect (and
        adds panel_band pixels under it for the history panel)."""
        bounds = scene_bounds(ps)
        res = res or fit_size(bounds, width=width, hud_lines=hud_lines, panel_band=panel_band)
        return cls(bounds, res, ps.dx, outlines=ps.outlines, gauges=scene.gauges(s),
                   hud_lines=hud_lines, pressure_range=scene.pressure_colour_range(s),
                   panel_band=panel_band)

    # ------------------------------------------------------------- coordinates
    def to_unit(self, xy) -> np.ndarray:
        """World positions (N, 2) [m] -> ti.GUI unit coordinates (origin bottom-left)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        px = self.origin_px[0] + (xy[:, 0] - self.bounds[0]) * self.scale
        py = self.origin_px[1] + (xy[:, 1] - self.bounds[2]) * self.scale
        return np.column_stack([px / self.res[0], py / self.res[1]])

    def to_image_pixels(self, xy) -> np.ndarray:
        """World positions -> (column, row) of a saved PNG (row 0 at the top)."""
        u = self.to_unit(xy)
        return np.column_stack([u[:, 0] * self.res[0], (1.0 - u[:, 1]) * self.res[1]])

    def particle_radius_px(self) -> float:
        return max(1.0, 0.5 * self.dx * self.scale)

    # ------------------------------------------------------------- colours
    def colors(self, state: dict, field: str) -> tuple:
        """(colour per particle, legend): legend is ('continuous', label, lo, hi, lut) or
        ('categorical', [(colour, label), ...])."""
        if field not in COLOR_FIELDS:
            raise ValueError(f"colour field must be one of {', '.join(COLOR_FIELDS)}, got {field!r}")
        kind = np.asarray(state["kind"])
        label, how = COLOR_FIELDS[field]
        col = np.where(kind == WALL, WALL_COLOR, DUMMY_COLOR).astype(np.uint32)
        fl = kind == FLUID
        if field == "kind":
            for k, (c, _) in KIND_COLORS.items():
                col[kind == k] = c
            return col, ("categorical", list(KIND_COLORS.values()))
        if field == "free_surface":
            fs = np.asarray(state["free_surface"]) == 1
            col[fl & ~fs] = SURFACE_COLORS[0][0]
            col[fl & fs] = SURFACE_COLORS[1][0]
            return col, ("categorical", list(SURFACE_COLORS))
        if field == "pressure":
            vals = np.asarray(state["p"], dtype=float)
        else:
            vals = np.linalg.norm(np.asarray(state["v"], dtype=float), axis=1)
        fv = vals[fl & np.isfinite(vals)]
        lut = self.lut
        if field == "pressure" and self.pressure_range is not None:
            lo, hi = self.pressure_range
            lut = self.lut_diverging
        elif len(fv):
            # 1st..99th percentile (like final.png): one spike would wash out the field
            lo, hi = np.percentile(fv, [1, 99]) if field == "pressure" else (0.0, np.percentile(fv, 99))
        else:
            lo, hi = 0.0, 1.0
        hi = max(hi, lo + 1e-9)
        idx = np.clip((vals[fl] - lo) / (hi - lo), 0.0, 1.0)
        idx = np.nan_to_num(idx * (len(lut) - 1)).astype(np.int64)
        col[fl] = lut[idx]
        return col, ("continuous", label, float(lo), float(hi), lut)

    # ------------------------------------------------------------- drawing
    def draw(self, gui, state: dict, field: str = "pressure", hud=(), message: str | None = None,
             overlay: dict | None = None):
        """Draw one frame (everything but gui.show): particles, outlines, gauges, colour
        bar, and the text lines `hud` in the top band; `message` in red under them;
        `overlay` (app.overlay.ExperimentOverlay.frame): measured points and the panel."""
        gui.clear(BACKGROUND)
        kind = np.asarray(state["kind"])
        col, legend = self.colors(state, field)
        pos = self.to_unit(state["x"])
        # a blowing-up state may hold NaN or far-away positions: draw only what is on screen
        alive = (np.asarray(state["alive"]) == 1) & np.all(np.isfinite(pos), axis=1) & \
            np.all(np.abs(pos - 0.5) < 2.0, axis=1)
        r = self.particle_radius_px()
        for k in (DUMMY, WALL, FLUID):          # fluid on top
            sel = alive & (kind == k)
            if sel.any():
                gui.circles(pos[sel], radius=r, color=col[sel])
        for o in self.outlines:
            if len(o) >= 2:
                u = self.to_unit(o)
                gui.lines(u[:-1], u[1:], radius=1.5, color=OUTLINE)
        self._draw_gauges(gui)
        if overlay:
            self._draw_overlay(gui, overlay)
        self._draw_legend(gui, legend)
        w, h = self.res
        for i, line in enumerate(hud):
            gui.text(line, (MARGIN_PX / w, 1.0 - (MARGIN_PX / 2 + i * HUD_LINE_PX) / h),
                     font_size=15, color=TEXT)
        if message:
            gui.text(message, (MARGIN_PX / w, 1.0 - (MARGIN_PX / 2 + len(hud) * HUD_LINE_PX) / h),
                     font_size=15, color=WARN_COLOR)

    # ------------------------------------------------------------- the experiment
    MARKER_PX = 5

    def _draw_overlay(self, gui, overlay: dict):
        pts = overlay.get("points") or []
        if pts:
            u = self.to_unit(np.asarray(pts, dtype=float))
            gui.circles(u, radius=self.MARKER_PX, color=MARKER_COLOR)
        if overlay.get("panel"):
            self._draw_panel(gui, overlay["panel"])

    def panel_rect_px(self) -> tuple:
        """(left, bottom, right, top) of the history panel in ti.GUI pixels (origin
        bottom-left): the band under the domain, or the plot area's upper right."""
        if self.panel_band:
            return (float(MARGIN_PX), MARGIN_PX / 2.0, float(self.res[0] - BAR_BAND_PX - MARGIN_PX),
                    float(MARGIN_PX + self.panel_band - 6))
        xmin, xmax, ymin, ymax = self.bounds
        left0, bottom0 = self.origin_px
        right = left0 + self.scale * (xmax - xmin)
        top = bottom0 + self.scale * (ymax - ymin)
        pw = min(max(200.0, 0.32 * (right - left0)), right - left0)
        ph = min(max(90.0, 0.30 * (top - bottom0)), top - bottom0)
        return right - pw, top - ph, right, top

    def panel_box_image(self) -> tuple:
        """(col_min, col_max, row_min, row_max) of the panel in a saved PNG."""
        l, b, r, t = self.panel_rect_px()
        return l, r, self.res[1] - t, self.res[1] - b

    def panel_plot_rect_px(self) -> tuple:
        """The panel's data area (inside its title and margins), ti.GUI pixels."""
        l, b, r, t = self.panel_rect_px()
        return l + 8, b + 8, r - 8, t - 20

    @staticmethod
    def panel_range(panel) -> tuple:
        vals = [np.asarray(panel["live"][1], dtype=float)]
        if panel.get("record") is not None:
            vals.append(np.asarray(panel["record"][1], dtype=float))
        v = np.concatenate(vals) if vals else np.zeros(0)
        v = v[np.isfinite(v)]
        if not len(v):
            return 0.0, 1.0
        lo, hi = float(v.min()), float(v.max())
        pad = 0.1 * (hi - lo) if hi > lo else max(abs(hi), 1e-3) * 0.1
        return lo - pad, hi + pad

    def panel_to_unit(self, t, v, panel) -> np.ndarray:
        """(t, value) of the panel's chart -> ti.GUI unit coordinates."""
        l, b, r, tp = self.panel_plot_rect_px()
        lo, hi = self.panel_range(panel)
        tm = max(float(panel["t_max"]), 1e-12)
        px = l + (np.asarray(t, dtype=float) / tm) * (r - l)
        py = b + (np.asarray(v, dtype=float) - lo) / (hi - lo) * (tp - b)
        return np.column_stack([px / self.res[0], py / self.res[1]])

    def _draw_panel(self, gui, panel):
        w, h = self.res
        l, b, r, t = self.panel_rect_px()
        a = np.array([[l / w, b / h], [r / w, b / h], [r / w, t / h], [l / w, t / h]])
        gui.triangles(a[[0]], a[[1]], a[[2]], color=PANEL_BG)
        gui.triangles(a[[0]], a[[2]], a[[3]], color=PANEL_BG)
        pl, pb, pr, pt = self.panel_plot_rect_px()
        gui.line((pl / w, pb / h), (pr / w, pb / h), radius=1, color=PANEL_AXIS)
        gui.line((pl / w, pb / h), (pl / w, pt / h), radius=1, color=PANEL_AXIS)
        gui.text(panel["title"], (l / w + 4 / w, t / h - 2 / h), font_size=12, color=TEXT)
        lo, hi = self.panel_range(panel)
        gui.text(format_value(hi), (pl / w + 3 / w, pt / h + 1 / h), font_size=11, color=PANEL_AXIS)
        gui.text(format_value(lo), (pl / w + 3 / w, pb / h + 13 / h), font_size=11, color=PANEL_AXIS)
        ts, vs = panel["live"]
        ok = np.isfinite(np.asarray(vs, dtype=float))
        if ok.sum() >= 2:
            u = self.panel_to_unit(np.asarray(ts)[ok], np.asarray(vs)[ok], panel)
            gui.lines(u[:-1], u[1:], radius=1.5, color=PANEL_LIVE)
        if panel.get("record") is not None:
            rt, rv = panel["record"]
            keep = np.asarray(rt) <= panel["t_max"]
            if keep.any():
                u = self.panel_to_unit(np.asarray(rt)[keep], np.asarray(rv)[keep], panel)
                gui.circles(u, radius=3, color=PANEL_RECORD)

    def _draw_gauges(self, gui):
        if not self.gauges:
            return
        xmin, xmax, ymin, ymax = self.bounds
        tick_px = 8.0
        w, h = self.res
        for name, xg in self.gauges.items():
            if not (xmin <= xg <= xmax):
                continue
            bot, top = self.to_unit([[xg, ymin], [xg, ymax]])
            dy = tick_px / h
            gui.line((bot[0], bot[1]), (bot[0], bot[1] - dy), radius=1.5, color=GAUGE_COLOR)
            gui.line((top[0], top[1]), (top[0], top[1] + dy), radius=1.5, color=GAUGE_COLOR)
            gui.text(str(name), (top[0] + 2 / w, top[1] + (tick_px + 12) / h), font_size=12,
                     color=GAUGE_COLOR)

    def _draw_legend(self, gui, legend):
        w, h = self.res
        x0 = (w - BAR_BAND_PX + 8) / w
        top = 1.0 - (self.hud_lines * HUD_LINE_PX + 2 * MARGIN_PX + 24) / h
        bottom = 2 * MARGIN_PX / h
        if legend[0] == "continuous":
            _, label, lo, hi, lut = legend
            n = 64
            bar_w = 18 / w
            ys = np.linspace(bottom, top, n + 1)
            cols = lut[np.linspace(0, len(lut) - 1, n).astype(np.int64)]
            a = np.column_stack([np.full(n, x0), ys[:-1]])
            b = np.column_stack([np.full(n, x0 + bar_w), ys[:-1]])
            c = np.column_stack([np.full(n, x0 + bar_w), ys[1:]])
            d = np.column_stack([np.full(n, x0), ys[1:]])
            gui.triangles(a, b, c, color=cols)
            gui.triangles(a, c, d, color=cols)
            for frac in (0.0, 0.5, 1.0):
                y = bottom + frac * (top - bottom)
                v = lo + frac * (hi - lo)
                gui.text(format_value(v), (x0 + bar_w + 4 / w, y + 7 / h), font_size=13,
                         color=TEXT)
            gui.text(label, (x0 - 4 / w, top + 24 / h), font_size=13, color=TEXT)
        else:
            for i, (c, label) in enumerate(legend[1]):
                y = top - i * 22 / h
                gui.circle((x0 + 6 / w, y), color=c, radius=6)
                gui.text(label, (x0 + 16 / w, y + 8 / h), font_size=13, color=TEXT)


def hud_lines(scene_name: str, t: float, depth: float | None, g: float, step: int,
              info=None, particle_steps_per_s: float | None = None, extra: str = "") -> list:
    """The text of the top band: time (and T = t sqrt(g/h0)), step, dt, CG iterations,
    particle-steps per second."""
    first = f"{scene_name}   t = {t:.4f} s"
    if depth:
        first += f"   T = t sqrt(g/h0) = {t * math.sqrt(g / depth):.3f} (h0 = {depth:.4g} m)"
    first += f"   step {step}"
    second = []
    if info is not None:
        second.append(f"dt {info.dt:.2e} s   CG {info.cg_iterations}   vmax {info.max_speed:.3f} m/s")
    if particle_steps_per_s:
        second.append(f"{particle_steps_per_s:.3g} particle-steps/s")
    if extra:
        second.append(extra)
    return [first, "   ".join(second)]
