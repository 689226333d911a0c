"""Scenes: settings with a checked specification, and the hooks a scene module provides.

A scene is one module with a `Scene` subclass and a YAML file of defaults beside it.  Hooks
(PySPH style): `create_particles(s)` builds the ParticleSet from the resolved settings;
`gauges(s)` names the x positions of water-level gauges; `bed_elevation(s, x)`;
`probes(s, state)` returns scalars sampled during a run (e.g. the surge front);
`metrics(s, run)` compares a finished run with experiments; `report(s, run, out)` writes
extra report files through the report context the app hands it.  Scenes import neither
Taichi nor app/.
"""
from __future__ import annotations

import os

import numpy as np
import yaml


from kernels.settings import (SHARED_DEFAULTS, SHARED_SETTINGS, SettingError, Spec,  # noqa: F401
                              scheme_step_defaults)
from scenes.geometry import pairs_within

# the shared settings a scene's own defaults may set: its resolution, physics and outputs,
# and a named scheme (a documented bundle, tested on every scene); never a scheme's
# numerics one by one (the time step, the pressure solve)
SCENE_SETTABLE = {k for k, v in SHARED_SETTINGS.items()
                  if v.group in ("physics", "run") or k in ("dx", "scheme")}


class SceneError(SettingError):
    """A scene that cannot run as written (its create_particles returns no particle set, its
    water overlaps a wall): the message names the scene and says what is expected.  A
    SettingError, so the command line refuses it with exit code 2 before writing anything."""


def points_within(a: np.ndarray, b: np.ndarray, r: float, same: bool = False) -> np.ndarray:
    """For each point of a, whether a point of b lies nearer than r (with `same`, a and b
    are one set and a point does not count itself): scenes.geometry.pairs_within over both."""
    a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    hit = np.zeros(len(a), bool)
    if len(a) == 0 or len(b) == 0:
        return hit
    if same:
        i, _ = pairs_within(a, r)
    else:
        i, j = pairs_within(np.vstack([a, b]), r)
        i = i[(i < len(a)) & (j >= len(a))]
    hit[i] = True
    return hit


def check_particle_set(scene_name: str, ps) -> None:
    """Raise SceneError where a scene's particle set cannot run: not a ParticleSet, no
    fluid, or fluid particles nearer than dx/2 to a wall or dummy particle or to each other
    (water placed overlapping a wall or itself: the PPE's rows would overflow at the first
    step)."""
    from kernels.particles import FLUID, ParticleSet
    if not isinstance(ps, ParticleSet):
        got = "None" if ps is None else f"a {type(ps).__name__}"
        raise SceneError(
            f"scene '{scene_name}': create_particles(s) returned {got}; it must return a "
            f"kernels.particles.ParticleSet (scenes.geometry.assemble(fluid, walls, dx, domain) "
            f"builds one; see docs/tutorial.md)")
    f = ps.kind == FLUID
    if not f.any():
        raise SceneError(f"scene '{scene_name}': the particle set has no fluid particles")
    r = 0.5 * ps.dx
    for what, hit in (("a wall or dummy particle", points_within(ps.x[f], ps.x[~f], r)),
                      ("another fluid particle", points_within(ps.x[f], ps.x[f], r, same=True))):
        if hit.any():
            pts = ps.x[f][hit]
            first = ", ".join(f"({x:.4g}, {y:.4g})" for x, y in pts[:3])
            raise SceneError(
                f"scene '{scene_name}': {int(hit.sum())} fluid particles lie within dx/2 = "
                f"{r:.4g} m of {what} (water placed overlapping "
                f"{'a wall' if 'wall' in what else 'itself'}), in x {pts[:, 0].min():.4g} .. "
                f"{pts[:, 0].max():.4g} m, y {pts[:, 1].min():.4g} .. {pts[:, 1].max():.4g} m; "
                f"first at {first}.  Fluid sits at cell centres half a spacing inside each "
                f"boundary (scenes.geometry.fluid_block); remove what overlaps "
                f"(scenes.geometry.remove_close)")


