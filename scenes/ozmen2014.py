"""Dam break onto a dry bed over a symmetric triangular hump, open downstream end
(Ozmen-Cagatay, Kocaman & Guzel 2014; Case A of the source paper, docs/method.md).

Geometry (x from the gate, which stands at x = 0 and vanishes at t = 0; y up from the flat
bed): a reservoir of water h0 deep from x = -reservoir_length to 0, a dry channel beyond it,
a symmetric triangular hump of base hump_base and height hump_height from x = hump_start,
and the channel end at x = channel_length - reservoir_length (the channel length includes
the reservoir: 8.9 m - 4.65 m = 4.25 m downstream of the gate).  The solid boundary is one
polyline: the left wall from its top down to the bed, the bed, the hump, the bed again to
the channel end.  The end is open: there is no end wall, and fluid particles that pass
x = channel end leave the computation for good (ParticleSet.outlet_x; the solver counts them
in removed_total, log.csv in `removed`).

Water level h (profiles.csv, gauges.csv, the tables): the elevation of the free surface
above the flat bed y = 0 -- not the depth above the hump -- as app.gauges defines it (the
highest y where the SPH matter fraction of fluid, wall and dummy particles falls through
0.5; where no water lies over the bed it is the bed elevation itself).  Over the hump the
depth is h - bed(x); the figures draw the hump under the surface.  This is the quantity of
the paper's Figs. 5-6 and Tables 1-2, h/h0 against x/h0 and against T = t sqrt(g/h0).

Validation: the paper's Table 1 (profiles, eight (T, x/h0) points) and Table 2 (gauges
P1..P6 at x/h0 = -0.6, 0.6, 3, 6, 7, 8, one T each) list the measured h/h0 and the paper's
ISPH value; metrics() puts this run's value beside them with the error of eq. 22,
|X_computed - X_experimental| / X_experimental x 100, for the paper (recomputed from its
tabulated values; the printed errors are kept beside) and for this run, and the means of
both over the points whose time the run reached.  A Table 1 value is read from the profile
written at that T (profiles.csv, linear in x between the profile's points, which lie every dx
on the fluid lattice's columns); a Table 2 value from gauges.csv, linear in time.
report() writes report.md with both tables, the eight profiles, the six gauge histories and
the pressure field nearest t = 4.74 s (T = 29.69); missing times read "not reached".
probes.csv holds the front (the third-farthest fluid particle's x plus dx/2) and the number
of fluid particles still in the channel.

Free surface: the scene uses the paper's rule alone, rho* < beta rho0
(fs_position_divergence: null in ozmen2014.yaml).  With the engine's extra div-r test the
thin tongue running over the dry bed is all free surface, and coarse runs (dx = 0.02-0.03)
throw particles off at 5-15 m/s and stop (a particle leaves the domain) at t = 0.5-1.2 s.

At dx = 0.014 the particle counts are the paper's: 5,976 fluid (332 x 18); wall rows of 22
(left wall), 440 (bed before the hump, 6.15 m; paper 439) and 73 (hump; paper 72); the bed
after the hump has 125 particles to the open end at 4.25 m (the paper's 204 include the end
wall that it moved back).
"""
from __future__ import annotations

import math
import os

import numpy as np

from kernels.particles import FLUID
from scenes.base import Scene, SettingError, Spec, read_csv_table
from scenes.geometry import assemble, bed_profile, fluid_block, triangular_hump, \
    wall_with_dummies

G = 9.81

