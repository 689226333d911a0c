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

import math
import os
import re

import numpy as np
import yaml


class SettingError(ValueError):
    """A bad setting: the message names it and the allowed range."""


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_FLOAT_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _yaml_float(v):
    """PyYAML (YAML 1.1) reads 1e-6 as a string; accept such a string as the number it is."""
    if isinstance(v, str) and _FLOAT_RE.match(v.strip()):
        return float(v)
    return v


class Spec:
    """One setting: its type, range and meaning.

    kind: 'float', 'int', 'str', 'bool', 'floats' (a list of numbers), 'points' (a mapping
    of names to [x, y])."""

    def __init__(self, kind, help, min=None, max=None, choices=None, nullable=False,
                 exclusive_min=False):
        self.kind, self.help = kind, help
        self.min, self.max, self.choices = min, max, choices
        self.nullable, self.exclusive_min = nullable, exclusive_min

    def describe(self):
        parts = [self.kind + (" or null" if self.nullable else "")]
        if self.choices:
            parts.append("one of " + ", ".join(map(str, self.choices)))
        if self.min is not None or self.max is not None:
            lo = "-inf" if self.min is None else repr(self.min)
            hi = "inf" if self.max is None else repr(self.max)
            parts.append(f"{'(' if self.exclusive_min else '['}{lo}, {hi}]")
        return " ".join(parts)

    def check(self, name, v):
        if v is None:
            if self.nullable:
                return None
            raise SettingError(f"setting '{name}' may not be null (allowed: {self.describe()})")
        if self.kind == "float":
            v = _yaml_float(v)
            if not _is_number(v):
                raise SettingError(f"setting '{name}' must be a number, got {v!r} "
                                   f"(allowed: {self.describe()})")
            v = float(v)
            self._range(name, v)
        elif self.kind == "int":
            if not (isinstance(v, int) and not isinstance(v, bool)):
                raise SettingError(f"setting '{name}' must be an integer, got {v!r} "
                                   f"(allowed: {self.describe()})")
            self._range(name, v)
        elif self.kind == "str":
            if not isinstance(v, str):
                raise SettingError(f"setting '{name}' must be a string, got {v!r}")
            if self.choices and v not in self.choices:
                raise SettingError(f"setting '{name}' must be one of {self.choices}, got {v!r}")
        elif self.kind == "bool":
            if not isinstance(v, bool):
                raise SettingError(f"setting '{name}' must be true or false, got {v!r}")
        elif self.kind == "floats":
            if isinstance(v, (list, tuple)):
                v = [_yaml_float(x) for x in v]
            if not isinstance(v, (list, tuple)) or not all(_is_number(x) for x in v):
                raise SettingError(f"setting '{name}' must be a list of numbers, got {v!r}")
            v = [float(x) for x in v]
            for x in v:
                self._range(name, x)
        elif self.kind == "points":
            if not isinstance(v, dict):
                raise SettingError(f"setting '{name}' must be a mapping of names to [x, y], "
                                   f"got {v!r} (e.g. {{bed: [0.1, 0.01]}})")
            out = {}
            for k, xy in v.items():
                if isinstance(xy, (list, tuple)):
                    xy = [_yaml_float(c) for c in xy]
                if not (isinstance(xy, (list, tuple)) and len(xy) == 2 and
                        all(_is_number(c) and math.isfinite(float(c)) for c in xy)):
                    raise SettingError(f"setting '{name}': point {k!r} must be [x, y] (two "
                                       f"finite numbers, m), got {xy!r}")
                if not str(k) or "," in str(k):
                    raise SettingError(f"setting '{name}': {k!r} is not a usable name "
                                       f"(non-empty, no commas)")
                out[str(k)] = [float(xy[0]), float(xy[1])]
            v = out
        return v

    def _range(self, name, v):
        if isinstance(v, float) and not math.isfinite(v):
            raise SettingError(f"setting '{name}' must be finite, got {v}")
        bad = (self.min is not None and (v < self.min or (self.exclusive_min and v == self.min))) \
            or (self.max is not None and v > self.max)
        if bad:
            raise SettingError(f"setting '{name}' = {v} is out of range "
                               f"(allowed: {self.describe()})")


