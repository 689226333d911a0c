"""A scene of your own: a dam break over a smooth (cosine) hump in a closed channel.

Run it headless like any built-in scene:

    isph run examples/custom_hump.py --set dx=0.02 --out runs/custom_hump

or as a script, which also steps a solver by hand, adds a callback and plots one gauge:

    python examples/custom_hump.py --dx 0.02 --t-end 1.0 --out runs/custom_hump

The scene is plain numpy (the same helpers the built-in scenes use); the solver, the run loop
and the writers come from the package.
"""
import argparse
import os

import numpy as np

from scenes.base import Scene, SettingError, Spec
from scenes.geometry import assemble, bed_profile, fluid_block, wall_with_dummies


class CosineHumpChannel(Scene):
    name = "cosine_hump"
    description = "dam break over a cosine hump in a closed channel (example scene)"
    settings = {
        "channel_length": Spec("float", "channel length [m]", min=0.0, max=100.0, exclusive_min=True),
        "reservoir_length": Spec("float", "reservoir length [m]", min=0.0, max=100.0, exclusive_min=True),
        "h0": Spec("float", "reservoir depth [m]", min=0.0, max=10.0, exclusive_min=True),
        "hump_center": Spec("float", "x of the hump crest [m]", min=0.0, max=100.0),
        "hump_width": Spec("float", "hump base length [m]", min=0.0, max=100.0, exclusive_min=True),
        "hump_height": Spec("float", "hump crest height [m]", min=0.0, max=10.0),
        "wall_height": Spec("float", "wall height [m]", min=0.0, max=10.0, exclusive_min=True),
        "gauges": Spec("floats", "x of the gauges [m]", min=0.0),
    }
    default_settings = {"channel_length": 3.0, "reservoir_length": 0.8, "h0": 0.2,
                        "hump_center": 1.8, "hump_width": 0.6, "hump_height": 0.05,
                        "wall_height": 0.4, "gauges": [1.2, 2.4], "dx": 0.01, "t_end": 2.0,
                        "output_interval": 0.1}

    def check(self, s):
        lo, hi = s["hump_center"] - s["hump_width"] / 2, s["hump_center"] + s["hump_width"] / 2
        if not (s["reservoir_length"] < lo and hi < s["channel_length"]):
            raise SettingError(f"settings 'hump_center'/'hump_width': the hump ({lo:g} to {hi:g}) "
                               f"must lie between the reservoir ({s['reservoir_length']:g}) and "
                               f"the end wall ({s['channel_length']:g})")
        if s["hump_height"] >= s["wall_height"] or s["h0"] >= s["wall_height"]:
            raise SettingError("settings 'hump_height' and 'h0' must be below 'wall_height'")

    def bed_vertices(self, s):
        """The bed: flat, a cosine bump sampled every dx/2, flat."""
        c, w, a = s["hump_center"], s["hump_width"], s["hump_height"]
        xh = np.linspace(c - w / 2, c + w / 2, max(int(w / (0.5 * s["dx"])), 8) + 1)
        yh = 0.5 * a * (1.0 + np.cos(2.0 * np.pi * (xh - c) / w))
        return np.vstack([[0.0, 0.0], np.column_stack([xh, yh]), [s["channel_length"], 0.0]])

    def bed_elevation(self, s, x):
        return bed_profile(self.bed_vertices(s), x)

    def create_particles(self, s):
        dx, L, Hw = s["dx"], s["channel_length"], s["wall_height"]
        line = np.vstack([[[0.0, Hw]], self.bed_vertices(s), [[L, Hw]]])   # fluid on the left
        walls = wall_with_dummies(line, dx, s["n_dummy"])
        fluid = fluid_block(0.0, s["reservoir_length"], 0.0, s["h0"], dx)
        m = (s["n_dummy"] + 2) * dx
        return assemble(fluid, [walls], dx, domain=(-m, L + m, -m, 2.0 * Hw + m), outlines=[line])

    def gauges(self, s):
        return {f"x={x:g}": x for x in s["gauges"]}

    def gravity_scale(self, s):
        return s["h0"]


def step_by_hand(scene, s, n_steps=20):
    """Build a solver and step it yourself; the fields come back as numpy arrays."""
    from app.runner import make_solver
    solver, ps, _ = make_solver(scene, s)
    for _ in range(n_steps):
        info = solver.step()
    st = solver.state()                                 # x, v, p, rho, kind, alive, ...
    fluid = st["kind"] == 0
    return info, float(st["p"][fluid].max()), float(st["x"][fluid, 0].max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--out", default="runs/custom_hump")
    a = ap.parse_args(argv)

    from app.output import read_csv
    from app.plots import save_figure
    from app.runner import run_scene
    from app.simulation import TimeInterval
    import matplotlib.pyplot as plt

    scene = CosineHumpChannel()
    s = scene.resolve({"dx": a.dx, "t_end": a.t_end})

    info, p_max, x_front = step_by_hand(scene, s)
    print(f"by hand: {info.step} steps to t = {info.t:.4f} s, largest pressure {p_max:.0f} Pa, "
          f"front at x = {x_front:.3f} m")

    # a callback of our own: the fluid's kinetic energy every 0.05 s of simulated time
    energy = []
    callbacks = {"energy": (lambda sim: energy.append((sim.solver.t, sim.last_info.kinetic_energy
                                                       if sim.last_info else 0.0)),
                            TimeInterval(0.05))}
    summary = run_scene(scene, s, a.out, force=True, quiet=True, extra_callbacks=callbacks)
    print(f"run: {summary['steps']} steps, {summary['wall_time_s']:.1f} s wall, "
          f"largest kinetic energy {max(e for _, e in energy):.3f} J/m")

    g = read_csv(os.path.join(a.out, "gauges.csv"))
    name = "x=2.4" if "x=2.4" in g else [k for k in g if k != "t"][-1]
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(g["t"], g[name] - scene.bed_elevation(s, float(name[2:])), "b-")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"depth at {name} m [m]")
    save_figure(fig, os.path.join(a.out, "gauge.png"))
    print(f"wrote {os.path.join(a.out, 'gauge.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
