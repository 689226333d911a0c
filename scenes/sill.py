"""Dam break over a symmetric triangular bottom sill in a flume closed at both ends, with a pool
of water at rest downstream of the sill (the "sill test": scenes/data/sill_test_geometry.csv,
measured depths at G4, G10, G13 and G20 in scenes/data/sill_test_gauges_*.csv).  It is the
closest case with public measurements to the source paper's closed-end, wet-bed Case B
(method.md).

Geometry (x from the upstream end wall, y up, the bed at y = 0 outside the sill): one boundary
polyline from the top of the upstream end wall (0, wall_height) down to the bed, along the bed,
over the sill (toe, crest, downstream toe), along the bed to the downstream end wall and up it
(fluid on the left of the walk); a wall row and n_dummy dummy rows along it.  Both ends closed
(no outlet): the fluid particle count is constant.

Water: the reservoir fluid_block(0, gate_x, 0, reservoir_depth, dx) behind a gate that vanishes
at t = 0; the pool downstream of x_wet, the point where the downstream sill face is at
pool_level (water upstream of it on the sill face would not be connected to the pool), in the
columns x = (i + 1/2) dx: in each column particles dx apart from dx/2 above the bed along its
normal up to pool_level.  Over the flat bed these are the lattice cell centres
((i + 1/2) dx, (j + 1/2) dx) with y < pool_level; over the sill face the columns follow the face
(see pool_particles: lattice points cut by the face leave gaps next to it that read as free
surface).  Points closer than dx/2 to the boundary line or to a wall or dummy particle are
dropped.  pool_level = 0 is a dry bed.

The scene starts hydrostatic: the ParticleSet carries the pressure rho0 g (level - y) of water
at rest, level being the top of the particles' volumes (round(reservoir_depth/dx) dx in the
reservoir, pool_level_discrete() in the pool), on the fluid particles and on the wall and dummy
particles beneath each body of water (0 elsewhere).  The solver solves the pressure anew every
step; the initial field is the first solve's warm start.  The probes pool_max_speed (the whole
pool) and pool_flat_max_speed (pool particles over the flat bed) measure the rest; metrics()
reports them over the first 0.5 s and until the front reaches the sill toe.

Water at rest (settle_time, default 3 s): before t = 0 the pool is run alone (the reservoir
held out), its velocities damped by exp(-dt / 0.1 s) each step, then every velocity is set to
zero (ISPHSolver.settle).  At dx = 0.05 the pool's fastest particle over the first 0.5 s fell
from 0.43 m/s to 0.045 m/s (0.14 to 0.021 m/s over the flat bed).

Known defect (measured here): at dx = 0.05 the pool is 3 particles deep, and after the gate
opens it stirs up again long before the bore arrives, from the thin edge on the sill face
(disturbances start at x = 31.2-31.5 m): its fastest particle reaches 0.2 m/s by 1.2 s and
0.4-0.67 m/s by the time the front reaches the sill toe.  At dx = 0.025 (6 particles deep; a
16 m flume with the same sill and pool, 3 s) the pool over the flat bed stayed under
0.026 m/s until the front reached it, the thin edge on the face up to 0.2 m/s.  A flat
4-particle-deep tank at dx = 0.05 stays under 0.14 m/s.

Gauges: named G<n>, n = round(x - gate_x) (metres downstream of the gate, as the data are).
gauges.csv holds the free-surface elevation above y = 0 (app/gauges.py); metrics and the report
convert it to water depth (elevation minus the bed), the quantity measured.

Metrics (per gauge with data: G4, G10 at the sill's toe, G13 on its crest, G20): RMS
difference of depth over the measured record up to the time the run reached (the run's depth
interpolated at the data times, the data sorted by t); the arrival time of the front (first
time the depth exceeds its initial value by `arrival_threshold`, in the run and in the data);
the relative error of eq. 22,
|X_sim - X_exp| / X_exp x 100, at the measured peaks: the record's maximum and, for a gauge in
the downstream pool, the transmitted bore (the largest depth within 2 s of its arrival) and the
bore reflected from the downstream end wall (the largest depth 2 to 6 s after the arrival;
for G20 this is the record's maximum, 0.53 m at 10.87 s), and the largest eq. 22 error over all
measured points of at least 0.05 m (the paper's Table 2 measure).
"""
import math
import os

