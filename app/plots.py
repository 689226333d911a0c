"""Figures (matplotlib, Agg backend: no display needed)."""
from __future__ import annotations

import io

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from app.output import atomic_write_bytes  # noqa: E402


def save_figure(fig, path):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_pressure(state, path, title="", outlines=(), field="p", xlim=None, ylim=None,
                  vrange=None):
    """Particles coloured by pressure [Pa] with a colour bar; walls grey, dummies light.
    vrange (lo, hi): a fixed scale on a diverging map (tension in blue); None: the 1st..99th
    percentile of this state."""
    x, kind, alive = state["x"], state["kind"], state["alive"] == 1
    fl = (kind == 0) & alive
    span = np.ptp(x[:, 0]) / max(np.ptp(x[:, 1]), 1e-9)
    fig, ax = plt.subplots(figsize=(min(16, max(6, 3 * span)), 4.5))
    ax.scatter(x[kind == 2, 0], x[kind == 2, 1], s=1, c="0.8", lw=0)
    ax.scatter(x[kind == 1, 0], x[kind == 1, 1], s=2, c="0.4", lw=0)
    vals = state[field][fl]
    # colour range from the 1st to the 99th percentile: a few outliers (a pressure spike
    # at an impact) would otherwise wash out the field; the colour bar says so
    cmap = "viridis"
    if vrange is not None:
        (lo, hi), cmap = vrange, "RdBu_r"
    else:
        lo, hi = (np.percentile(vals, [1, 99]) if len(vals) else (0.0, 1.0))
    sc = ax.scatter(x[fl, 0], x[fl, 1], s=3, c=vals, cmap=cmap, lw=0,
                    vmin=lo, vmax=max(hi, lo + 1e-12))
    cb = fig.colorbar(sc, ax=ax, extend="both")
    cb.set_label("pressure [Pa]" if field == "p" else field)
    for o in outlines:
        o = np.asarray(o)
        ax.plot(o[:, 0], o[:, 1], "k-", lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if xlim:
        ax.set_xlim(*xlim)
    if ylim:
        ax.set_ylim(*ylim)
    ax.set_title(title)
    save_figure(fig, path)


def plot_pressure_probes(table: dict, path: str, title: str = "", points=None):
    """The pressure [Pa] at each probe of pressures.csv against time, one line a probe."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    t = np.asarray(table.get("t", []))
    for name in [k for k in table if k != "t"]:
        lab = name
        if points and name in points:
            lab += f" ({points[name][0]:g}, {points[name][1]:g}) m"
        ax.plot(t, table[name], lw=1.0, label=lab)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("pressure [Pa]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    save_figure(fig, path)