# Settings every scene shares (names fixed by the engine issue; outside scripts use them)
ENGINE_SETTINGS = {
    "dx": Spec("float", "initial particle spacing l0 [m]", min=0.0, max=1.0, exclusive_min=True),
    "h_over_dx": Spec("float", "smoothing length h / l0", min=1.0, max=2.0),
    "dt": Spec("float", "fixed time step [s]; null for the adaptive step of eq. 20",
               min=0.0, max=0.1, exclusive_min=True, nullable=True),
    "courant": Spec("float", "eq. 20 coefficient: dt <= courant l0 / V_max", min=0.0, max=0.5,
                    exclusive_min=True),
    "viscous_coef": Spec("float", "eq. 20 coefficient: dt <= viscous_coef l0^2 / nu",
                         min=0.0, max=0.5, exclusive_min=True),
    "dt_max": Spec("float", "largest adaptive step [s]", min=0.0, max=0.1, exclusive_min=True),
    "surface_coef": Spec("float", "adaptive step: dt <= surface_coef sqrt(l0/g); a tank at "
                         "rest held 10 s at 0.02 in 4 runs of 5 (9 s in one), 3 s at 0.044; "
                         "0 disables", min=0.0, max=1.0),
    "cg_tol": Spec("float", "CG relative residual tolerance", min=1e-14, max=1e-1),
    "cg_max_iter": Spec("int", "CG iteration cap per step", min=1, max=100000),
    "error_cg_tol": Spec("float", "CG relative tolerance of the density error's solve "
                         "(density_error_correction position); 0: cg_tol", min=0.0, max=1e-1),
    # below 0.93 the dam break blew up (beta = 0.9: a particle through the wall at t = 0.11 s,
    # the step shrunk 8-fold before it): surface particles with rho* down to 0.9 rho0 then
    # carry an unknown whose source asks for tension, and the surface layer clumps
    "beta": Spec("float", "free surface where rho* < beta rho0 (below 0.93 the surface clumps "
                 "and runs blow up)", min=0.93, max=0.9999),
    "fs_position_divergence": Spec(
        "float", "also free surface where div r < this (2 in the bulk); null disables",
        min=0.0, max=2.0, nullable=True),
    "density_relaxation": Spec("float", "alpha of the PPE source: 1 is eq. 17 exactly",
                               min=0.0, max=1.0),
    "ppe_source": Spec("str", "this step's compression in the PPE source: density (eq. 17, "
                       "rho* - rho_t by summation) or divergence (-rho0 dt div u*)",
                       choices=["density", "divergence"]),
    "density_error_correction": Spec("str", "the carried density error: velocity (eq. 17, in "
                                     "the one PPE source) or position (solved for apart, "
                                     "moving the positions only; p is the velocity's)",
                                     choices=["velocity", "position"]),
    "near_surface_expansion": Spec("float", "fraction of a carried density deficit corrected "
                                   "within 2h of the free surface (a compression is corrected "
                                   "whole): 0 none, 1 whole as in the bulk", min=0.0, max=1.0),
    "free_surface_pressure": Spec("str", "Dirichlet value on free-surface particles: zero "
                                  "(the paper, p = 0 at the particle) or extrapolated (p = 0 "
                                  "dx/2 outward, where the water ends: rho0 g dx/2 under a "
                                  "level surface; dry walls under surface fluid extend it "
                                  "hydrostatically; docs/pressure_field.md)",
                                  choices=["zero", "extrapolated"]),
    "negative_pressure": Spec("str", "after the solve: keep a negative pressure, or clip it "
                              "to 0 (water holds no tension)", choices=["keep", "clip"]),
    "pressure_gradient": Spec("str", "pressure gradient form",
                              choices=["symmetric", "corrected", "hybrid"]),
    "position_update": Spec("str", "eq. 19 trapezoid or the projected positions",
                            choices=["trapezoid", "projected"]),
    "nu": Spec("float", "kinematic viscosity [m^2/s]", min=0.0, max=1.0),
    "turbulence": Spec("str", "sub-particle-scale turbulence: none (the paper) or smagorinsky "
                       "(nu_t = (Cs dx)^2 |S| added to nu; Lo & Shao 2002)",
                       choices=["none", "smagorinsky"]),
    "smagorinsky_cs": Spec("float", "Smagorinsky constant Cs of turbulence: smagorinsky",
                           min=0.0, max=1.0),
    "wall_shear": Spec("str", "shear at walls: no_slip (the paper: the laminar viscosity "
                       "against walls at rest) or log_law (a wall function: the turbulent "
                       "shear of the law of the wall)", choices=["no_slip", "log_law"]),
    "wall_roughness": Spec("float", "equivalent sand roughness ks [m] of wall_shear: log_law; "
                           "0: hydraulically smooth", min=0.0, max=0.1),
    "t_end": Spec("float", "simulated time [s]", min=0.0, max=1e4, exclusive_min=True),
    "output_interval": Spec("float", "simulated time between snapshots [s]", min=0.0,
                            max=1e4, exclusive_min=True),
    "gauge_interval": Spec("float", "simulated time between gauge samples [s]", min=0.0,
                           max=1e4, exclusive_min=True),
    "log_every": Spec("int", "write log.csv every n steps", min=1, max=1000000),
    "precision": Spec("str", "floating point precision of the state and solve",
                      choices=["f64", "f32"]),
    "n_dummy": Spec("int", "dummy rows outside each wall row", min=1, max=4),
    "wall_contact": Spec("float", "wall contact distance in dx: a particle nearer a wall "
                         "particle loses its closing velocity (0 disables)", min=0.0, max=1.0),
    "fluid_contact": Spec("float", "fluid contact distance in dx: two fluid particles that the "
                          "predictor would bring nearer lose their closing velocity (an "
                          "inelastic collision, momentum kept; kernels/contact.py); 0 disables",
                          min=0.0, max=1.0),
    "fluid_contact_pairs": Spec("str", "the pairs the fluid contact acts on: all, surface (at "
                                "least one of the two free surface at the last step's "
                                "classification) or surface_both (both)",
                                choices=["all", "surface", "surface_both"]),
    "position_correction_limit": Spec("float", "density_error_correction position: the "
                                      "largest displacement the error's solve gives a particle "
                                      "in one step, in dx (0: no limit)", min=0.0, max=1.0),
    "wall_hydrostatic_flux": Spec("bool", "give each wet wall particle (with its dummies) the "
                                  "flux the hydrostatic pressure carries along the wall strip, "
                                  "so that the wall strip is in hydrostatic balance without a "
                                  "compression of its own (docs/pressure_field.md)"),
    "corrected_gradient_walls": Spec("str", "the kernel-corrected pressure gradient (free-surface "
                                     "particles) sums all wall and dummy particles, or only those "
                                     "of wet walls (a dry wall's p = 0 above the waterline is not "
                                     "the pressure's linear extension)", choices=["all", "wet"]),
    "symmetric_gradient_reference": Spec(
        "str", "the symmetric pressure gradient (eq. 7) where the free surface cuts a "
        "particle's support: zero (the paper: it implies p = 0 at the surface particles' "
        "centres) or surface (the surface particles' Dirichlet value taken out of p_i, so that "
        "free_surface_pressure extrapolated does not push the rows under the surface up; "
        "the same as zero with free_surface_pressure zero; docs/pressure_field.md)",
        choices=["zero", "surface"]),
    "free_surface_mirror": Spec("bool", "a PPE row next to the free surface gains, for each "
                                "surface neighbour j within h, the point beyond it (2 r_j - r_i) "
                                "at the linear extension 2 p_j - p_i: the Laplacian's support "
                                "that the surface cuts (docs/pressure_field.md)"),
    "ppe_surface_density": Spec("str", "the density of a free-surface particle in the PPE's "
                                "coefficients 8/(rho_i + rho_j)^2: its summation density "
                                "(the paper) or the reference density rho0 (its summation "
                                "density is low because the surface cuts its support)",
                                choices=["summation", "reference"]),
    "free_surface_velocity": Spec("str", "a free-surface particle's velocity after the "
                                  "corrector: its own (the paper), or bulk: the kernel average "
                                  "of its fluid neighbours' that are not free surface (the "
                                  "velocity extrapolated across the surface; docs/pressure_field.md)",
                                  choices=["own", "bulk"]),
    "surface_pressure_gradient": Spec("str", "the pressure gradient a free-surface particle "
                                      "takes: full (the paper) or normal: only its component "
                                      "along the surface normal n = -grad C/|grad C| (p = 0 "
                                      "along a free surface has no tangential gradient; "
                                      "docs/pressure_field.md)", choices=["full", "normal"]),
    "cg_preconditioner": Spec("str", "CG preconditioner: jacobi (1/diagonal), multigrid "
                              "(aggregation V-cycle on the background cells) or none",
                              choices=["jacobi", "multigrid", "none"]),
    "ppe_operator": Spec("str", "the PPE's matrix-vector product in CG: stored (each row's "
                         "coefficients kept from the assembly) or matrix_free (recomputed from "
                         "the positions in every product)", choices=["stored", "matrix_free"]),
    "shifting": Spec("float", "particle shifting coefficient A (D = A h |u| dt); 0 disables",
                     min=0.0, max=10.0),
    "max_neighbours": Spec("int", "neighbour list capacity per particle", min=16, max=512),
    "particle_sort_interval": Spec("int", "steps between refills of the fluid's memory order "
                                   "in the Z order of the neighbour cells (locality: the "
                                   "same physics, faster pair loops and CG products on large "
                                   "or mixed flows); 0 keeps the scene's order", min=0,
                                   max=10 ** 9),
    "fixed_dt_check": Spec("str", "a fixed dt above the stability limit (eq. 20 at Courant "
                           "0.5, force criterion): cut it to the limit, or stop the run",
                           choices=["cut", "stop"]),
    "checkpoint_wall_s": Spec("float", "wall-clock seconds between checkpoints (also written "
                              "at the end and on SIGINT/SIGTERM)", min=1.0, max=1e6),
    "perturbation": Spec("float", "random displacement of the fluid particles at the start, "
                         "in dx (normal, sd): runs that differ only at round-off level "
                         "(isph validate, sweep repeats); 0: none", min=0.0, max=0.01),
    "seed": Spec("int", "seed of the perturbation's random numbers", min=0, max=2 ** 31 - 1),
    "pressure_probes": Spec("points", "points {name: [x, y]} whose pressure (a Shepard "
                            "average of the fluid within 2h) is written to pressures.csv "
                            "every gauge_interval"),
    "pressure_colour": Spec("str", "pressure colours of reports, the GUI and frames: "
                            "symmetric (a fixed scale -P..P, tension in blue) or percentile "
                            "(the 1st..99th percentile of each frame)",
                            choices=["symmetric", "percentile"]),
    "pressure_colour_max": Spec("float", "P of the symmetric pressure colours [Pa]; null: "
                                "rho0 g H of the scene's deepest water", min=0.0,
                                exclusive_min=True, nullable=True),
    "checkpoint_interval": Spec("float", "simulated seconds between checkpoints; null: by "
                                "wall clock only", min=0.0, max=1e4, exclusive_min=True,
                                nullable=True),
}

