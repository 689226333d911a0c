"""The experiment over a live run: the measured points a scene offers (its
`experiment_overlay` hook) drawn over the particles while they are due, and a panel with
the live history of one gauge (or pressure probe) against its record.  Used by `isph gui`
(keys: g next gauge, h hide the panel) and by `--record --overlay` frames."""
from __future__ import annotations

import numpy as np

from app.gauges import surface_elevation
from app.pressure_field import probe_pressures


class ExperimentOverlay:
    """Keeps the histories of every gauge and probe of a run and says what to draw."""

    def __init__(self, scene, s: dict):
        data = scene.experiment_overlay(s) or {}
        self.points = list(data.get("points", []))        # (t_from, t_to, x, y, label)
        self.records = dict(data.get("records", {}))      # name: (t, value)
        self.items = [("gauge", n, float(x)) for n, x in scene.gauges(s).items()] + \
            [("probe", n, xy) for n, xy in scene.pressure_probes(s).items()]
        self.bed = {n: float(scene.bed_elevation(s, x)) for k, n, x in self.items if k == "gauge"}
        self.dx, self.h = s["dx"], s["h_over_dx"] * s["dx"]
        self.t_end = float(s["t_end"])
        self.index = 0
        self.visible = bool(self.items)
        self.reset()

    def reset(self):
        self.history = {n: ([], []) for _, n, _ in self.items}

    def next_item(self):
        if self.items:
            self.index = (self.index + 1) % len(self.items)

    def toggle(self):
        self.visible = not self.visible and bool(self.items)

    @property
    def current(self):
        return self.items[self.index] if self.items else None

    def update(self, t: float, state: dict):
        """Sample every gauge and probe at time t (a restart, t going back, starts over)."""
        if not self.items:
            return
        first = self.history[self.items[0][1]][0]
        if first and t < first[-1] - 1e-12:
            self.reset()
        if first and abs(t - first[-1]) < 1e-12:
            return
        probes = {n: xy for k, n, xy in self.items if k == "probe"}
        pv = probe_pressures(probes, state, self.h) if probes else {}
        for kind, name, where in self.items:
            v = surface_elevation(where, state, self.dx, self.h, bed=self.bed[name]) \
                if kind == "gauge" else pv[name]
            ts, vs = self.history[name]
            ts.append(float(t))
            vs.append(float(v) if v is not None else float("nan"))

    def frame(self, t: float) -> dict:
        """{"points": [(x, y)], "panel": None or {title, unit, live: (t, v), record:
        (t, v), t_max}} for the renderer."""
        pts = [(x, y) for t0, t1, x, y, _ in self.points if t0 <= t <= t1]
        panel = None
        if self.visible and self.items:
            kind, name, where = self.current
            ts, vs = self.history[name]
            rec = self.records.get(name)
            unit = "m" if kind == "gauge" else "Pa"
            what = "level" if kind == "gauge" else "pressure"
            where_s = f"x = {where:g} m" if kind == "gauge" else f"({where[0]:g}, {where[1]:g}) m"
            panel = {"title": f"{name} ({what}, {where_s}) [{unit}]"
                     + ("   o measured" if rec is not None else ""),
                     "live": (np.asarray(ts), np.asarray(vs)),
                     "record": None if rec is None else (np.asarray(rec[0]), np.asarray(rec[1])),
                     # the time axis grows with the run: a quarter ahead of now (the
                     # record that is coming), at least a tenth of the run, at most all of it
                     "t_max": min(self.t_end, max(1.25 * t, 0.1 * self.t_end))}
        return {"points": pts, "panel": panel}
