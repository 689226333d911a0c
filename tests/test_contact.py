"""The fluid contact (kernels/contact.py) on hand-built particles: a pair that the predictor
would bring within the contact distance loses its closing velocity and keeps its momentum
and its sliding velocity; a separating pair, a pair that stays farther apart, and every
particle with the setting off are left alone; r* follows the corrected u* (eq. 12)."""
import numpy as np
import pytest

from kernels.particles import FLUID, ParticleSet

DX = 0.01
DT = 0.001


def pairs_set():
    # pair A: head-on along x, 0.9 dx apart, closing at 2 x 3 m/s (0.6 dx in one step: at r*
    #         0.3 dx apart), sliding along y at 1 and -0.5 m/s
    # pair B: 0.9 dx apart, separating at 2 m/s
    # pair C: 2 dx apart, closing at 1 m/s (1.9 dx at r*: beyond the contact distance)
    x = np.array([[0.10, 0.10], [0.10 + 0.9 * DX, 0.10],
                  [0.10, 0.20], [0.10 + 0.9 * DX, 0.20],
                  [0.20, 0.10], [0.20 + 2.0 * DX, 0.10]])
    v = np.array([[3.0, 1.0], [-3.0, -0.5],
                  [-1.0, 0.0], [1.0, 0.0],
                  [0.5, 0.0], [-0.5, 0.0]])
    n = len(x)
    return ParticleSet(x=x, v=v, kind=np.full(n, FLUID), wall_of=np.full(n, -1), dx=DX,
                       domain=(0.0, 0.3, 0.0, 0.3))


def predicted(ti_debug, contact, pairs="all", surface=None):
    from kernels.solver import ISPHSolver, SolverParams
    sol = ISPHSolver(pairs_set(), SolverParams(g=0.0, nu=0.0, fluid_contact=contact,
                                               fluid_contact_pairs=pairs))
    if surface is not None:      # the last classification's flags, as a step would leave them
        sol.free_surface.from_numpy(np.asarray(surface, dtype=np.int32))
    sol.build_neighbours(sol.x)
    sol.summation_density(sol.x, sol.rho)
    sol.predict(DT)
    return sol, sol.vs.to_numpy(), sol.xs.to_numpy()


def test_closing_pair_loses_its_closing_velocity(ti_debug):
    v0 = pairs_set().v
    _, v_off, _ = predicted(ti_debug, 0.0)
    assert np.abs(v_off - v0).max() < 1e-12           # off: the predictor's u* (g = nu = 0)
    sol, v, xs = predicted(ti_debug, 0.5)
    # pair A: the closing (x) parts meet at their mean, the sliding (y) parts kept
    assert np.allclose(v[0], [0.0, 1.0], atol=1e-12) and np.allclose(v[1], [0.0, -0.5], atol=1e-12)
    assert np.allclose(v[:2].sum(0), v0[:2].sum(0), atol=1e-12)      # momentum kept
    # pairs B and C untouched
    assert np.abs(v[2:] - v0[2:]).max() < 1e-12
    assert int(sol.fluid_contact.hits[None]) == 2
    # r* = r + u* dt with the corrected u*
    assert np.abs(xs - (pairs_set().x + v * DT)).max() < 1e-15


@pytest.mark.parametrize("contact", [0.25, 0.9])
def test_contact_distance_is_measured_at_r_star(ti_debug, contact):
    # pair A is 0.3 dx apart at r*: a contact distance of 0.25 dx leaves it alone, 0.9 does
    # not; pair B (0.9 dx now, 1.3 dx at r*, separating) is left alone by both
    v0 = pairs_set().v
    _, v, _ = predicted(ti_debug, contact)
    changed = np.abs(v - v0).max(axis=1) > 1e-12
    assert changed.tolist() == ([False] * 6 if contact < 0.3 else [True, True] + [False] * 4)


@pytest.mark.parametrize("pairs,surface,expected", [
    # pair A's first particle free surface, its second not
    ("surface", [1, 0, 0, 0, 0, 0], True),
    ("surface_both", [1, 0, 0, 0, 0, 0], False),
    ("surface_both", [1, 1, 0, 0, 0, 0], True),
    ("surface", [0, 0, 1, 1, 1, 1], False),      # the other pairs' flags do not act on A
    ("all", [0, 0, 0, 0, 0, 0], True),
])
def test_contact_pairs_scope_by_the_free_surface_flags(ti_debug, pairs, surface, expected):
    v0 = pairs_set().v
    sol, v, _ = predicted(ti_debug, 0.5, pairs, surface)
    changed = np.abs(v - v0).max(axis=1) > 1e-12
    assert changed.tolist() == [expected] * 2 + [False] * 4
    assert int(sol.fluid_contact.hits[None]) == (2 if expected else 0)


def test_contact_pairs_setting_is_checked():
    from kernels.contact import FluidContact
    with pytest.raises(ValueError, match="fluid_contact_pairs"):
        FluidContact.__init__(object.__new__(FluidContact), None, None, 0.5, "bulk")