ENGINE_DEFAULTS = {
    "dx": 0.01, "h_over_dx": 1.2, "dt": None, "courant": 0.1, "viscous_coef": 0.1,
    "dt_max": 0.002, "surface_coef": 0.02, "cg_tol": 1e-4, "cg_max_iter": 2000, "error_cg_tol": 0.0, "beta": 0.97,
    "fs_position_divergence": None, "density_relaxation": 1.0, "pressure_gradient": "hybrid",
    "ppe_source": "density", "near_surface_expansion": 0.0, "density_error_correction": "velocity", "free_surface_pressure": "zero", "negative_pressure": "keep",
    "position_update": "trapezoid", "nu": 1.0e-6,
    "turbulence": "none", "smagorinsky_cs": 0.12, "wall_shear": "no_slip", "wall_roughness": 0.0, "t_end": 1.0, "output_interval": 0.1,
    "gauge_interval": 0.01, "log_every": 1, "precision": "f64", "n_dummy": 2,
    "max_neighbours": 64, "particle_sort_interval": 0, "wall_contact": 0.75, "fluid_contact": 0.0, "fluid_contact_pairs": "all", "position_correction_limit": 0.1, "wall_hydrostatic_flux": False, "corrected_gradient_walls": "all", "symmetric_gradient_reference": "surface", "free_surface_mirror": False, "ppe_surface_density": "summation", "free_surface_velocity": "own", "surface_pressure_gradient": "full", "cg_preconditioner": "multigrid", "ppe_operator": "stored",
    "shifting": 0.0, "checkpoint_wall_s": 300.0, "fixed_dt_check": "cut", "checkpoint_interval": None,
    "pressure_probes": {}, "pressure_colour": "symmetric", "pressure_colour_max": None,
    "perturbation": 0.0, "seed": 0,
}

