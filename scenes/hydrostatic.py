"""Hydrostatic tank: water at rest in a closed box.  The pressure should stay rho0 g (H - y),
the water at rest, the particle count and mass exact (no inflow, no outflow)."""
import os

import numpy as np

from kernels.particles import FLUID
from scenes.base import Scene, Spec
from scenes.geometry import assemble, fluid_block, wall_with_dummies


class Hydrostatic(Scene):
    name = "hydrostatic"
    defaults_file = os.path.join(os.path.dirname(__file__), "hydrostatic.yaml")
    description = "water at rest in a closed box (verification)"
    settings = {
        "tank_length": Spec("float", "box length [m]", min=0.0, max=100.0, exclusive_min=True),
        "depth": Spec("float", "water depth [m]", min=0.0, max=100.0, exclusive_min=True),
        "tank_height": Spec("float", "side wall height [m]", min=0.0, max=100.0,
                            exclusive_min=True),
    }

    def check(self, s):
        from scenes.base import SettingError
        if s["depth"] >= s["tank_height"]:
            raise SettingError(f"setting 'depth' = {s['depth']} must be below 'tank_height' = "
                               f"{s['tank_height']}")
        if s["dx"] * 4 > min(s["depth"], s["tank_length"]):
            raise SettingError(f"setting 'dx' = {s['dx']} is too coarse: the water must be at "
                               f"least 4 particles deep and long")

    def create_particles(self, s):
        L, H, Hw, dx = s["tank_length"], s["depth"], s["tank_height"], s["dx"]
        fluid = fluid_block(0.0, L, 0.0, H, dx)
        box = np.array([[0.0, Hw], [0.0, 0.0], [L, 0.0], [L, Hw]])
        walls = wall_with_dummies(box, dx, s["n_dummy"])
        m = (s["n_dummy"] + 2) * dx
        return assemble(fluid, [walls], dx, domain=(-m, L + m, -m, Hw + 0.5 * Hw + m),
                        outlines=[box])

    def depth_at_rest(self, s):
        return round(s["depth"] / s["dx"]) * s["dx"]

    def gravity_scale(self, s):
        return s["depth"]

    def metrics(self, s, run):
        """Interior pressure against rho0 g (H - y), largest speed, containment, mass."""
        st = run.final_state
        f = st["kind"] == FLUID
        x, y = st["x"][f, 0], st["x"][f, 1]
        H = self.depth_at_rest(s)
        L = s["tank_length"]
        rho0, g = 1000.0, 9.81
        # interior: two smoothing lengths away from every wall and from the surface
        m = 2.0 * s["h_over_dx"] * s["dx"] * 2
        inner = (x > m) & (x < L - m) & (y > m) & (y < H - m)
        p_ref = rho0 * g * (H - y[inner])
        rms = float(np.sqrt(np.mean((st["p"][f][inner] - p_ref) ** 2)) / (rho0 * g * H))
        inside = (x > 0) & (x < L) & (y > 0)
        return {
            "pressure_rms_error": rms,
            "max_speed_final": float(np.linalg.norm(st["v"][f], axis=1).max()),
            "max_speed_run": float(run.log["max_speed"].max()),
            "fluid_outside_walls": int((~inside).sum()),
            "n_fluid_final": int(f.sum()),
        }