import numpy as np

from kernels.particles import DUMMY, FLUID, WALL
from scenes.base import Scene, SettingError, Spec, read_csv_data
from scenes.geometry import (assemble, bed_profile, fluid_block, remove_close,
                             triangular_hump, wall_with_dummies)

G = 9.81
RHO0 = 1000.0
# the measured depths: G4 and G20 (upstream reach, downstream pool), G10 and G13 (the sill's
# upstream toe and its crest), one digitization's two files (their headers give the source)
DATA_FILES = ("sill_test_gauges_G4_G20.csv", "sill_test_gauges_G10_G13.csv")
PRESSURE_TIMES = (3.0, 6.0, 10.0, 20.0)   # snapshots shown in the report, if reached
REST_WINDOW = 0.5                         # s: the pool's rest is measured over this start


def measured_depths():
    """{gauge name: (x, t, h)} of the measured depths, sorted by t (stable), x increasing."""
    out = {}
    for f in DATA_FILES:
        d = read_csv_data(f)
        for g in dict.fromkeys(d["gauge"]):
            m = d["gauge"] == g
            t, h = d["t_s"][m], d["h_m"][m]
            order = np.argsort(t, kind="stable")
            out[str(g)] = (float(d["x_from_upstream_wall_m"][m][0]), t[order], h[order])
    return dict(sorted(out.items(), key=lambda kv: kv[1][0]))


def point_segment_distance(p, a, b):
    """Distance from points p (N, 2) to the segment a-b."""
    ab = b - a
    s = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def polyline_distance(p, line):
    p = np.asarray(p, dtype=float).reshape(-1, 2)
    if len(p) == 0:
        return np.zeros(0)
    return np.min([point_segment_distance(p, line[k], line[k + 1])
                   for k in range(len(line) - 1)], axis=0)


def first_crossing(t, h, level):
    """First t at which h exceeds level (None if never)."""
    k = np.flatnonzero(np.asarray(h) > level)
    return float(t[k[0]]) if len(k) else None


