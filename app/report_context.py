"""What a scene's report is handed by the app: where to write, and how.

Scenes stay plain numpy (they import neither Taichi nor app/); their `report(s, run, out)`
hook draws with `out.plt` and writes through `out`, which writes every file atomically, and
reads the run through `run` (app.runner.RunData)."""
from __future__ import annotations

import os

from app.output import atomic_write_text
from app.plots import plot_pressure, plot_pressure_probes, plt, save_figure


class ReportContext:
    """A run folder to write a report into: figures, text, the pressure plot."""

    plt = plt          # matplotlib.pyplot on the Agg backend (no display needed)

    def __init__(self, out_dir: str):
        self.dir = out_dir

    def path(self, name: str) -> str:
        return os.path.join(self.dir, name)

    def save_figure(self, fig, name: str) -> str:
        """Write fig as PNG under `name`, close it; returns the name."""
        save_figure(fig, self.path(name))
        return name

    def write_text(self, name: str, text: str) -> str:
        atomic_write_text(self.path(name), text)
        return name

    def plot_pressure(self, state: dict, name: str, **kw) -> str:
        """Particles coloured by pressure (app.plots.plot_pressure) into `name`."""
        plot_pressure(state, self.path(name), **kw)
        return name

    def plot_pressure_probes(self, table: dict, name: str, **kw) -> str:
        """Probe histories of pressures.csv (app.plots.plot_pressure_probes) into `name`."""
        plot_pressure_probes(table, self.path(name), **kw)
        return name
