"""A 1D shallow-water reference for the sill case, for docs/notes/2026-12-25_sill_friction_swe_reference.md.

Not part of the app: a study script.  It runs the flume of scenes/sill.yaml with a
finite-volume model and scores it against the gauges the way scenes/sill.py scores a run:
RMS depth error and the arrival at 0.02 m above the start.  The model:
- HLL fluxes with Audusse et al. (2004)'s hydrostatic reconstruction over the bed;
- 1 cm cells, reflecting ends, CFL 0.45;
- friction applied implicitly: Manning's n, or the depth-averaged law of the wall (the law
  of the wall at y = h/e, Keulegan's form), smooth or rough with ks;
- optionally a gate lifted at a constant speed: flow passes under it, and the gate holds
  the rest of the reservoir's pressure.

    python docs/notes/2026-12-25_swe_reference.py --friction manning --n 0.0125
    python docs/notes/2026-12-25_swe_reference.py --friction rough --ks 0.0011 --t-open 0.3
"""
import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
from scenes.sill import measured_depths  # noqa: E402

G = 9.81
L, GATE, H0, TOE, BASE, SILL_H, POOL = 38.0, 15.5, 0.75, 25.5, 6.0, 0.4, 0.15
GAUGES = (19.5, 25.5, 28.5, 35.5)


def bed(x):
    crest = TOE + BASE / 2
    return np.clip(SILL_H * (1.0 - np.abs(x - crest) / (BASE / 2)), 0.0, None)


def hll(hl, hr, ul, ur):
    cl, cr = np.sqrt(G * hl), np.sqrt(G * hr)
    sl, sr = np.minimum(ul - cl, ur - cr), np.maximum(ul + cl, ur + cr)
    fl0, fr0 = hl * ul, hr * ur
    fl1, fr1 = hl * ul * ul + 0.5 * G * hl ** 2, hr * ur * ur + 0.5 * G * hr ** 2
    den = np.maximum(sr - sl, 1e-12)
    f0 = (sr * fl0 - sl * fr0 + sl * sr * (hr - hl)) / den
    f1 = (sr * fl1 - sl * fr1 + sl * sr * (hr * ur - hl * ul)) / den
    f0 = np.where(sl >= 0, fl0, np.where(sr <= 0, fr0, f0))
    f1 = np.where(sl >= 0, fl1, np.where(sr <= 0, fr1, f1))
    return f0, f1


def friction_rate(h, q, friction, n, ks, nu=1e-6, kappa=0.41, E=8.4):
    """c in dq/dt = -c q (0 where dry)."""
    hh = np.maximum(h, 1e-5)
    U = np.abs(q) / hh
    if friction == "manning":
        c = G * n ** 2 * U / hh ** (4.0 / 3.0)
    elif friction == "none":
        c = np.zeros_like(h)
    else:
        if friction == "rough":
            us = kappa * U / np.maximum(np.log(30.0 * (hh / np.e) / ks), 1.0)
        else:
            us = np.maximum(0.05 * U, 1e-9)
            for _ in range(30):
                us = (us + kappa * U) / (np.log(np.maximum(E * (hh / np.e) * us / nu, 2.72)) + 1.0)
        c = us ** 2 / np.maximum(U, 1e-9) / hh
    return np.where(h > 1e-5, c, 0.0)


def run(friction="manning", n=0.0125, ks=0.0011, t_open=0.0, cells=3800, t_end=40.0,
        sample=0.02):
    dx = L / cells
    x = (np.arange(cells) + 0.5) * dx
    z = bed(x)
    eta = np.where(x < GATE, H0, np.where(x > TOE + BASE / 2, np.maximum(POOL, z), z))
    h, q = np.maximum(eta - z, 0.0), np.zeros(cells)
    gi = [int(g / dx) for g in GAUGES]
    kf = int(round(GATE / dx))        # the face between cells kf-1 and kf
    t, T, H, next_t = 0.0, [0.0], [[h[i] for i in gi]], sample
    while t < t_end:
        u = np.where(h > 1e-6, q / np.maximum(h, 1e-6), 0.0)
        dt = 0.45 * dx / max(np.max(np.abs(u) + np.sqrt(G * h)), 1e-3)
        hp = np.concatenate([[h[0]], h, [h[-1]]])
        up = np.concatenate([[-u[0]], u, [-u[-1]]])
        zp = np.concatenate([[z[0]], z, [z[-1]]])
        zf = np.maximum(zp[:-1], zp[1:])
        hl, hr = np.maximum(0.0, hp[:-1] + zp[:-1] - zf), np.maximum(0.0, hp[1:] + zp[1:] - zf)
        f0, f1 = hll(hl, hr, up[:-1], up[1:])
        gate_push = 0.0
        if t_open > 0.0 and t < t_open:
            a = H0 * t / t_open                       # the opening under the gate
            ha, hb = min(hl[kf], a), min(hr[kf], a)
            g0, g1 = hll(np.array([ha]), np.array([hb]), up[kf:kf + 1], up[kf + 1:kf + 2])
            f0[kf], f1[kf] = g0[0], g1[0]
            gate_push = 0.5 * G * (hl[kf] ** 2 - ha ** 2)
        src_l = 0.5 * G * (hp[1:-1] ** 2 - hr[:-1] ** 2)   # Audusse's bed source terms
        src_r = 0.5 * G * (hp[1:-1] ** 2 - hl[1:] ** 2)
        if gate_push:
            q[kf - 1] -= dt / dx * gate_push
        h = np.maximum(h - dt / dx * (f0[1:] - f0[:-1]), 0.0)
        q = q - dt / dx * (f1[1:] - f1[:-1]) - dt / dx * (src_r - src_l)
        q = np.where(h > 1e-5, q / (1.0 + dt * friction_rate(h, q, friction, n, ks)), 0.0)
        t += dt
        if t >= next_t:
            T.append(t)
            H.append([h[i] for i in gi])
            next_t += sample
    return np.array(T), np.array(H)


def score(T, H):
    out = {}
    for k, (name, (_, tm, hm)) in enumerate(measured_depths().items()):
        rms = float(np.sqrt(np.mean((np.interp(tm, T, H[:, k]) - hm) ** 2)))
        above = np.flatnonzero(H[:, k] > H[0, k] + 0.02)
        out[name] = (rms, float(T[above[0]]) if len(above) else None)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--friction", choices=["none", "manning", "smooth", "rough"],
                    default="manning")
    ap.add_argument("--n", type=float, default=0.0125, help="Manning's n [s m^-1/3]")
    ap.add_argument("--ks", type=float, default=0.0011, help="rough law's ks [m]")
    ap.add_argument("--t-open", type=float, default=0.0,
                    help="the gate's lifting time to the reservoir's depth [s]; 0: instant")
    a = ap.parse_args()
    for name, (rms, arr) in score(*run(a.friction, a.n, a.ks, a.t_open)).items():
        print(f"{name}: RMS {rms:.4f} m, arrival {arr if arr is None else round(arr, 2)} s")
