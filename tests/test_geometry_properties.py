"""Property-based tests (hypothesis) of the geometry helpers through the two hump scenes: any
valid hump and channel give walls without gaps or doubles, a dummy row behind every wall
particle, and fluid that neither overlaps the walls nor lies under the bed."""
import numpy as np
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from kernels.particles import FLUID, WALL
from kernels.sph_kernel import w_numpy
from scenes import get_scene
from scenes.base import SettingError

PROFILE = settings(max_examples=20, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def nearest_distance(a, b):
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return np.sqrt(d2.min(axis=1))


def check_walls_and_fluid(ps, s, bed, line):
    dx = s["dx"]
    wall, fluid = ps.x[ps.kind == WALL], ps.x[ps.kind == FLUID]
    solid = ps.x[ps.kind != FLUID]
    # no doubles and no holes: each solid particle's nearest solid neighbour is dx away
    d2 = ((solid[:, None, :] - solid[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    nn = np.sqrt(d2.min(axis=1))
    assert nn.min() > 0.7 * dx, nn.min() / dx
    assert nn.max() < 1.3 * dx, nn.max() / dx
    # every point of the boundary line has a wall particle within 0.75 dx
    pts = np.vstack([a + np.linspace(0, 1, int(np.ceil(np.linalg.norm(c - a) / (dx / 3))) + 1)[:, None]
                     * (c - a) for a, c in zip(line[:-1], line[1:])])
    assert nearest_distance(pts, wall).max() <= 0.75 * dx
    # a full kernel support of wall and dummy particles behind every point of the line away
    # from the free ends (the tops of the end walls, the open end): their Shepard sum is half a kernel or
    # more (0.5 on a straight wall, more at a concave corner, less only at convex ones: the
    # crest, where the fluid's side is the larger)
    h = s["h_over_dx"] * dx
    far_from_ends = np.minimum(np.hypot(*(pts - line[0]).T), np.hypot(*(pts - line[-1]).T))
    inner = pts[far_from_ends > 2 * h]
    r = np.sqrt(((inner[:, None, :] - solid[None, :, :]) ** 2).sum(-1))
    shepard = (w_numpy(r, h) * dx * dx).sum(axis=1)
    convex = np.zeros(len(inner), dtype=bool)
    for k in range(1, len(line) - 1):       # near a vertex where the bed turns down
        a, b, c = line[k - 1], line[k], line[k + 1]
        u, w = b - a, c - b
        if u[0] * w[1] - u[1] * w[0] < 0:
            convex |= np.hypot(*(inner - b).T) < 2 * h
    assert shepard[~convex].min() >= 0.45, shepard[~convex].min()
    assert shepard[convex].min() >= 0.3 if convex.any() else True
    # fluid: at least dx/2 from every wall or dummy particle, and above the bed
    assert nearest_distance(fluid, solid).min() >= 0.5 * dx * (1 - 1e-9)
    assert np.all(fluid[:, 1] > bed(fluid[:, 0]))


@PROFILE
@given(hump_start=st.floats(0.2, 1.5), hump_base=st.floats(0.2, 1.4),
       slope=st.floats(0.0, 0.5), dx=st.sampled_from([0.02, 0.025, 0.03]))
def test_open_channel_any_valid_hump(hump_start, hump_base, slope, dx):
    sc = get_scene("ozmen2014")
    try:
        s = sc.resolve({"reservoir_length": 1.0, "channel_length": 4.0, "hump_start": hump_start,
                        "hump_base": hump_base, "hump_height": slope * hump_base / 2, "dx": dx})
    except SettingError:
        assume(False)
    ps = sc.create_particles(s)
    check_walls_and_fluid(ps, s, lambda x: sc.bed_elevation(s, x), sc.boundary(s))


@PROFILE
@given(sill_base=st.floats(0.4, 2.0), slope=st.floats(0.1, 0.5), pool=st.floats(0.0, 0.9),
       dx=st.sampled_from([0.02, 0.025]))
def test_closed_flume_any_valid_sill(sill_base, slope, pool, dx):
    sc = get_scene("sill")
    height = slope * sill_base / 2
    try:
        s = sc.resolve({"flume_length": 5.0, "gate_x": 1.0, "reservoir_depth": 0.3,
                        "sill_toe": 2.0, "sill_base": sill_base, "sill_height": height,
                        "pool_level": pool * height, "wall_height": 0.5, "gauges": [1.5],
                        "dx": dx})
    except SettingError:
        assume(False)
    ps = sc.create_particles(s)
    check_walls_and_fluid(ps, s, lambda x: sc.bed_elevation(s, x), sc.boundary(s))