class Scene:
    """Base class of a scene.  Subclasses set `name`, `description`, `settings` (their own
    Specs) and implement create_particles; the other hooks are optional."""

    name = "scene"
    description = ""
    settings: dict = {}
    defaults_file = None     # YAML beside the module (set by subclasses)
    default_settings: dict = {}   # or defaults in code (a scene written in one script)

    # ---------------------------------------------------------------- settings
    def spec(self) -> dict:
        out = dict(SHARED_SETTINGS)
        out.update(self.settings)
        return out

    def scene_defaults(self) -> dict:
        """The scene's own defaults (its YAML file, then default_settings), checked: a shared
        setting it sets must be one a scene may set (SCENE_SETTABLE)."""
        d = {}
        if self.defaults_file:
            with open(self.defaults_file) as f:
                d.update(yaml.safe_load(f) or {})
        d.update(self.default_settings or {})
        numerics = sorted(k for k in d if k in SHARED_SETTINGS and k not in SCENE_SETTABLE
                          and k not in self.settings)
        if numerics:
            raise SettingError(
                f"scene '{self.name}' sets the scheme's numerics in its defaults "
                f"({', '.join(numerics)}): a scene sets geometry, dx, physics and outputs, "
                f"and every scene runs the same scheme (pass such a setting with --set, or "
                f"choose a named scheme with --set scheme=...)")
        return d

    def defaults(self) -> dict:
        d = dict(SHARED_DEFAULTS)
        d.update(self.scene_defaults())
        return d

    def resolve(self, *overrides: dict) -> dict:
        """Defaults, then each override in turn; every key checked against the spec.  A
        named scheme (the setting `scheme`) brings the step settings it was measured at as
        the defaults of those settings; an override of one of them still wins."""
        spec = self.spec()
        s = self.defaults()
        scheme = s.get("scheme")
        for ov in overrides:
            scheme = (ov or {}).get("scheme", scheme)
        s["scheme"] = spec["scheme"].check("scheme", scheme)
        s.update(scheme_step_defaults(s["scheme"]))
        for ov in overrides:
            for k, v in (ov or {}).items():
                if k not in spec:
                    raise SettingError(
                        f"unknown setting '{k}' for scene '{self.name}' "
                        f"(known: {', '.join(sorted(spec))})")
                s[k] = v
        for k in list(s):
            if k not in spec:
                raise SettingError(f"unknown setting '{k}' in the defaults of '{self.name}'")
            s[k] = spec[k].check(k, s[k])
        self.check(s)
        return s

    def check(self, s: dict):
        """Checks across settings (a hump inside the channel, ...). Raise SettingError."""

    # ---------------------------------------------------------------- hooks
    def create_particles(self, s: dict):
        raise NotImplementedError

    def particles(self, s: dict):
        """create_particles(s), checked (check_particle_set): what the app runs."""
        ps = self.create_particles(s)
        check_particle_set(self.name, ps)
        return ps

    def gauges(self, s: dict) -> dict:
        """{name: x} of water-level gauges; none by default."""
        return {}

    def bed_elevation(self, s: dict, x):
        return np.zeros_like(np.asarray(x, dtype=float))

    def gravity_scale(self, s: dict) -> float | None:
        """A depth for T = t sqrt(g / depth) shown beside t; None if the scene has none."""
        return None

    def pressure_depth(self, s: dict) -> float | None:
        """H of the pressure scale rho0 g H (the deepest water at the start): the pressure
        field's measures (tension share, local noise) are in its units; default the
        gravity_scale depth."""
        return self.gravity_scale(s)

    def pressure_colour_range(self, s: dict):
        """(lo, hi) [Pa] of pressure colours: -P..P with P the setting or rho0 g H
        (pressure_colour symmetric), or None for each frame's 1st..99th percentile."""
        if s.get("pressure_colour", "symmetric") != "symmetric":
            return None
        P = s.get("pressure_colour_max")
        if P is None:
            H = self.pressure_depth(s)
            P = 1000.0 * 9.81 * H if H else None
        return (-float(P), float(P)) if P else None

    def pressure_probe_lines(self, s: dict, run) -> list:
        """Markdown lines on the pressure probes of a run (pressures.csv, the figure
        pressures.png the app draws): each probe's point, range and last value; [] if the
        run has none."""
        path = os.path.join(run.dir, "pressures.csv")
        if not os.path.exists(path):
            return []
        d = read_csv_table(path)
        names = [k for k in d if k != "t"]
        if not names or not len(d.get("t", [])):
            return []
        pts = self.pressure_probes(s)
        L = ["## Pressure probes", "",
             "Shepard average of the fluid within 2h of each point, every gauge_interval "
             "(pressures.csv).", "",
             "| probe | x, y [m] | min [Pa] | max [Pa] | at the end [Pa] |", "|---|---|---|---|---|"]
        for k in names:
            v = np.asarray(d[k], dtype=float)
            ok = np.isfinite(v)
            xy = f"{pts[k][0]:g}, {pts[k][1]:g}" if k in pts else "-"
            if ok.any():
                L.append(f"| {k} | {xy} | {v[ok].min():.0f} | {v[ok].max():.0f} | "
                         f"{v[ok][-1]:.0f} |")
            else:
                L.append(f"| {k} | {xy} | no water | | |")
        L += ["", "![pressure probes](pressures.png)", ""]
        return L

    def experiment_overlay(self, s: dict) -> dict:
        """What the live view draws of the experiment: {"points": [(t_from, t_to, x, y,
        label)] measured points in the domain's coordinates, shown from t_from to t_to;
        "records": {gauge name: (t, elevation above y = 0 [m])}}; {} for none."""
        return {}

    def pressure_probes(self, s: dict) -> dict:
        """{name: (x, y)} of the points whose pressure the run records in pressures.csv
        (a Shepard average of the fluid within 2h): the setting `pressure_probes` where a
        scene has one, else none."""
        pts = s.get("pressure_probes") or {}
        return {str(k): (float(v[0]), float(v[1])) for k, v in pts.items()}

    def wall_segments(self, s: dict) -> dict:
        """{name: ((x0, y0), (x1, y1))} of the wall segments whose load the run records in
        wall_loads.csv (app/wall_loads.py): the setting `wall_segments`, else none."""
        segs = s.get("wall_segments") or {}
        return {str(k): (tuple(v[0]), tuple(v[1])) for k, v in segs.items()}

    def probes(self, s: dict, state: dict) -> dict:
        """Scalars sampled every gauge_interval (written to probes.csv)."""
        return {}

    def profile_times(self, s: dict) -> list:
        """Simulated times [s] at which the free-surface profile along profile_x is written
        to profiles.csv (at the first step at or after each time)."""
        return []

    def profile_x(self, s: dict):
        """x positions of the free-surface profile."""
        return np.zeros(0)

    def profile_row(self, s: dict, t: float, x: float, h: float) -> dict:
        """One row of profiles.csv (scenes add normalised columns)."""
        return {"t": t, "x": x, "h": h}

    def metrics(self, s: dict, run) -> dict:
        """Validation numbers of a finished run (`run` is app.runner.RunData)."""
        return {}

    def report(self, s: dict, run, out) -> list:
        """Extra report files written through `out` (the app's report context: out.dir,
        out.plt, out.save_figure(fig, name), out.write_text(name, text),
        out.plot_pressure(state, name)); returns their names."""
        return []


def data_path(name: str) -> str:
    return os.path.join(os.path.dirname(__file__), "data", name)


def read_csv_table(path: str) -> dict:
    """A CSV with a header (and optional '#' comment lines) as {column: numpy array};
    numeric columns become float arrays, a row of the wrong length (a truncated last line
    of a killed run) is dropped."""
    import csv
    with open(path, newline="") as f:
        r = csv.reader(line for line in f if not line.startswith("#"))
        header = next(r)
        rows = [row for row in r if len(row) == len(header)]
    out = {}
    for k, col in zip(header, zip(*rows) if rows else [[] for _ in header]):
        try:
            out[k] = np.array([float(v) if v != "" else np.nan for v in col])
        except ValueError:
            out[k] = np.array(col)
    return out


def read_csv_data(name: str) -> dict:
    """A CSV of scenes/data as {column: numpy array}."""
    return read_csv_table(data_path(name))

