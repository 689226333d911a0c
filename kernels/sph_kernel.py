"""Cubic spline kernel (Monaghan 1992), 2D, support 2h (method.md, "SPH discretisation").

Both a numpy version (geometry checks, gauges, tests) and Taichi functions (the step).
"""
import math

import numpy as np

SIGMA_2D = 10.0 / (7.0 * math.pi)


def w_numpy(r, h):
    """W(r, h) of the 2D cubic spline: 10/(7 pi h^2) (1 - 1.5q^2 + 0.75q^3) for q < 1,
    10/(28 pi h^2) (2 - q)^3 for 1 <= q < 2, 0 beyond (q = r/h)."""
    q = np.asarray(r, dtype=np.float64) / h
    s = SIGMA_2D / h ** 2
    return np.where(q < 1.0, s * (1.0 - 1.5 * q ** 2 + 0.75 * q ** 3),
                    np.where(q < 2.0, s * 0.25 * (2.0 - q) ** 3, 0.0))


def dwdr_numpy(r, h):
    """dW/dr of the 2D cubic spline."""
    q = np.asarray(r, dtype=np.float64) / h
    s = SIGMA_2D / h ** 3
    return np.where(q < 1.0, s * (-3.0 * q + 2.25 * q ** 2),
                    np.where(q < 2.0, -s * 0.75 * (2.0 - q) ** 2, 0.0))


# det of the kernel-correction matrix B = sum_j V_j (r_j - r_i) (x) grad W_ij (Bonet & Lok
# 1999; the identity in a full support) below which a particle's support is too sparse or
# one-sided to carry a gradient: the corrected gradient (kernels/corrector.py) and the PPE's
# hydrostatic first-order term (kernels/ppe.py) are then left off
GRADIENT_SUPPORT_DET = 0.25


def make_taichi_kernel_funcs():
    """Taichi versions, created on demand so that importing this module needs no Taichi."""
    import taichi as ti

    @ti.func
    def w_cubic(r, h):
        q = r / h
        s = SIGMA_2D / (h * h)
        w = 0.0 * q
        if q < 1.0:
            w = s * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
        elif q < 2.0:
            w = s * 0.25 * (2.0 - q) ** 3
        return w

    @ti.func
    def dwdr_cubic(r, h):
        q = r / h
        s = SIGMA_2D / (h * h * h)
        d = 0.0 * q
        if q < 1.0:
            d = s * (-3.0 * q + 2.25 * q * q)
        elif q < 2.0:
            d = -s * 0.75 * (2.0 - q) ** 2
        return d

    return w_cubic, dwdr_cubic