# Table 1 of the paper (profiles; the point of largest error at each time):
# (T, x/h0, h/h0 experiment, h/h0 paper's ISPH, error % as printed)
TABLE1 = [
    (15.16, 7.62, 0.619, 0.640, 3.39),
    (17.54, 12.31, 0.163, 0.190, 14.21),
    (20.67, 6.13, 0.507, 0.558, 10.06),
    (23.05, 6.73, 0.790, 0.838, 6.07),
    (29.69, 3.49, 0.610, 0.541, 11.31),
    (35.83, 1.41, 0.520, 0.580, 11.54),
    (41.84, 9.32, 0.325, 0.290, 10.77),
    (49.99, 0.75, 0.574, 0.540, 5.92),
]
# Table 2 of the paper (gauges; the time of largest error at each gauge):
# (gauge, T, h/h0 experiment, h/h0 paper's ISPH, error % as printed)
TABLE2 = [
    ("P1", 41.10, 0.451, 0.520, 15.30),
    ("P2", 40.00, 0.632, 0.560, 11.40),
    ("P3", 33.61, 0.679, 0.599, 11.70),
    ("P4", 23.11, 0.819, 0.729, 12.34),
    ("P5", 18.31, 0.700, 0.767, 12.42),
    ("P6", 29.80, 0.609, 0.680, 11.66),
]
GAUGE_X_OVER_H0 = {"P1": -0.6, "P2": 0.6, "P3": 3.0, "P4": 6.0, "P5": 7.0, "P6": 8.0}
PROFILE_T = [15.16, 17.54, 20.67, 23.05, 29.69, 35.83, 41.84, 49.99]
PRESSURE_T = 29.69          # the paper's pressure field figure, t = 4.74 s
PAPER_MEANS = {"table1": 9.24, "table2": 12.42}   # as printed in the paper


def eq22(computed, experiment):
    """Relative error of eq. 22, in percent."""
    return abs(computed - experiment) / experiment * 100.0


def nearest_crossing(s, h, s0, target):
    """The shift ds such that the curve h(s) takes the value `target` at s0 + ds, the
    nearest such s to s0 (linear between samples); None if h never takes it.

    A diagnostic beside eq. 22, not a replacement: most of the paper's 14 points lie on a
    moving bore front, where h jumps by half its value within a few centimetres (a few
    hundredths of a second), so a small lag in a front's position reads as a large error.
    The shift says how far (in x along a profile, in t along a gauge history) this run is
    from having the measured value: a front that is 0.1 h0 late has a shift of 0.1."""
    s = np.asarray(s, dtype=float)
    d = np.asarray(h, dtype=float) - target
    if len(s) == 0:
        return None
    hits = list(s[d == 0.0])
    k = np.nonzero(d[:-1] * d[1:] < 0.0)[0]
    hits += list(s[k] + (s[k + 1] - s[k]) * d[k] / (d[k] - d[k + 1]))
    if not hits:
        return None
    hits = np.asarray(hits)
    return float(hits[np.argmin(np.abs(hits - s0))] - s0)


def _finish_panels(fig, axes, xlabel, title, out, fname):
    """Axis labels (h / h0 on the left column), one legend, the title; saved, name returned."""
    for ax in axes[-1]:
        ax.set_xlabel(xlabel)
    for ax in axes[:, 0]:
        ax.set_ylabel("h / h0")
    axes[0, 0].legend(fontsize=8, loc="upper right")
    fig.suptitle(title)
    return out.save_figure(fig, fname)


