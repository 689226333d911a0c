"""The fluid particles kept in the memory order of space (a locality sort, plain numpy).

Why: a particle's neighbours are read in every pair loop and in every CG product; when
neighbours in space are neighbours in memory, the rows stream through the caches.  A scene
lays its fluid out in its own order (row by row of a reservoir 620 particles long on the sill),
and the flow mixes it further: on the sill at dx 0.025 the step grew from 64 to 126-139 ms
over 40 s at a constant particle count, and sorting its final state's fluid by cell took a
sixth off the step (docs/notes/archive/solver_speed.md).  So every `interval` steps, at the start of a
step, the fluid slots are filled again in the Z (Morton) order of the neighbour grid's cells,
and the neighbour list is built afresh.  Off by default: on the sill's state at t = 7.1 s
and on the hump it gained nothing measurable on this CPU (docs/notes/archive/solver_speed.md).

Only fluid slots are permuted among themselves: walls and dummies do not move (they keep
the scene's order, which follows the walls), and kind, wall_of and c_dummy are the same for
every fluid particle, so they stay.  What a step carries to the next (positions, velocities,
the pressure and the density error's pressure, the CG warm starts; the alive flags; the last
acceleration) is permuted; the rest is computed afresh each step.  `scene_index[q]` is the
scene's index of the particle in slot q: the solver's outputs and checkpoints name particles
in the scene's order through it.
"""

import numpy as np

from .particles import FLUID


def _spread_bits(v: np.ndarray) -> np.ndarray:
    """The bits of v (< 2^32) moved to the even positions of a 64-bit word."""
    v = v.astype(np.uint64) & np.uint64(0xFFFFFFFF)
    for shift, mask in ((16, 0x0000FFFF0000FFFF), (8, 0x00FF00FF00FF00FF),
                        (4, 0x0F0F0F0F0F0F0F0F), (2, 0x3333333333333333),
                        (1, 0x5555555555555555)):
        v = (v | (v << np.uint64(shift))) & np.uint64(mask)
    return v


def morton_key(cx: np.ndarray, cy: np.ndarray) -> np.ndarray:
    """The Z-order (Morton) index of cells (cx, cy) >= 0: cells near in space get near keys
    on a domain of any aspect (a 38 m flume 1 m high as well as a square tank)."""
    return _spread_bits(cx) | (_spread_bits(cy) << np.uint64(1))


def fluid_cell_order(x: np.ndarray, alive: np.ndarray, fluid_slots: np.ndarray,
                     origin, cell_size: float) -> np.ndarray:
    """The fluid slots' sources in cell order: slot fluid_slots[k] is to take the particle now
    in slot fluid_slots[k]'s source, returned[k].  Alive particles by the Morton key of their
    cell, those that share a cell in their present order (a stable sort); particles that left
    (alive 0) or hold a non-finite position after them, in their present order."""
    xf = x[fluid_slots]
    ok = (alive[fluid_slots] == 1) & np.all(np.isfinite(xf), axis=1)
    cells = np.floor((np.where(ok[:, None], xf, 0.0) - np.asarray(origin)) / cell_size)
    cells = np.clip(cells, 0, 2 ** 32 - 1).astype(np.uint64)
    key = morton_key(cells[:, 0], cells[:, 1])
    key[~ok] = np.iinfo(np.uint64).max
    return fluid_slots[np.argsort(key, kind="stable")]


class FluidCellOrder:
    """Permutes the fluid slots of a solver's state into cell order every `interval` steps
    (0: never; the first at step `interval`, so a short run keeps the scene's order).
    `carried` are the Taichi fields a step carries to the next; `invalidate` is called after
    a permutation (the neighbour list names slots, so it is built again)."""

    def __init__(self, kind: np.ndarray, origin, cell_size: float, interval: int,
                 carried: list, invalidate):
        self.fluid_slots = np.flatnonzero(np.asarray(kind) == FLUID)
        self.n = len(kind)
        self.origin, self.cell_size = tuple(origin), float(cell_size)
        self.interval = int(interval)
        self.carried, self.invalidate = carried, invalidate
        self.scene_index = np.arange(self.n)
        self.identity = True           # scene_index is the identity (no copy in to_scene)
        self.last_sort_step = 0        # the step count at the last sort (0: the scene's order)
        self.sorts = 0

    def reset(self):
        """The scene's order (after load: the fields hold the particle set as given)."""
        self.scene_index = np.arange(self.n)
        self.identity = True
        self.last_sort_step = 0

    def due(self, step_count: int) -> bool:
        if self.interval <= 0 or len(self.fluid_slots) < 2:
            return False
        return step_count - self.last_sort_step >= self.interval

    def sort(self, x: np.ndarray, alive: np.ndarray, step_count: int):
        """Fill the fluid slots in cell order (x, alive: the state's, in slot order)."""
        src = np.arange(self.n)
        src[self.fluid_slots] = fluid_cell_order(x, alive, self.fluid_slots, self.origin,
                                                 self.cell_size)
        self.permute(src)
        self.last_sort_step = step_count
        self.sorts += 1

    def permute(self, src: np.ndarray):
        """Slot q takes what slot src[q] held, in every carried field and in scene_index."""
        for f in self.carried:
            f.from_numpy(f.to_numpy()[src])
        self.scene_index = self.scene_index[src]
        self.identity = bool(np.array_equal(self.scene_index, np.arange(self.n)))
        self.invalidate()

    def to_scene(self, a: np.ndarray) -> np.ndarray:
        """An array over slots reordered into the scene's order."""
        if self.identity:
            return a
        out = np.empty_like(a)
        out[self.scene_index] = a
        return out

    def restore(self, scene_index, last_sort_step):
        """The order a checkpoint was written in (the fields are loaded in slot order)."""
        si = np.arange(self.n) if scene_index is None else np.asarray(scene_index, dtype=np.int64)
        if si.shape != (self.n,) or not np.array_equal(np.sort(si), np.arange(self.n)):
            raise ValueError("checkpoint's scene_index is not a permutation of the particles")
        if not np.array_equal(np.sort(si[self.fluid_slots]), self.fluid_slots):
            raise ValueError("checkpoint's scene_index moves a wall or dummy particle")
        self.scene_index = si
        self.identity = bool(np.array_equal(si, np.arange(self.n)))
        self.last_sort_step = 0 if last_sort_step is None else int(last_sort_step)
