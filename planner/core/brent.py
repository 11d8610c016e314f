"""Bounded scalar minimisation, the same answer as scipy's
``minimize_scalar(method="bounded")``.

It is scipy's ``_minimize_scalar_bounded`` (Brent's method: golden sections and
parabolic steps inside [lo, hi]) without its printing and result object, step for step,
so the point and the value it returns are scipy's bit for bit
(``tests/test_assignment.py`` holds it to that). Ported so that ``parallax check`` does
not import ``scipy.optimize``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))


def bounded_minimum(
    func: Callable[[float], float],
    lo: float,
    hi: float,
    *,
    xatol: float = 1e-5,
    maxiter: int = 500,
) -> tuple[float, float]:
    """(x, f(x)): a local minimum of ``func`` on [lo, hi] to ``xatol``."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError("Optimization bounds must be finite scalars.")
    if lo > hi:
        raise ValueError("The lower bound exceeds the upper bound.")
    a, b = lo, hi
    fulc = a + _GOLDEN * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    fx = func(xf)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while np.abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        rat, e = _step(a, b, xf, fx, nfc, fnfc, fulc, ffulc, xm, tol1, tol2, rat, e)
        si = np.sign(rat) + (rat == 0)
        x = xf + si * np.maximum(np.abs(rat), tol1)
        fu = func(x)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):  # noqa: PLR1714, SIM109
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxiter:
            break
    return float(xf), float(fx)


def _step(a, b, xf, fx, nfc, fnfc, fulc, ffulc, xm, tol1, tol2, rat, e):
    """The next step (rat, e): parabolic when the parabola is acceptable, else golden."""
    if np.abs(e) > tol1:
        r = (xf - nfc) * (fx - ffulc)
        q = (xf - fulc) * (fx - fnfc)
        p = (xf - fulc) * q - (xf - nfc) * r
        q = 2.0 * (q - r)
        if q > 0.0:
            p = -p
        q = np.abs(q)
        r = e
        e = rat
        if (np.abs(p) < np.abs(0.5 * q * r)) and (p > q * (a - xf)) and (p < q * (b - xf)):
            rat = (p + 0.0) / q
            x = xf + rat
            if ((x - a) < tol2) or ((b - x) < tol2):
                si = np.sign(xm - xf) + ((xm - xf) == 0)
                rat = tol1 * si
            return rat, e
    e = a - xf if xf >= xm else b - xf
    return _GOLDEN * e, e
