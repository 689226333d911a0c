"""A dam break onto a wet bed: a reservoir of depth h0 released into a closed flume whose
downstream bed carries a still layer of depth h1 (the set-up of Jánosi et al. 2004 and of
Stoker's wet-bed solution).  Written from docs/tutorial.md alone, at the default scheme.

    isph run examples/wet_bed_dambreak.py --out runs/wet_bed
"""
import numpy as np

from scenes.base import Scene, SettingError, Spec
from scenes.geometry import assemble, fluid_block, wall_with_dummies


class WetBedDamBreak(Scene):
    name = "wet_bed_dambreak"
    description = "a dam break onto a still layer of water in a closed flume"
    settings = {
        "h0": Spec("float", "reservoir depth [m]", min=0.01, max=10.0),
        "h1": Spec("float", "downstream layer depth [m]", min=0.0, max=10.0),
        "reservoir_length": Spec("float", "reservoir length [m]", min=0.01, max=100.0),
        "flume_length": Spec("float", "flume length [m]", min=0.02, max=100.0),
        "gauges": Spec("floats", "x of water-level gauges [m]", min=0.0),
    }
    default_settings = {"h0": 0.15, "h1": 0.018, "reservoir_length": 0.38, "flume_length": 1.5,
                        "gauges": [0.5, 0.8], "dx": 0.006, "t_end": 1.0,
                        "output_interval": 0.05, "gauge_interval": 0.005}

    def check(self, s):
        if s["h1"] >= s["h0"]:
            raise SettingError(f"setting 'h1' = {s['h1']} must be below 'h0' = {s['h0']}")
        if s["reservoir_length"] >= s["flume_length"]:
            raise SettingError("setting 'reservoir_length' must be shorter than 'flume_length'")

    def create_particles(self, s):
        dx, L, Lr = s["dx"], s["flume_length"], s["reservoir_length"]
        parts = [fluid_block(0.0, Lr, 0.0, s["h0"], dx)]
        if s["h1"] > 0:
            parts.append(fluid_block(Lr, L, 0.0, s["h1"], dx))
        fluid = np.vstack(parts)
        top = 2.0 * s["h0"]
        flume = np.array([[0.0, top], [0.0, 0.0], [L, 0.0], [L, top]])
        pad = (s["n_dummy"] + 2) * dx
        return assemble(fluid, [wall_with_dummies(flume, dx, s["n_dummy"])], dx,
                        (-pad, L + pad, -pad, top + pad), outlines=[flume])

    def gauges(self, s):
        return {f"x{x:g}": x for x in s["gauges"]}

    def gravity_scale(self, s):
        return s["h0"]