def _num(v):
    """JSON-friendly float (None for NaN/None)."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


class Sill(Scene):
    name = "sill"
    defaults_file = os.path.join(os.path.dirname(__file__), "sill.yaml")
    description = ("dam break over a triangular sill in a flume closed at both ends, pool at "
                   "rest behind the sill (measured depths at G4, G10, G13, G20)")
    settings = {
        "flume_length": Spec("float", "flume length, end wall to end wall [m]", min=0.0,
                             max=1000.0, exclusive_min=True),
        "gate_x": Spec("float", "gate position from the upstream end wall [m]", min=0.0,
                       max=1000.0, exclusive_min=True),
        "reservoir_depth": Spec("float", "initial water depth behind the gate [m]", min=0.0,
                                max=100.0, exclusive_min=True),
        "sill_toe": Spec("float", "x of the sill's upstream toe [m]", min=0.0, max=1000.0),
        "sill_base": Spec("float", "sill base length (symmetric triangle) [m]", min=0.0,
                          max=1000.0, exclusive_min=True),
        "sill_height": Spec("float", "sill height [m]", min=0.0, max=100.0, exclusive_min=True),
        "pool_level": Spec("float", "still-water level of the pool downstream of the sill [m]; "
                           "0 for a dry bed", min=0.0, max=100.0),
        "wall_height": Spec("float", "height of the end walls [m]", min=0.0, max=100.0,
                            exclusive_min=True),
        "gauges": Spec("floats", "x of the water-level gauges [m], named G<round(x - gate_x)>",
                       min=0.0),
        "settle_time": Spec("float", "seconds the pool is relaxed to rest (damped, the "
                            "reservoir held out) before the gate opens at t = 0; 0: none",
                            min=0.0, max=100.0),
        "arrival_threshold": Spec("float", "the front arrives at a gauge when its depth exceeds "
                                  "the initial depth by this [m]", min=0.0, max=1.0,
                                  exclusive_min=True),
    }

    # ---------------------------------------------------------------- settings
    def check(self, s):
        L, xg, dx = s["flume_length"], s["gate_x"], s["dx"]
        if not xg < L:
            raise SettingError(f"setting 'gate_x' = {xg} must lie inside the flume "
                               f"(allowed: (0, flume_length = {L}))")
        toe, base = s["sill_toe"], s["sill_base"]
        if toe < xg:
            raise SettingError(f"setting 'sill_toe' = {toe} must be downstream of the gate "
                               f"(allowed: [gate_x = {xg}, flume_length - sill_base = "
                               f"{L - base:g}])")
        if toe + base > L:
            raise SettingError(f"setting 'sill_base' = {base}: the sill ({toe} to {toe + base:g})"
                               f" must end inside the flume (allowed: (0, flume_length - "
                               f"sill_toe = {L - toe:g}])")
        if s["sill_height"] >= s["wall_height"]:
            raise SettingError(f"setting 'sill_height' = {s['sill_height']} must be below "
                               f"'wall_height' = {s['wall_height']} (allowed: (0, "
                               f"{s['wall_height']}))")
        if s["pool_level"] >= s["sill_height"]:
            raise SettingError(f"setting 'pool_level' = {s['pool_level']} must be below "
                               f"'sill_height' = {s['sill_height']} (allowed: [0, "
                               f"{s['sill_height']}); 0 is a dry bed)")
        if s["reservoir_depth"] >= s["wall_height"]:
            raise SettingError(f"setting 'reservoir_depth' = {s['reservoir_depth']} must be "
                               f"below 'wall_height' = {s['wall_height']} (allowed: (0, "
                               f"{s['wall_height']}))")
        names = {}
        for x in s["gauges"]:
            if not 0.0 < x < L:
                raise SettingError(f"setting 'gauges': {x} lies outside the flume "
                                   f"(allowed: (0, flume_length = {L}))")
            n = self.gauge_name(s, x)
            if n in names:
                raise SettingError(f"setting 'gauges': {names[n]} and {x} have the same name "
                                   f"{n} (allowed: gauges whose names G<round(x - gate_x)> differ)")
            names[n] = x
        if 3 * dx > min(s["reservoir_depth"], xg):
            raise SettingError(f"setting 'dx' = {dx} is too coarse for the reservoir (allowed: "
                               f"(0, {min(s['reservoir_depth'], xg) / 3:g}], at least 3 "
                               f"particles deep and long)")
        if 2 * dx > s["sill_height"]:
            raise SettingError(f"setting 'dx' = {dx} is too coarse for the sill (allowed: "
                               f"(0, {s['sill_height'] / 2:g}], at least 2 spacings high)")

    # ---------------------------------------------------------------- geometry
    @staticmethod
    def gauge_name(s, x):
        return f"G{int(round(x - s['gate_x']))}"

    def bed_vertices(self, s):
        """Bed polyline vertices, x increasing: flat, sill toe, crest, toe, flat."""
        L = s["flume_length"]
        hump = triangular_hump(s["sill_toe"], s["sill_base"], s["sill_height"])
        v = [(0.0, 0.0)] + [tuple(p) for p in hump] + [(L, 0.0)]
        out = [v[0]]
        for p in v[1:]:
            if abs(p[0] - out[-1][0]) > 1e-12 or abs(p[1] - out[-1][1]) > 1e-12:
                out.append(p)
        return np.array(out)

    def boundary(self, s):
        """The boundary polyline: up the upstream wall's top, down, along the bed, up the
        downstream wall (fluid on the left)."""
        Hw, L = s["wall_height"], s["flume_length"]
        return np.vstack([[[0.0, Hw]], self.bed_vertices(s), [[L, Hw]]])

    def crest_x(self, s):
        return s["sill_toe"] + 0.5 * s["sill_base"]

    def wet_edge_x(self, s):
        """x where the downstream sill face is at pool_level (30.375 m by default)."""
        return self.crest_x(s) + 0.5 * s["sill_base"] * (1.0 - s["pool_level"] / s["sill_height"])

    def reservoir_count(self, s):
        """Number of reservoir particles (they come first among the fluid particles)."""
        dx = s["dx"]
        return int(round(s["gate_x"] / dx)) * int(round(s["reservoir_depth"] / dx))

    def reservoir_level(self, s):
        return int(round(s["reservoir_depth"] / s["dx"])) * s["dx"]

    def pool_columns(self, s):
        """x of the pool's particle columns: the cell centres (i + 1/2) dx downstream of
        the wet edge x_wet."""
        dx, L = s["dx"], s["flume_length"]
        x0 = self.wet_edge_x(s)
        i = np.arange(int(np.floor(x0 / dx)), int(np.ceil(L / dx)) + 1)
        xs = (i + 0.5) * dx
        return xs[(xs > x0) & (xs < L)]

    def pool_particles(self, s, boundary_particles=None):
        """Pool positions: in each column x_i, particles dx apart upwards from
        y = bed(x_i) + (dx/2) sqrt(1 + bed'(x_i)^2) (dx/2 above the bed along its normal) while
        y < pool_level.  On the flat bed these are the lattice cell centres
        ((i + 1/2) dx, (j + 1/2) dx); over the sill face the columns follow the face, so that
        the water touches the wall row at the spacing dx everywhere.  (Lattice points cut by
        the face leave gaps of up to one spacing next to it: summation densities down to
        0.58 rho0, so that water inside the pool is taken for free surface and falls.)
        Points closer than dx/2 to the boundary line or to a boundary particle are dropped."""
        dx, lvl = s["dx"], s["pool_level"]
        if lvl <= 0.0:
            return np.zeros((0, 2))
        xs = self.pool_columns(s)
        v = self.bed_vertices(s)
        k = np.clip(np.searchsorted(v[:, 0], xs) - 1, 0, len(v) - 2)   # segment of each column
        slope = (v[k + 1, 1] - v[k, 1]) / (v[k + 1, 0] - v[k, 0])
        y0 = bed_profile(v, xs) + 0.5 * dx * np.sqrt(1.0 + slope ** 2)
        n = np.maximum(np.ceil((lvl - y0) / dx - 1e-9), 0).astype(int)
        X = np.repeat(xs, n)
        Y = np.repeat(y0, n) + dx * (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n))
        pts = np.column_stack([X, Y])
        if len(pts) == 0:
            return pts
        above = pts[:, 1] > bed_profile(v, pts[:, 0])
        far = polyline_distance(pts, self.boundary(s)) >= 0.5 * dx * (1.0 - 1e-6)
        pts = pts[above & far]
        if boundary_particles is not None:
            pts = remove_close(pts, boundary_particles, 0.5 * dx)
        return pts

    def pool_level_discrete(self, s):
        """The pool's still-water level as its particles give it: the top of the flat-bed
        columns, n dx with n the number of cell centres (j + 1/2) dx below pool_level
        (0.15 m at dx = 0.025 or 0.05; 0.12 m at dx = 0.06)."""
        dx, lvl = s["dx"], s["pool_level"]
        if lvl <= 0.0:
            return 0.0
        return float(max(int(np.ceil((lvl - 0.5 * dx) / dx - 1e-9)), 0) * dx)

    def create_particles(self, s):
        dx, L, Hw = s["dx"], s["flume_length"], s["wall_height"]
        line = self.boundary(s)
        walls = wall_with_dummies(line, dx, s["n_dummy"])
        wall_xy, dummy_xy, _ = walls
        res = fluid_block(0.0, s["gate_x"], 0.0, s["reservoir_depth"], dx)
        pool = self.pool_particles(s, np.vstack([wall_xy, dummy_xy]))
        fluid = np.vstack([res, pool])
        m = (s["n_dummy"] + 2) * dx
        ps = assemble(fluid, [walls], dx, domain=(-m, L + m, -m, 2.0 * Hw + m),
                      outlines=[line])
        ps.pressure = self.hydrostatic_pressure(s, ps, len(res), len(pool))
        if len(pool) and s["settle_time"] > 0:
            ps.settle = np.zeros(ps.n, dtype=bool)
            ps.settle[len(res):len(res) + len(pool)] = True    # fluid comes first
        return ps

    def hydrostatic_pressure(self, s, ps, n_res, n_pool):
        """rho0 g (level - y) of the water at rest: on the reservoir and pool particles, and
        on the wall and dummy particles beneath each (0 where no water lies above)."""
        y, x = ps.x[:, 1], ps.x[:, 0]
        p = np.zeros(ps.n)
        h_res = self.reservoir_level(s)
        h_pool = self.pool_level_discrete(s)
        p[:n_res] = RHO0 * G * (h_res - y[:n_res])
        p[n_res:n_res + n_pool] = RHO0 * G * (h_pool - y[n_res:n_res + n_pool])
        solid = (ps.kind == WALL) | (ps.kind == DUMMY)
        under_res = solid & (x < s["gate_x"])
        p[under_res] = RHO0 * G * np.maximum(h_res - y[under_res], 0.0)
        if n_pool:
            under_pool = solid & (x > self.crest_x(s))
            p[under_pool] = RHO0 * G * np.maximum(h_pool - y[under_pool], 0.0)
        return p

    # ---------------------------------------------------------------- hooks
    def gauges(self, s):
        return {self.gauge_name(s, x): x for x in s["gauges"]}

    def bed_elevation(self, s, x):
        return bed_profile(self.bed_vertices(s), x)

    def initial_depth(self, s, x):
        """Depth of the water at rest at x (t = 0, the settings' levels)."""
        if x < s["gate_x"]:
            return s["reservoir_depth"]
        if x > self.wet_edge_x(s) and s["pool_level"] > 0:
            return max(0.0, s["pool_level"] - float(self.bed_elevation(s, x)))
        return 0.0

    def gravity_scale(self, s):
        return s["reservoir_depth"]

    def probes(self, s, state):
        """pool_max_speed: the largest speed of the pool's particles; pool_flat_max_speed: the
        same over those now above the flat bed downstream of the sill (x > the downstream
        toe); front: the x of the third-farthest reservoir particle plus dx/2."""
        n_res = self.reservoir_count(s)
        fluid = np.flatnonzero((state["kind"] == FLUID) & (state["alive"] == 1))
        pool = fluid[fluid >= n_res]
        res = fluid[fluid < n_res]
        sp = np.linalg.norm(state["v"][pool], axis=1)
        flat = state["x"][pool, 0] > s["sill_toe"] + s["sill_base"]
        xr = np.sort(state["x"][res, 0])
        front = float(xr[-3] + 0.5 * s["dx"]) if len(xr) >= 3 else float("nan")
        return {"pool_max_speed": float(sp.max()) if len(sp) else 0.0,
                "pool_flat_max_speed": float(sp[flat].max()) if flat.any() else 0.0,
                "front": front}

    # ---------------------------------------------------------------- validation
    def experiment_overlay(self, s):
        """The measured depth records of the gauges (as elevations: depth + bed), and each
        measured depth drawn at its gauge while it is due (within 0.25 s)."""
        rec, pts = {}, []
        gauges = self.gauges(s)
        for name, (x, t, h) in measured_depths().items():
            if name in gauges and abs(gauges[name] - x) < 1e-6:
                bed = float(self.bed_elevation(s, x))
                rec[name] = (t, h + bed)
                pts += [(tk - 0.25, tk + 0.25, x, hk + bed, name) for tk, hk in zip(t, h)]
        return {"points": pts, "records": rec}

    def depth_histories(self, s, run):
        """{gauge name: (t, depth)} from the run's gauges.csv."""
        if run.gauges is None or "t" not in run.gauges or len(run.gauges["t"]) == 0:
            return {}
        t = np.asarray(run.gauges["t"], dtype=float)
        out = {}
        for name, xg in self.gauges(s).items():
            if name in run.gauges:
                elev = np.asarray(run.gauges[name], dtype=float)
                out[name] = (t, elev - float(self.bed_elevation(s, xg)))
        return out

    def gauge_peaks(self, s, name, t, h, t_arr):
        """[(label, t, h)] of the measured peaks that eq. 22 is evaluated at."""
        peaks = []
        k = int(np.argmax(h))
        peaks.append(("record maximum", float(t[k]), float(h[k])))
        xg = self.gauges(s).get(name)
        if xg is not None and xg > self.wet_edge_x(s) and t_arr is not None:
            for label, a, b in (("transmitted bore", t_arr, t_arr + 2.0),
                                ("reflected bore", t_arr + 2.0, t_arr + 6.0)):
                w = np.flatnonzero((t >= a) & (t <= b))
                if len(w):
                    kk = w[np.argmax(h[w])]
                    same = [i for i, p in enumerate(peaks) if p[1] == t[kk] and p[2] == h[kk]]
                    if same:
                        i = same[0]
                        peaks[i] = (f"{label} ({peaks[i][0]})", peaks[i][1], peaks[i][2])
                    else:
                        peaks.append((label, float(t[kk]), float(h[kk])))
        return peaks

    def metrics(self, s, run):
        hist = self.depth_histories(s, run)
        out = {}
        thr = s["arrival_threshold"]
        data = measured_depths()
        per = {}
        for name, (tr, hr) in hist.items():
            xg = self.gauges(s)[name]
            g = {"x": xg, "arrival_sim_s": _num(first_crossing(tr, hr, hr[0] + thr)),
                 "initial_depth_sim_m": _num(hr[0]), "max_depth_sim_m": _num(hr.max())}
            if name in data and abs(data[name][0] - xg) < 1e-6:
                _, te, he = data[name]
                t_reached = tr[-1]
                ok = te <= t_reached + 1e-9
                h0e = self.initial_depth(s, xg)
                t_arr_e = first_crossing(te, he, h0e + thr)
                g["arrival_exp_s"] = _num(t_arr_e)
                g["arrival_error_s"] = (_num(g["arrival_sim_s"] - t_arr_e)
                                        if g["arrival_sim_s"] is not None and t_arr_e is not None
                                        and t_arr_e <= t_reached else None)
                g["n_points"] = int(ok.sum())
                if ok.any():
                    hs = np.interp(te[ok], tr, hr)
                    g["rms_depth_error_m"] = _num(np.sqrt(np.mean((hs - he[ok]) ** 2)))
                    big = he[ok] >= 0.05
                    if big.any():
                        err = np.abs(hs[big] - he[ok][big]) / he[ok][big] * 100.0
                        kk = int(np.argmax(err))
                        g["max_rel_error_pct"] = _num(err[kk])
                        g["max_rel_error_at"] = {"t": _num(te[ok][big][kk]),
                                                 "h_exp": _num(he[ok][big][kk]),
                                                 "h_sim": _num(hs[big][kk])}
                else:
                    g["rms_depth_error_m"] = None
                peaks = []
                for label, tp, hp in self.gauge_peaks(s, name, te, he, t_arr_e):
                    row = {"peak": label, "t": tp, "h_exp": hp, "h_sim": None,
                           "rel_error_pct": None, "h_sim_max_within_1s": None}
                    if tp <= t_reached + 1e-9:
                        hs = float(np.interp(tp, tr, hr))
                        near = (tr >= tp - 1.0) & (tr <= tp + 1.0)
                        row.update(h_sim=hs, rel_error_pct=abs(hs - hp) / hp * 100.0,
                                   h_sim_max_within_1s=_num(hr[near].max()) if near.any()
                                   else None)
                    peaks.append(row)
                peaks.sort(key=lambda p: p["t"])
                g["peaks"] = peaks
                errs = [p["rel_error_pct"] for p in peaks if p["rel_error_pct"] is not None]
                g["peak_max_rel_error_pct"] = _num(max(errs)) if errs else None
                for k in ("rms_depth_error_m", "arrival_exp_s", "arrival_sim_s",
                          "peak_max_rel_error_pct", "max_rel_error_pct"):
                    out[f"{name}_{k}"] = g.get(k)
            per[name] = g
        out["gauges"] = per
        pr = run.probes
        if pr is not None and "pool_max_speed" in pr and len(pr["t"]):
            tp = np.asarray(pr["t"])
            early = tp <= REST_WINDOW + 1e-9
            before = np.asarray(pr["front"]) < s["sill_toe"]   # front not yet at the sill
            for key in ("pool_max_speed", "pool_flat_max_speed"):
                if key not in pr:
                    continue
                vp = np.asarray(pr[key])
                out[f"{key}_first_{REST_WINDOW:g}s"] = \
                    _num(vp[early].max()) if early.any() else None
                out[f"{key}_before_front_at_toe"] = \
                    _num(vp[before].max()) if before.any() else None
        if run.log is not None and "n_fluid" in run.log and len(run.log["n_fluid"]):
            nf = np.asarray(run.log["n_fluid"])
            out["n_fluid_min"], out["n_fluid_max"] = int(nf.min()), int(nf.max())
        return out

    # ---------------------------------------------------------------- report
    def report(self, s, run, out):
        """report.md, gauges_depth.png and pressure snapshots through `out` (the app's
        report context: out.plt, out.save_figure, out.plot_pressure, out.write_text)."""
        plt = out.plt

        files = []
        m = self.metrics(s, run)
        hist = self.depth_histories(s, run)
        data = measured_depths()

        # gauge depth histories against the measured points
        names = list(self.gauges(s))
        if names:
            fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.4 * len(names)),
                                     sharex=True, squeeze=False)
            t_max = s["t_end"]
            for ax, name in zip(axes[:, 0], names):
                xg = self.gauges(s)[name]
                if name in hist:
                    ax.plot(hist[name][0], hist[name][1], "b-", lw=1.2, label="ISPH")
                if name in data and abs(data[name][0] - xg) < 1e-6:
                    ax.plot(data[name][1], data[name][2], "ko", ms=3, mfc="none",
                            label="measured")
                    t_max = max(t_max, min(40.0, data[name][1].max()))
                ax.set_ylabel("depth [m]")
                ax.set_title(f"{name} (x = {xg:g} m)", fontsize=9)
                ax.grid(alpha=0.3)
                ax.legend(fontsize=8, loc="upper left")
            axes[-1, 0].set_xlabel("t [s]")
            axes[-1, 0].set_xlim(0, t_max)
            out.save_figure(fig, "gauges_depth.png")
            files.append("gauges_depth.png")

        # particles coloured by pressure at a few times
        snaps = run.snapshot_files()
        times = []
        pics = []
        if snaps:
            st_t = [float(np.load(f)["t"]) for f in snaps]
            t_last = st_t[-1]
            wanted = [t for t in PRESSURE_TIMES if t <= t_last + 0.5 * s["output_interval"]]
            if not wanted:
                wanted = [t_last]
            chosen = []
            for t in wanted:
                k = int(np.argmin(np.abs(np.array(st_t) - t)))
                if k not in chosen:
                    chosen.append(k)
            outline = self.boundary(s)
            # the reach from 4 m upstream of the sill to the downstream end wall
            x0 = max(0.0, s["sill_toe"] - 4.0)
            x1 = s["flume_length"] + 0.2
            y1 = max(s["reservoir_depth"], s["sill_height"] + 0.1)
            for k in chosen:
                st = run.load_snapshot(snaps[k])
                win = (st["x"][:, 0] >= x0 - 0.2) & (st["x"][:, 0] <= x1)
                part = {key: val[win] for key, val in st.items() if key != "t"}
                fn = f"pressure_t{st['t']:05.2f}s.png"
                out.plot_pressure(part, fn, title=f"sill: pressure at t = {st['t']:.2f} s",
                                  outlines=[outline], xlim=(x0, x1), ylim=(-0.12, y1),
                                  vrange=self.pressure_colour_range(s))
                files.append(fn)
                pics.append(fn)
                times.append(st["t"])

        # the markdown report
        L = ["# Dam break over a triangular sill (closed flume, pool at rest)", ""]
        L.append(f"Flume {s['flume_length']:g} m, gate at {s['gate_x']:g} m, reservoir "
                 f"{s['reservoir_depth']:g} m deep; sill {s['sill_height']:g} m high from "
                 f"{s['sill_toe']:g} to {s['sill_toe'] + s['sill_base']:g} m; pool level "
                 f"{s['pool_level']:g} m from x = {self.wet_edge_x(s):.3f} m; dx = {s['dx']:g} m;"
                 f" run to t = {hist[names[0]][0][-1] if names and names[0] in hist else 0:.2f} s"
                 f" of {s['t_end']:g} s.")
        L.append("")
        L.append("Depth = free-surface elevation (app/gauges.py) minus the bed. Measured depths:"
                 " scenes/data/sill_test_gauges_G4_G20.csv and sill_test_gauges_G10_G13.csv "
                 "(third-party digitization of a published figure). Arrival: first time the "
                 f"depth exceeds its initial value by {s['arrival_threshold']:g} m. Peak error: "
                 "eq. 22, |X_sim - X_exp| / X_exp x 100, the run's depth taken at the time of "
                 "the measured peak.")
        L.append("")
        L.append("## Metrics")
        L.append("")
        L.append("| gauge | x [m] | points | RMS depth error [m] | arrival exp [s] | "
                 "arrival sim [s] | peak error, max [%] | largest error (h_exp >= 0.05 m) [%] |")
        L.append("|---|---|---|---|---|---|---|---|")

        def f(v, fmt):
            return "-" if v is None else format(v, fmt)
        for name, g in m.get("gauges", {}).items():
            L.append(f"| {name} | {g['x']:g} | {g.get('n_points', '-')} | "
                     f"{f(g.get('rms_depth_error_m'), '.4f')} | {f(g.get('arrival_exp_s'), '.2f')}"
                     f" | {f(g.get('arrival_sim_s'), '.2f')} | "
                     f"{f(g.get('peak_max_rel_error_pct'), '.1f')} | "
                     f"{f(g.get('max_rel_error_pct'), '.1f')} |")
        L.append("")
        prow = [(name, p) for name, g in m.get("gauges", {}).items() for p in g.get("peaks", [])]
        if prow:
            L.append("Measured peaks:")
            L.append("")
            L.append("| gauge | peak | t [s] | h_exp [m] | h_sim [m] | error [%] | "
                     "h_sim max within 1 s [m] |")
            L.append("|---|---|---|---|---|---|---|")
            for name, p in prow:
                L.append(f"| {name} | {p['peak']} | {p['t']:.2f} | {p['h_exp']:.3f} | "
                         f"{f(p['h_sim'], '.3f')} | {f(p['rel_error_pct'], '.1f')} | "
                         f"{f(p['h_sim_max_within_1s'], '.3f')} |")
            L.append("")
        w = f"{REST_WINDOW:g}"
        L.append("Pool at rest (largest particle speed, m/s): over the first "
                 f"{w} s, whole pool {f(m.get(f'pool_max_speed_first_{w}s'), '.3f')}, over the "
                 f"flat bed {f(m.get(f'pool_flat_max_speed_first_{w}s'), '.3f')}; until the "
                 "front reaches the sill toe, whole pool "
                 f"{f(m.get('pool_max_speed_before_front_at_toe'), '.3f')}, over the flat bed "
                 f"{f(m.get('pool_flat_max_speed_before_front_at_toe'), '.3f')}. Fluid particles "
                 f"(closed flume): {m.get('n_fluid_min', '-')} to {m.get('n_fluid_max', '-')}.")
        L.append("")
        if "gauges_depth.png" in files:
            L.append("## Gauge depths")
            L.append("")
            L.append("![gauge depths](gauges_depth.png)")
            L.append("")
        if pics:
            L.append("## Pressure")
            L.append("")
            for fn, t in zip(pics, times):
                L.append(f"t = {t:.2f} s")
                L.append("")
                L.append(f"![pressure at t = {t:.2f} s]({fn})")
                L.append("")
        L += self.pressure_probe_lines(s, run)
        out.write_text("report.md", "\n".join(L))
        files.insert(0, "report.md")
        return files
