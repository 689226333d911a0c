"""Geometry helpers, plain numpy: fluid blocks, wall polylines with dummy rows, humps.

Convention (used by every scene): a physical boundary is a line; particle volumes end on it.
Fluid particles sit at cell centres, half a spacing inside the boundary; the wall row sits half
a spacing outside it and dummy row k at (k + 1/2) dx outside it, along the outward normal of
each segment.  So wall-fluid spacing equals the fluid spacing everywhere, and the kernel
support of a fluid particle on the boundary is complete.
"""
from __future__ import annotations

import numpy as np

from kernels.particles import DUMMY, FLUID, WALL, ParticleSet


def fluid_block(x0: float, x1: float, y0: float, y1: float, dx: float) -> np.ndarray:
    """Fluid particles filling [x0, x1] x [y0, y1] at cell centres of an n x m lattice,
    n = round((x1 - x0)/dx), m = round((y1 - y0)/dx) (the paper's 332 x 18 at l0 = 0.014)."""
    if dx <= 0:
        raise ValueError(f"dx must be > 0, got {dx}")
    n = int(round((x1 - x0) / dx))
    m = int(round((y1 - y0) / dx))
    if n <= 0 or m <= 0:
        return np.zeros((0, 2))
    ix, iy = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    return np.column_stack([x0 + (ix.ravel() + 0.5) * dx, y0 + (iy.ravel() + 0.5) * dx])


def offset_polyline(points: np.ndarray, dist: float) -> np.ndarray:
    """The polyline moved by `dist` to the right of its direction of travel (the solid side
    when the fluid is on the left), with mitred joins so that corners have neither gaps nor
    overlaps."""
    p = np.asarray(points, dtype=float)
    seg = np.diff(p, axis=0)
    length = np.linalg.norm(seg, axis=1)
    if np.any(length <= 0):
        raise ValueError("polyline has a zero-length segment")
    t = seg / length[:, None]
    nrm = np.column_stack([t[:, 1], -t[:, 0]])          # right-hand normal
    out = [p[0] + dist * nrm[0]]
    for k in range(1, len(p) - 1):
        n1, n2 = nrm[k - 1], nrm[k]
        bis = n1 + n2
        cosh = np.dot(bis / np.linalg.norm(bis), n1)
        out.append(p[k] + dist * bis / np.linalg.norm(bis) / cosh)
    out.append(p[-1] + dist * nrm[-1])
    return np.array(out)


def resample_polyline(points: np.ndarray, dx: float) -> np.ndarray:
    """Points on the polyline at spacing close to dx, every vertex included.
    Inner segments get round(L/dx) equal intervals.  The first and the last segment of a
    polyline of several segments (the free ends of a wall, e.g. the tops of a tank's side
    walls) are stepped at exactly dx from their inner vertex, so that a wall particle row
    lines up with the fluid lattice beside it; a free end closer than dx/2 to the last step
    is dropped."""
    p = np.asarray(points, dtype=float)
    nseg = len(p) - 1
    out = []
    for k in range(nseg):
        a, b = p[k], p[k + 1]
        length = np.linalg.norm(b - a)
        if nseg > 1 and k == 0:            # step from b back to a, exact dx
            m = int(np.floor(length / dx + 0.5))
            s = 1.0 - dx * np.arange(m, 0, -1) / length
            out.append(a + s[:, None] * (b - a))
        elif nseg > 1 and k == nseg - 1:   # step from a towards b, exact dx
            m = int(np.floor(length / dx + 0.5))
            s = dx * np.arange(0, m + 1) / length
            out.append(a + s[:, None] * (b - a))
            continue
        else:
            n = max(1, int(round(length / dx)))
            out.append(a + (np.arange(n) / n)[:, None] * (b - a))
        if k == nseg - 1:
            out.append(p[-1:])
    return np.vstack(out)


def wall_with_dummies(boundary: np.ndarray, dx: float, n_dummy: int = 2):
    """Wall row and n_dummy dummy rows along a boundary polyline (fluid on its left).
    Returns (wall_xy, dummy_xy, dummy_wall_index) with the index into wall_xy of the wall
    particle each dummy takes its pressure from (the nearest one)."""
    if n_dummy < 0:
        raise ValueError(f"n_dummy must be >= 0, got {n_dummy}")
    wall = resample_polyline(offset_polyline(boundary, 0.5 * dx), dx)
    dummies = [resample_polyline(offset_polyline(boundary, (k + 0.5) * dx), dx)
               for k in range(1, n_dummy + 1)]
    dummy = np.vstack(dummies) if dummies else np.zeros((0, 2))
    return wall, dummy, nearest(dummy, wall)