# the SolverParams fields the engine settings map to
SOLVER_KEYS = ["h_over_dx", "dt", "courant", "viscous_coef", "dt_max", "surface_coef", "cg_tol", "cg_max_iter",
               "error_cg_tol", "beta", "fs_position_divergence", "density_relaxation", "ppe_source", "near_surface_expansion", "density_error_correction",
               "free_surface_pressure", "negative_pressure", "pressure_gradient",
               "position_update", "nu", "turbulence", "smagorinsky_cs", "wall_shear", "wall_roughness", "precision", "max_neighbours", "particle_sort_interval", "wall_contact", "fluid_contact", "fluid_contact_pairs",
               "position_correction_limit", "wall_hydrostatic_flux", "corrected_gradient_walls", "symmetric_gradient_reference", "free_surface_mirror", "ppe_surface_density", "free_surface_velocity",
               "surface_pressure_gradient", "cg_preconditioner", "ppe_operator", "shifting", "fixed_dt_check"]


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
        out = dict(ENGINE_SETTINGS)
        out.update(self.settings)
        return out

    def defaults(self) -> dict:
        d = dict(ENGINE_DEFAULTS)
        if self.defaults_file:
            with open(self.defaults_file) as f:
                d.update(yaml.safe_load(f) or {})
        d.update(self.default_settings)
        return d

    def resolve(self, *overrides: dict) -> dict:
        """Defaults, then each override in turn; every key checked against the spec."""
        spec = self.spec()
        s = self.defaults()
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

