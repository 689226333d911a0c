"""Free-surface elevation at a vertical line, from the particles (numpy).

Definition (documented in the README): along the vertical line x = x_g, the SPH-interpolated
fraction of matter phi(y) = sum_j V_j W(|(x_g, y) - r_j|, h) over fluid, wall and dummy
particles (V_j = dx^2) is 1 inside water or wall and 0 in air; phi falls through 0.5 where the
particles' volumes end.  The free-surface elevation is the highest y at which phi crosses 0.5
from above, linearly interpolated between samples dx/8 apart; where no water lies above the
bed it is the bed elevation (depth 0).  A stray drop above the surface has phi < 0.5 (one
particle gives at most W(0) dx^2 = 0.32 at h = 1.2 dx) and so never counts.
"""
from __future__ import annotations

import numpy as np

from kernels.particles import FLUID
from kernels.sph_kernel import w_numpy


def matter_fraction(x_g, ys, pts, dx, h):
    """phi at (x_g, y) for each y in ys from particle positions pts (N, 2)."""
    near = pts[np.abs(pts[:, 0] - x_g) < 2 * h]
    if len(near) == 0:
        return np.zeros_like(ys)
    r = np.hypot(near[None, :, 0] - x_g, near[None, :, 1] - ys[:, None])
    return (w_numpy(r, h) * dx * dx).sum(axis=1)


def surface_elevation(x_g, state, dx, h, bed=0.0, y_top=None):
    """Free-surface elevation [m, above y = 0] at x = x_g; `bed` is the bed elevation there."""
    return surface_elevations([x_g], state, dx, h, [bed], y_top)[0]


def surface_elevations(x_gs, state, dx, h, beds, y_top=None):
    """surface_elevation at each x_g of x_gs (bed elevations `beds`): the alive particles and
    the fluid among them are picked once for all the gauges (the picking over every particle
    was most of a gauge's cost)."""
    alive = state["alive"] == 1
    pts = state["x"][alive]
    fl = pts[state["kind"][alive] == FLUID]
    return [_elevation(float(x_g), pts, fl, dx, h, float(bed), y_top)
            for x_g, bed in zip(x_gs, beds)]


def _elevation(x_g, pts, fl, dx, h, bed, y_top):
    col = fl[np.abs(fl[:, 0] - x_g) < 2 * h]
    if len(col) == 0:
        return float(bed)
    top = col[:, 1].max() + 2 * h if y_top is None else y_top
    ys = np.arange(bed, top + dx / 8, dx / 8)
    phi = matter_fraction(x_g, ys, pts, dx, h)
    above = phi >= 0.5
    if not above.any():
        return float(bed)
    k = np.flatnonzero(above)[-1]
    if k == len(ys) - 1:
        return float(ys[-1])
    # interpolate the crossing between ys[k] (phi >= 0.5) and ys[k+1] (phi < 0.5)
    f0, f1 = phi[k], phi[k + 1]
    y = ys[k] + (f0 - 0.5) / (f0 - f1) * (ys[k + 1] - ys[k])
    return float(max(y, bed))


def profile(xs, state, dx, h, bed_fn):
    """Free-surface elevation at each x of xs."""
    return np.array(surface_elevations(xs, state, dx, h, [float(bed_fn(x)) for x in xs]))
