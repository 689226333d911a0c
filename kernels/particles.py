"""The particle set: the hand-off from a scene (plain numpy) to the solver (Taichi).

This module imports no Taichi, so scenes can build a ParticleSet without it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FLUID, WALL, DUMMY = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", DUMMY: "dummy"}


@dataclass
class ParticleSet:
    """Initial particles of a scene.

    x, v      : (N, 2) positions [m] and velocities [m/s]
    kind      : (N,) 0 fluid, 1 wall (the row on the boundary), 2 dummy (rows outside it)
    wall_of   : (N,) for a dummy particle, the index of the wall particle it takes its
                pressure from; -1 otherwise
    dx        : initial particle spacing l0 [m]; every particle has mass rho0 dx^2
    domain    : (xmin, xmax, ymin, ymax) of the neighbour grid; a particle leaving it has
                escaped (a blow-up), except past `outlet_x`
    outlet_x  : None for a closed domain; else fluid particles with x > outlet_x leave the
                computation for good (open channel end)
    pressure  : optional (N,) initial pressure [Pa] (a warm start for the first solve)
    outlines  : polylines of the solid boundaries, for drawing only
    settle    : optional (N,) bool, the fluid particles to settle to rest before t = 0
                (ISPHSolver.settle); the other fluid particles are held out meanwhile
    """

    x: np.ndarray
    v: np.ndarray
    kind: np.ndarray
    wall_of: np.ndarray
    dx: float
    domain: tuple
    outlet_x: float | None = None
    pressure: np.ndarray | None = None
    outlines: list = field(default_factory=list)
    settle: np.ndarray | None = None

    def __post_init__(self):
        self.x = np.ascontiguousarray(self.x, dtype=np.float64).reshape(-1, 2)
        n = len(self.x)
        self.v = np.ascontiguousarray(self.v, dtype=np.float64).reshape(n, 2)
        self.kind = np.asarray(self.kind, dtype=np.int32).reshape(n)
        self.wall_of = np.asarray(self.wall_of, dtype=np.int32).reshape(n)
        if self.pressure is not None:
            self.pressure = np.asarray(self.pressure, dtype=np.float64).reshape(n)
        if self.settle is not None:
            self.settle = np.asarray(self.settle, dtype=bool).reshape(n)
        if not np.all(np.isfinite(self.x)):
            raise ValueError("particle positions contain NaN or inf")
        if self.dx <= 0:
            raise ValueError(f"dx must be > 0, got {self.dx}")
        dummies = self.kind == DUMMY
        if np.any(self.wall_of[dummies] < 0) or np.any(self.kind[self.wall_of[dummies]] != WALL):
            raise ValueError("every dummy particle must name a wall particle in wall_of")
        xmin, xmax, ymin, ymax = self.domain
        inside = (self.x[:, 0] >= xmin) & (self.x[:, 0] <= xmax) & \
                 (self.x[:, 1] >= ymin) & (self.x[:, 1] <= ymax)
        if not inside.all():
            raise ValueError(f"{(~inside).sum()} particles lie outside the domain {self.domain}")

    @property
    def n(self) -> int:
        return len(self.x)

    def count(self, kind: int) -> int:
        return int(np.sum(self.kind == kind))

    def counts(self) -> dict:
        return {KIND_NAMES[k]: self.count(k) for k in (FLUID, WALL, DUMMY)}