class Ozmen2014(Scene):
    name = "ozmen2014"
    defaults_file = os.path.join(os.path.dirname(__file__), "ozmen2014.yaml")
    description = ("dam break onto a dry bed over a triangular hump, open end "
                   "(Ozmen-Cagatay et al. 2014)")
    settings = {
        "reservoir_length": Spec("float", "reservoir length upstream of the gate [m]",
                                 min=0.0, max=1000.0, exclusive_min=True),
        "h0": Spec("float", "initial reservoir depth [m]", min=0.0, max=100.0,
                   exclusive_min=True),
        "channel_length": Spec("float", "whole channel length, reservoir included [m]",
                               min=0.0, max=10000.0, exclusive_min=True),
        "wall_height": Spec("float", "height of the left wall [m]", min=0.0, max=100.0,
                            exclusive_min=True),
        "hump_start": Spec("float", "upstream toe of the hump, downstream of the gate [m]",
                           min=0.0, max=10000.0),
        "hump_base": Spec("float", "hump base length [m]", min=0.0, max=10000.0,
                          exclusive_min=True),
        "hump_height": Spec("float", "hump crest height [m]", min=0.0, max=100.0),
        "profile_T_extra": Spec("floats", "extra profile times T = t sqrt(g/h0)", min=0.0),
    }

    # ---------------------------------------------------------------- settings
    @staticmethod
    def channel_end(s):
        return s["channel_length"] - s["reservoir_length"]

    def check(self, s):
        L, Lc, h0, Hw, dx = (s["reservoir_length"], s["channel_length"], s["h0"],
                             s["wall_height"], s["dx"])
        if L >= Lc:
            raise SettingError(f"setting 'reservoir_length' = {L} must be shorter than "
                               f"'channel_length' = {Lc} (allowed: (0, {Lc}))")
        if h0 >= Hw:
            raise SettingError(f"setting 'h0' = {h0} must be below 'wall_height' = {Hw} "
                               f"(allowed: (0, {Hw}))")
        if s["hump_height"] >= Hw:
            raise SettingError(f"setting 'hump_height' = {s['hump_height']} must be lower "
                               f"than 'wall_height' = {Hw} (allowed: [0, {Hw}))")
        end = self.channel_end(s)
        last = end - 2 * dx
        if s["hump_start"] + s["hump_base"] > last:
            raise SettingError(
                f"setting 'hump_start' + 'hump_base' = {s['hump_start'] + s['hump_base']:g}: "
                f"the hump must lie inside the channel, ending at least 2 dx before its end "
                f"at x = {end:g} m (allowed: hump_start in [0, {last - s['hump_base']:g}] "
                f"for hump_base = {s['hump_base']:g})")
        dx_max = min(h0 / 4.0, s["hump_base"] / 8.0, L / 4.0)
        if dx > dx_max:
            raise SettingError(f"setting 'dx' = {dx} is too coarse: at least 4 particles "
                               f"across h0 and the reservoir and 8 along the hump "
                               f"(allowed: (0, {dx_max:g}])")
        for g, xg in self.gauges(s).items():
            if not -L < xg < end:
                raise SettingError(f"setting 'h0' = {h0}: gauge {g} at x = {xg:g} m "
                                   f"(x/h0 = {GAUGE_X_OVER_H0[g]:g}) lies outside the "
                                   f"channel (allowed: x in ({-L:g}, {end:g}))")

    # ---------------------------------------------------------------- geometry
    def hump_vertices(self, s):
        return triangular_hump(s["hump_start"], s["hump_base"], s["hump_height"])

    def boundary(self, s):
        """The solid boundary polyline, fluid on its left: top of the left wall, its foot,
        the bed to the hump's toe, the crest, the downstream toe, the bed to the end."""
        L, Hw = s["reservoir_length"], s["wall_height"]
        return np.vstack([[[-L, Hw], [-L, 0.0]], self.hump_vertices(s),
                          [[self.channel_end(s), 0.0]]])

    def domain(self, s):
        m = (s["n_dummy"] + 3) * s["dx"]
        return (-s["reservoir_length"] - m, self.channel_end(s) + m, -m,
                2.0 * s["wall_height"] + m)

    def create_particles(self, s):
        dx = s["dx"]
        fluid = fluid_block(-s["reservoir_length"], 0.0, 0.0, s["h0"], dx)
        b = self.boundary(s)
        walls = wall_with_dummies(b, dx, s["n_dummy"])
        return assemble(fluid, [walls], dx, domain=self.domain(s),
                        outlet_x=self.channel_end(s), outlines=[b])

    # ---------------------------------------------------------------- hooks
    def gauges(self, s):
        return {g: r * s["h0"] for g, r in GAUGE_X_OVER_H0.items()}

    def bed_elevation(self, s, x):
        return bed_profile(self.hump_vertices(s), np.asarray(x, dtype=float))

    def gravity_scale(self, s):
        return s["h0"]

    def t_of_T(self, s, T):
        return float(T) / math.sqrt(G / s["h0"])

    def T_of_t(self, s, t):
        return float(t) * math.sqrt(G / s["h0"])

    def probes(self, s, state):
        f = (state["kind"] == FLUID) & (state["alive"] == 1)
        x = state["x"][f, 0]
        front = np.sort(x)[-3] + 0.5 * s["dx"] if len(x) >= 3 else np.nan
        return {"front": float(front), "n_fluid_alive": int(f.sum())}

    def profile_times(self, s):
        Ts = sorted(set(PROFILE_T) | set(s.get("profile_T_extra") or []))
        return [t for t in (self.t_of_T(s, T) for T in Ts) if t <= s["t_end"] + 1e-12]

    def profile_x(self, s):
        """Every dx at the fluid lattice's columns, -reservoir_length + dx/2 to the channel
        end (a line on the left wall itself would read the wall's matter as water)."""
        dx = s["dx"]
        return np.arange(-s["reservoir_length"] + 0.5 * dx, self.channel_end(s) + 1e-9, dx)

    def profile_row(self, s, t, x, h):
        h0 = s["h0"]
        return {"T": self.T_of_t(s, t), "t": t, "x": x, "x_over_h0": x / h0, "h": h,
                "h_over_h0": h / h0}

    # ---------------------------------------------------------------- validation
    def _profiles(self, run):
        """{recorded t: (x, h)} from profiles.csv, x sorted."""
        path = os.path.join(run.dir, "profiles.csv")
        if not os.path.exists(path):
            return {}
        d = read_csv_table(path)
        if "t" not in d or len(d["t"]) == 0:
            return {}
        out = {}
        for t in np.unique(d["t"]):
            m = d["t"] == t
            o = np.argsort(d["x"][m])
            out[float(t)] = (d["x"][m][o], d["h"][m][o])
        return out

    def _profile_at(self, s, profiles, T):
        """(recorded t, x, h) of the profile written for time T, or None if not reached."""
        t = self.t_of_T(s, T)
        if not profiles:
            return None
        ts = np.array(sorted(profiles))
        k = int(np.argmin(np.abs(ts - t)))
        # the runner writes a profile at the first step at or after its time
        if ts[k] < t - 1e-9 or ts[k] - t > max(0.05, 5 * s["dt_max"]):
            return None
        x, h = profiles[float(ts[k])]
        return float(ts[k]), x, h

    def comparison(self, s, run):
        """Rows of Tables 1 and 2 with this run's values (None where not reached)."""
        h0 = s["h0"]
        profiles = self._profiles(run)
        t1 = []
        for T, xr, hexp, hpap, printed in TABLE1:
            row = {"T": T, "t": self.t_of_T(s, T), "x_over_h0": xr, "h_exp": hexp,
                   "h_paper": hpap, "err_paper": eq22(hpap, hexp), "err_paper_printed": printed,
                   "h_run": None, "err_run": None, "shift_x_over_h0": None}
            got = self._profile_at(s, profiles, T)
            if got is not None:
                _, x, h = got
                hr = float(np.interp(xr * h0, x, h)) / h0
                row.update(h_run=hr, err_run=eq22(hr, hexp),
                           shift_x_over_h0=nearest_crossing(x / h0, h / h0, xr, hexp))
            t1.append(row)
        t2 = []
        g = run.gauges
        for name, T, hexp, hpap, printed in TABLE2:
            t = self.t_of_T(s, T)
            row = {"gauge": name, "x_over_h0": GAUGE_X_OVER_H0[name], "T": T, "t": t,
                   "h_exp": hexp, "h_paper": hpap, "err_paper": eq22(hpap, hexp),
                   "err_paper_printed": printed, "h_run": None, "err_run": None,
                   "shift_T": None}
            if g is not None and name in g and len(g["t"]) and g["t"][-1] >= t - 1e-9:
                hr = float(np.interp(t, g["t"], g[name])) / h0
                row.update(h_run=hr, err_run=eq22(hr, hexp),
                           shift_T=nearest_crossing(np.asarray(g["t"]) * math.sqrt(G / h0),
                                                    np.asarray(g[name]) / h0, T, hexp))
            t2.append(row)
        return t1, t2

    def experiment_overlay(self, s):
        """Table 1's points at (x, h) from T - 1.5 to T + 0.5 (about 0.24 s before and 0.08 s
        after), and Table 2's measured level as each gauge's record."""
        h0 = s["h0"]
        pts = [(self.t_of_T(s, T - 1.5), self.t_of_T(s, T + 0.5), xr * h0, hexp * h0,
                f"T = {T:g}") for T, xr, hexp, _, _ in TABLE1]
        rec = {name: (np.array([self.t_of_T(s, T)]), np.array([hexp * h0]))
               for name, T, hexp, _, _ in TABLE2}
        return {"points": pts, "records": rec}

    def metrics(self, s, run):
        t1, t2 = self.comparison(s, run)
        out = {}
        for key, rows in (("table1", t1), ("table2", t2)):
            done = [r for r in rows if r["h_run"] is not None]
            out[key] = done
            out[f"{key}_n_reached"] = len(done)
            out[f"{key}_mean_err_run"] = (float(np.mean([r["err_run"] for r in done]))
                                          if done else None)
            out[f"{key}_mean_err_paper"] = (float(np.mean([r["err_paper"] for r in done]))
                                            if done else None)
            out[f"{key}_mean_err_paper_printed"] = PAPER_MEANS[key]
        pr = run.probes
        if pr is not None and "front" in pr and len(pr["front"]):
            out["front_final"] = float(pr["front"][-1])
        return out

    # ---------------------------------------------------------------- report
    def report(self, s, run, out):
        """report.md, profiles.png, gauges.png, pressure_T29.69.png through `out` (the
        app's report context: out.plt, out.save_figure, out.write_text)."""
        plt = out.plt

        h0 = s["h0"]
        t1, t2 = self.comparison(s, run)
        files = []
        t_run = float(run.log["t"][-1]) if run.log and len(run.log.get("t", [])) else 0.0
        hump = self.hump_vertices(s)
        end = self.channel_end(s)
        xb = np.array([-s["reservoir_length"], hump[0, 0], hump[1, 0], hump[2, 0], end])
        yb = self.bed_elevation(s, xb)

        # --- profiles: eight panels
        prof = {}
        path = os.path.join(run.dir, "profiles.csv")
        if os.path.exists(path):
            d = read_csv_table(path)
            if len(d.get("t", [])):
                for t in np.unique(d["t"]):
                    m = d["t"] == t
                    o = np.argsort(d["x"][m])
                    prof[float(t)] = (d["x"][m][o], d["h"][m][o])
        fig, axes = plt.subplots(4, 2, figsize=(13, 12), sharex=True, sharey=True)
        for ax, row in zip(axes.ravel(), t1):
            ax.fill_between(xb / h0, yb / h0, -0.05, color="0.75", lw=0)
            ax.plot(xb / h0, yb / h0, "k-", lw=0.8)
            got = self._profile_at(s, prof, row["T"])
            if got is not None:
                tr, x, h = got
                ax.plot(x / h0, h / h0, "b-", lw=1.2, label=f"this run (t = {tr:.3f} s)")
            else:
                ax.text(0.5, 0.55, "not reached", transform=ax.transAxes, ha="center",
                        fontsize=12, color="0.4")
            ax.plot([row["x_over_h0"]], [row["h_exp"]], "ro", label="experiment (Table 1)")
            ax.plot([row["x_over_h0"]], [row["h_paper"]], "gs", mfc="none",
                    label="paper's ISPH (Table 1)")
            ax.set_title(f"T = {row['T']:.2f} (t = {row['t']:.2f} s)")
            ax.set_ylim(-0.05, 1.1)
            ax.grid(alpha=0.3)
        files.append(_finish_panels(fig, axes, "x / h0", f"{self.name}: free-surface profiles "
                                    f"(dx = {s['dx']:g} m)", out, "profiles.png"))

        # --- gauges: six panels
        g = run.gauges
        fig, axes = plt.subplots(3, 2, figsize=(13, 10), sharex=True, sharey=True)
        Tmax = self.T_of_t(s, s["t_end"])
        for ax, row in zip(axes.ravel(), t2):
            name = row["gauge"]
            bed = float(self.bed_elevation(s, row["x_over_h0"] * h0)) / h0
            ax.axhline(bed, color="0.5", ls="--", lw=0.8, label="bed")
            if g is not None and name in g and len(g["t"]):
                ax.plot(np.asarray(g["t"]) * math.sqrt(G / h0), g[name] / h0, "b-", lw=1.0,
                        label="this run")
            if row["h_run"] is None:
                ax.text(0.5, 0.85, f"T = {row['T']:.2f} not reached", transform=ax.transAxes,
                        ha="center", fontsize=10, color="0.4")
            ax.plot([row["T"]], [row["h_exp"]], "ro", label="experiment (Table 2)")
            ax.plot([row["T"]], [row["h_paper"]], "gs", mfc="none", label="paper's ISPH")
            ax.set_title(f"{name}: x/h0 = {row['x_over_h0']:g}")
            ax.set_xlim(0, max(Tmax, 45.0))
            ax.set_ylim(-0.05, 1.1)
            ax.grid(alpha=0.3)
        files.append(_finish_panels(fig, axes, "T = t sqrt(g/h0)", f"{self.name}: gauge "
                                    f"histories (dx = {s['dx']:g} m)", out, "gauges.png"))

        # --- pressure field at T = 29.69 (t = 4.74 s)
        t_p = self.t_of_T(s, PRESSURE_T)
        snap, snap_t = None, None
        snaps = run.snapshot_files()
        if snaps:
            ts = np.array([float(np.load(f)["t"]) for f in snaps])
            k = int(np.argmin(np.abs(ts - t_p)))
            if abs(ts[k] - t_p) <= max(s["output_interval"], 0.05):
                snap, snap_t = snaps[k], float(ts[k])
        pressure_note = f"t = {t_p:.2f} s (T = {PRESSURE_T}) not reached"
        if snap is not None:
            st = run.load_snapshot(snap)
            kind, alive = st["kind"], st["alive"] == 1
            fl = (kind == FLUID) & alive
            fig, axes = plt.subplots(2, 1, figsize=(14, 7))
            # a fixed symmetric scale (pressure_colour, default -rho0 g h0 .. rho0 g h0) on a
            # diverging map shows tension in blue; "percentile": 0 .. the 99th percentile
            rng = self.pressure_colour_range(s)
            if rng is None:
                vmax = max(float(np.percentile(st["p"][fl], 99)) if fl.any() else 1.0, 1.0)
                rng, cmap = (0.0, vmax), "viridis"
            else:
                cmap = "RdBu_r"
            b = self.boundary(s)
            for ax, (xl, yl) in zip(axes, [((-s["reservoir_length"] - 0.1, end + 0.1),
                                             (-0.05, s["wall_height"] + 0.05)),
                                            ((hump[0, 0] - 1.0, end + 0.05),
                                             (-0.05, s["wall_height"] + 0.02))]):
                ax.scatter(st["x"][kind == 2, 0], st["x"][kind == 2, 1], s=1, c="0.8", lw=0)
                ax.scatter(st["x"][kind == 1, 0], st["x"][kind == 1, 1], s=2, c="0.4", lw=0)
                sc = ax.scatter(st["x"][fl, 0], st["x"][fl, 1], s=3, c=st["p"][fl],
                                cmap=cmap, vmin=rng[0], vmax=rng[1], lw=0)
                ax.plot(b[:, 0], b[:, 1], "k-", lw=0.6)
                ax.set_xlim(*xl)
                ax.set_ylim(*yl)
                ax.set_xlabel("x [m]")
                ax.set_ylabel("y [m]")
                cb = fig.colorbar(sc, ax=ax, extend="both")
                cb.set_label("pressure [Pa]")
            axes[0].set_title(f"{self.name}: pressure at t = {snap_t:.3f} s "
                              f"(T = {self.T_of_t(s, snap_t):.2f}); the paper's figure is at "
                              f"t = {t_p:.2f} s (vertical scale exaggerated)")
            axes[1].set_title("zoom on the hump")
            fig.tight_layout()
            out.save_figure(fig, "pressure_T29.69.png")
            files.append("pressure_T29.69.png")
            pressure_note = None

        # --- report.md
        def f3(v):
            return "not reached" if v is None else f"{v:.3f}"

        def f2(v):
            return "not reached" if v is None else f"{v:.2f}"

        def fshift(h_run, v):
            if h_run is None:
                return "not reached"
            return "never" if v is None else f"{v:+.2f}"

        def means(rows):
            done = [r for r in rows if r["h_run"] is not None]
            if not done:
                return None, None, 0
            return (float(np.mean([r["err_paper"] for r in done])),
                    float(np.mean([r["err_run"] for r in done])), len(done))

        removed = run.log.get("removed") if run.log else None
        n_removed = int(removed[-1]) if removed is not None and len(removed) else 0
        L = ["# Dam break over a triangular hump, open end (Ozmen-Cagatay et al. 2014)", "",
             f"Scene `{self.name}`, dx = {s['dx']:g} m, h = {s['h_over_dx']:g} dx, "
             f"beta = {s['beta']:g}; simulated to t = {t_run:.3f} s "
             f"(T = {self.T_of_t(s, t_run):.2f}) of t_end = {s['t_end']:g} s; "
             f"{n_removed} fluid particles left through the open end.", "",
             "h is the free-surface elevation above the flat bed (y = 0), also over the hump; "
             "T = t sqrt(g/h0); errors by eq. 22, |X_computed - X_exp| / X_exp x 100. "
             "The paper's error is recomputed from its tabulated values; the value the paper "
             "prints is in the last column (rows where they differ are the paper's own "
             "arithmetic or garbled digits of the source text).", "",
             "The last column of each table is a diagnostic, not part of eq. 22: the shift "
             "(in x/h0 along this run's profile at that T, in T along its gauge history) to "
             "the nearest place where this run has the measured h; most points lie on a "
             "moving bore front, where a small lag of the front is a large error in h.", "",
             "## Table 1: free-surface profiles", "",
             "| point | experiment h/h0 | paper's ISPH | this run | error of the paper % "
             "| error of this run % | printed in the paper % | this run has it at x/h0 + |",
             "|---|---|---|---|---|---|---|---|"]
        for r in t1:
            L.append(f"| T = {r['T']:.2f}, x/h0 = {r['x_over_h0']:.2f} | {r['h_exp']:.3f} | "
                     f"{r['h_paper']:.3f} | {f3(r['h_run'])} | {r['err_paper']:.2f} | "
                     f"{f2(r['err_run'])} | {r['err_paper_printed']:.2f} | "
                     f"{fshift(r['h_run'], r['shift_x_over_h0'])} |")
        mp, mr, n = means(t1)
        L.append(f"| **mean** ({n} of {len(t1)} points reached) | | | | {f2(mp)} | {f2(mr)} | "
                 f"{PAPER_MEANS['table1']:.2f} (all 8) | |")
        L += ["", "![profiles](profiles.png)", "",
              "## Table 2: gauges", "",
              "| point | experiment h/h0 | paper's ISPH | this run | error of the paper % "
              "| error of this run % | printed in the paper % | this run has it at T + |",
              "|---|---|---|---|---|---|---|---|"]
        for r in t2:
            L.append(f"| {r['gauge']} (x/h0 = {r['x_over_h0']:g}), T = {r['T']:.2f} | "
                     f"{r['h_exp']:.3f} | {r['h_paper']:.3f} | {f3(r['h_run'])} | "
                     f"{r['err_paper']:.2f} | {f2(r['err_run'])} | "
                     f"{r['err_paper_printed']:.2f} | {fshift(r['h_run'], r['shift_T'])} |")
        mp, mr, n = means(t2)
        L.append(f"| **mean** ({n} of {len(t2)} points reached) | | | | {f2(mp)} | {f2(mr)} | "
                 f"{PAPER_MEANS['table2']:.2f} (all 6) | |")
        L += ["", "![gauges](gauges.png)", "", "## Pressure field", ""]
        if pressure_note:
            L.append(pressure_note + ".")
        else:
            L.append(f"Snapshot at t = {snap_t:.3f} s (the paper's figure: t = {t_p:.2f} s, "
                     f"T = {PRESSURE_T}).")
            L += ["", "![pressure](pressure_T29.69.png)"]
        L += [""] + self.pressure_probe_lines(s, run)
        out.write_text("report.md", "\n".join(L) + "\n")
        files.insert(0, "report.md")
        return files
