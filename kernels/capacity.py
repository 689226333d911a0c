"""Fixed capacities of the solver's fields, and the memory they take (no Taichi needed, so
the app can size a run before anything is allocated)."""
import math

import numpy as np


def neighbour_capacity(r_list_over_dx: float, setting: int) -> int:
    """The neighbour list's capacity: the setting, or 1.5 times a square lattice's count
    within r_list if that is more (h = 2 l0 has 69 lattice neighbours within 4.6 l0: 64
    would overflow at once)."""
    r = r_list_over_dx
    k = np.arange(-int(r) - 1, int(r) + 2)
    lattice = int(np.sum(k[:, None] ** 2 + k[None, :] ** 2 <= r * r))
    return max(setting, int(math.ceil(1.5 * lattice)))


DEFAULT_MAX_NEIGHBOURS = 64   # SolverParams.max_neighbours
DEFAULT_SKIN_OVER_DX = 0.6    # SolverParams.skin_over_dx: the Verlet skin, in l0
PPE_ROW_EXTRA = 48     # a wall row gains its dummies' edges: room beyond the neighbour count
WALL_DUMMY_CAPACITY = 8   # dummies of one wall particle (n_dummy <= 4 rows; corners have more)
# the compact (CSR) copy of the PPE rows holds this many entries a particle on average (a
# fluid row has about 18 within 2h at h = 1.2 l0, a wall row up to ~50, a dummy or a
# Dirichlet particle none: the hump and the sill average 14-19 over all particles)
CSR_MEAN_ROW_CAPACITY = 40


def field_bytes_per_particle(h_over_dx: float, skin_over_dx: float, max_neighbours: int,
                             precision: str = "f64") -> int:
    """Bytes of Taichi fields per particle: the neighbour list (i32), the PPE rows (i32
    column + float coefficient), 6 vector and 15 scalar float fields, 10 i32 fields."""
    fp = 8 if precision == "f64" else 4
    nbr = neighbour_capacity(2.0 * h_over_dx + skin_over_dx, max_neighbours)
    row = nbr + PPE_ROW_EXTRA
    return 4 * nbr + (4 + fp) * (row + CSR_MEAN_ROW_CAPACITY) + 6 * 2 * fp + 15 * fp + 11 * 4
