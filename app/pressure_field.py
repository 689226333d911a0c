"""How clean a run's pressure field is, and the pressure at fixed points (numpy only).

- tension share: the fraction of the water whose pressure is below -0.1 rho0 g H;
- local noise: the RMS, over fluid particles not on the free surface, of p_i minus the mean
  pressure of the fluid particles within 2 dx of it (a smooth field has ~0: for a linear
  field the mean of a symmetric neighbourhood is p_i);
- probes: the Shepard average sum_j p_j W_ij / sum_j W_ij of the fluid within 2h of a
  point (the cubic spline of the solver), NaN where no fluid is there.
Both measures are given in units of rho0 g H, H the scene's depth scale (gravity_scale).
"""
from __future__ import annotations

import numpy as np

from kernels.particles import FLUID
from kernels.sph_kernel import w_numpy
from scenes.geometry import pairs_within


def field_quality(state: dict, dx: float, scale: float) -> dict:
    """Tension share and local noise of one state (a snapshot), in units of `scale`
    (rho0 g H).  state: x (N, 2), p, kind, alive, free_surface."""
    f = (state["kind"] == FLUID) & (state["alive"] == 1)
    x, p = state["x"][f], state["p"][f]
    fs = state["free_surface"][f] == 1
    if len(p) == 0:
        return {"tension_share": 0.0, "local_noise": 0.0, "min_p": 0.0}
    # within 2 dx, the lattice points at exactly 2 dx included (a hair beyond, so that
    # rounding does not make a lattice neighbourhood lopsided)
    i, j = pairs_within(x, 2.0 * dx * (1.0 + 1e-6))
    n = np.bincount(i, minlength=len(p))
    s = np.bincount(i, weights=p[j], minlength=len(p))
    inner = ~fs & (n > 0)
    dev = p[inner] - s[inner] / n[inner]
    return {"tension_share": float(np.mean(p < -0.1 * scale)),
            "local_noise": float(np.sqrt(np.mean(dev ** 2)) / scale) if inner.any() else 0.0,
            "min_p": float(p.min() / scale)}


def probe_pressures(points: dict, state: dict, h: float) -> dict:
    """{name: Shepard-averaged pressure [Pa] at the point (x, y)}; NaN where no fluid lies
    within 2h."""
    f = (state["kind"] == FLUID) & (state["alive"] == 1)
    x, p = state["x"][f], state["p"][f]
    out = {}
    for name, (px, py) in points.items():
        r = np.hypot(x[:, 0] - px, x[:, 1] - py)
        m = r < 2.0 * h
        w = w_numpy(r[m], h)
        out[name] = float((w * p[m]).sum() / w.sum()) if m.any() and w.sum() > 0 else float("nan")
    return out


def run_quality(snapshots, dx: float, scale: float) -> dict:
    """Over a run's snapshots: the largest tension share, the mean and largest local noise,
    the most negative pressure (all in units of rho0 g H), and the snapshot times."""
    q = [field_quality(st, dx, scale) for st in snapshots]
    if not q:
        return {}
    ts = [float(st.get("t", np.nan)) for st in snapshots]
    k = int(np.argmax([v["tension_share"] for v in q]))
    return {"pressure_scale_pa": scale, "snapshots": len(q),
            "max_tension_share": q[k]["tension_share"], "max_tension_share_t": ts[k],
            "mean_local_noise": float(np.mean([v["local_noise"] for v in q])),
            "max_local_noise": float(np.max([v["local_noise"] for v in q])),
            "min_pressure": float(np.min([v["min_p"] for v in q]))}