def nearest(a: np.ndarray, b: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """Index into b of the nearest point of b for every point of a (brute force, chunked)."""
    idx = np.zeros(len(a), dtype=np.int64)
    for s in range(0, len(a), chunk):
        d = ((a[s:s + chunk, None, :] - b[None, :, :]) ** 2).sum(-1)
        idx[s:s + chunk] = d.argmin(1)
    return idx


def pairs_within(x, r):
    """(i, j) index arrays of all pairs i != j with |x_i - x_j| < r (cell binning)."""
    if len(x) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cell = np.floor((x - x.min(0)) / r).astype(np.int64)
    ny = int(cell[:, 1].max()) + 3
    key = (cell[:, 0] + 1) * ny + (cell[:, 1] + 1)
    order = np.argsort(key, kind="stable")
    skey = key[order]
    I, J = [], []
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            k2 = key + ox * ny + oy
            lo = np.searchsorted(skey, k2, "left")
            hi = np.searchsorted(skey, k2, "right")
            cnt = hi - lo
            if cnt.sum() == 0:
                continue
            i = np.repeat(np.arange(len(x)), cnt)
            starts = np.repeat(lo, cnt)
            offs = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            j = order[starts + offs]
            I.append(i)
            J.append(j)
    i, j = np.concatenate(I), np.concatenate(J)
    d2 = ((x[i] - x[j]) ** 2).sum(1)
    m = (i != j) & (d2 < r * r)
    return i[m], j[m]


def remove_close(points: np.ndarray, others: np.ndarray, min_dist: float) -> np.ndarray:
    """Drop the points of `points` closer than min_dist to any point of `others`."""
    if len(points) == 0 or len(others) == 0:
        return points
    j = nearest(points, others)
    keep = np.linalg.norm(points - others[j], axis=1) >= min_dist
    return points[keep]


def triangular_hump(x_start: float, base: float, height: float) -> np.ndarray:
    """Vertices of a symmetric triangular hump on a flat bed at y = 0:
    (x_start, 0), (x_start + base/2, height), (x_start + base, 0)."""
    if base <= 0 or height < 0:
        raise ValueError(f"hump needs base > 0 and height >= 0, got base={base}, height={height}")
    return np.array([[x_start, 0.0], [x_start + 0.5 * base, height], [x_start + base, 0.0]])


def bed_profile(vertices: np.ndarray, x):
    """Bed elevation at x from the bed polyline's vertices (x increasing)."""
    v = np.asarray(vertices, dtype=float)
    return np.interp(x, v[:, 0], v[:, 1])


def assemble(fluid: np.ndarray, walls: list, dx: float, domain: tuple,
             outlet_x: float | None = None, fluid_velocity=None, pressure=None,
             outlines=None) -> ParticleSet:
    """A ParticleSet from fluid positions and a list of wall_with_dummies() results.
    Wall particles closer than dx/2 to an earlier wall's particles are dropped, so that two
    walls meeting at a corner do not double it."""
    xs, kinds, wall_of = [fluid], [np.full(len(fluid), FLUID)], [np.full(len(fluid), -1)]
    n = len(fluid)
    all_walls = np.zeros((0, 2))
    for wall, dummy, dummy_wall in walls:
        keep = np.ones(len(wall), bool)
        if len(all_walls):
            j = nearest(wall, all_walls)
            keep = np.linalg.norm(wall - all_walls[j], axis=1) >= 0.5 * dx
        new_index = np.cumsum(keep) - 1 + n
        xs.append(wall[keep]); kinds.append(np.full(keep.sum(), WALL))
        wall_of.append(np.full(keep.sum(), -1))
        all_walls = np.vstack([all_walls, wall[keep]])
        n += int(keep.sum())
        # a dummy whose wall particle was dropped takes the nearest kept one
        target = np.where(keep[dummy_wall], new_index[dummy_wall], -1)
        if np.any(target < 0):
            kept = np.flatnonzero(keep)
            miss = target < 0
            target[miss] = new_index[kept[nearest(dummy[miss], wall[kept])]]
        xs.append(dummy); kinds.append(np.full(len(dummy), DUMMY)); wall_of.append(target)
        n += len(dummy)
    x = np.vstack(xs)
    v = np.zeros_like(x)
    if fluid_velocity is not None:
        v[:len(fluid)] = fluid_velocity
    return ParticleSet(x=x, v=v, kind=np.concatenate(kinds), wall_of=np.concatenate(wall_of),
                       dx=dx, domain=domain, outlet_x=outlet_x, pressure=pressure,
                       outlines=outlines or [])
