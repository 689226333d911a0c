"""The load on a named wall segment: the force per unit width and the mean pressure that the
water puts on it, and its pressure impulse over a run (numpy only).

A wall is a line; its wall particles sit dx/2 outside it, one every dx along it, and carry
the pressure the PPE solves for where the wall is wet (the wall's own pressure, kernels/ppe.py;
a dry wall's is 0, or the hydrostatic extension of the surface next to it).  A segment
[(x0, y0), (x1, y1)] of the boundary line takes the wall particles whose foot on the line
lies within it and which lie within dx of it:

    F = sum_w p_w dx          (N/m, per unit width of the 2D flume; along the inward normal)
    p_mean = F / L            (Pa, L the segment's length)
    I(t) = int_0^t F dt       (N s/m, the pressure impulse, by the trapezoid rule over the
                               samples of wall_loads.csv)

Each wall particle stands for dx of wall: for a segment that is a whole number of spacings
long, F of a hydrostatic column is rho0 g H^2 / 2 to within the first row's half spacing.
"""
from __future__ import annotations

import numpy as np

from kernels.particles import WALL


def segment_walls(segment, x: np.ndarray, kind: np.ndarray, dx: float) -> np.ndarray:
    """Indices of the wall particles of `segment` ([[x0, y0], [x1, y1]]): within dx of the
    line, their foot inside the segment (a half spacing's slack at each end)."""
    (x0, y0), (x1, y1) = segment
    a, b = np.array([x0, y0], float), np.array([x1, y1], float)
    t = b - a
    L = float(np.hypot(*t))
    if L <= 0:
        return np.zeros(0, int)
    t /= L
    w = np.flatnonzero(kind == WALL)
    rel = x[w] - a
    along = rel @ t
    across = np.abs(rel[:, 0] * t[1] - rel[:, 1] * t[0])
    keep = (across < dx) & (along > -0.5 * dx + 1e-12) & (along < L + 0.5 * dx - 1e-12)
    return w[keep]


def wall_loads(segments: dict, state: dict, dx: float) -> dict:
    """{NAME_force: F [N/m], NAME_pressure: p_mean [Pa]} of each segment at `state` (x, p,
    kind, alive)."""
    out = {}
    x, p, kind = state["x"], state["p"], state["kind"]
    alive = state.get("alive", np.ones(len(p), int))
    for name, seg in segments.items():
        w = segment_walls(seg, x, kind, dx)
        w = w[alive[w] == 1]
        (x0, y0), (x1, y1) = seg
        L = float(np.hypot(x1 - x0, y1 - y0))
        F = float(np.sum(p[w]) * dx)
        out[f"{name}_force"] = F
        out[f"{name}_pressure"] = F / L if L > 0 else float("nan")
    return out


def impulse(t, force) -> np.ndarray:
    """The running integral of force over t (trapezoid rule), 0 at the first sample."""
    t, force = np.asarray(t, float), np.asarray(force, float)
    if len(t) < 2:
        return np.zeros(len(t))
    return np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(t))])


def load_summary(table: dict, segments: dict) -> dict:
    """Each segment's largest force and its time, the final impulse and the force's mean
    over the last quarter of the record (a plateau where there is one)."""
    out = {}
    t = np.asarray(table.get("t", []), float)
    for name in segments:
        F = np.asarray(table.get(f"{name}_force", []), float)
        if not len(F):
            continue
        k = int(np.nanargmax(F))
        q = t >= t[0] + 0.75 * (t[-1] - t[0])
        out[name] = {"peak_force_n_per_m": float(F[k]), "peak_t_s": float(t[k]),
                     "impulse_n_s_per_m": float(impulse(t, F)[-1]),
                     "late_mean_force_n_per_m": float(np.mean(F[q]))}
    return out


def plot_wall_loads(table: dict, segments: dict, path: str, title: str = ""):
    """Force and impulse against time, one line a segment."""
    from app.plots import plt, save_figure
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    t = np.asarray(table["t"], float)
    for name in segments:
        F = np.asarray(table[f"{name}_force"], float)
        a1.plot(t, F, lw=1, label=name)
        a2.plot(t, impulse(t, F), lw=1, label=name)
    a1.set_ylabel("force [N/m]")
    a2.set_ylabel("impulse [N s/m]")
    a2.set_xlabel("t [s]")
    a1.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    a1.set_title(title or "wall loads")
    save_figure(fig, path)
