"""50-digit mpmath reference for the force-law solution (paper Eqs. 2 and 3).

Straight transcriptions of the paper's formulas evaluated with mpmath at 50
significant digits (so cancellation and over/underflow do not matter), with
the limits d1 = inf (harmonic closed form) and k = 0 (log form) written out.
"""

from __future__ import annotations

import math

import mpmath

DPS = 50


def _mp(value):
    return mpmath.mpf(float(value)) if not math.isinf(value) else mpmath.inf


def reference_depth(v0, *, m, k, d1, g=980.0, f0=0.0) -> float:
    """Final depth [cm] from Eq. 3 on W0 (or its limits), to 50 digits."""
    with mpmath.workdps(DPS):
        v0, m, k, g, f0 = (mpmath.mpf(float(x)) for x in (v0, m, k, g, f0))
        G = g - f0 / m
        if v0 == 0 and G <= 0:
            return 0.0
        if k == 0:
            if G >= 0:
                return math.inf
            if math.isinf(d1):
                return float(v0**2 / (-2 * G))
            d1 = mpmath.mpf(float(d1))
            return float(d1 / 2 * mpmath.log(1 + v0**2 / (-G * d1)))
        if math.isinf(d1):
            return float((G + mpmath.sqrt(G**2 + k * v0**2 / m)) * m / k)
    # near the branch point W0 loses the digits of 1 + e X: add them back
    extra = 0
    for _ in range(4):
        with mpmath.workdps(DPS + extra):
            result, gap = _lambert_depth(v0, m, k, d1, g, f0)
        lost = -int(mpmath.log10(gap)) if gap > 0 else DPS
        if lost < extra - 10 or lost < 5:
            return result
        extra = 2 * lost + 20
    return result


def _lambert_depth(v0, m, k, d1, g, f0):
    """Eq. 3 at the current precision: (depth, 1 + e X)."""
    v0, m, k, g, f0, d1 = (mpmath.mpf(float(x)) for x in (v0, m, k, g, f0, d1))
    G = g - f0 / m
    b = 2 * m * G / (k * d1)
    arg = (2 * m * v0**2 - 2 * m * G * d1 - k * d1**2) / (k * d1**2 * mpmath.exp(1 + b))
    w = mpmath.lambertw(arg, 0)
    assert abs(mpmath.im(w)) <= mpmath.mpf(10) ** (-30) * (1 + abs(w))
    return float(d1 / 2 * (1 + b + mpmath.re(w))), abs(1 + mpmath.e * arg)


def reference_speed(depth, v0, *, m, k, d1, g=980.0, f0=0.0) -> float:
    """Speed [cm/s] at ``depth`` from Eq. 2, to 50 digits.

    Eq. 2 cancels catastrophically for d1 >> depth, so the precision is
    doubled until two evaluations agree to 45 digits.
    """
    dps = DPS
    previous = _eq2_speed(depth, v0, m, k, d1, g, f0, dps)
    while True:
        dps *= 2
        current = _eq2_speed(depth, v0, m, k, d1, g, f0, dps)
        with mpmath.workdps(dps):
            if abs(current - previous) <= mpmath.mpf(10) ** (-45) * abs(current) or dps > 1600:
                return float(current)
        previous = current


def _eq2_speed(depth, v0, m, k, d1, g, f0, dps):
    with mpmath.workdps(dps):
        s, v0, m, k, g, f0 = (mpmath.mpf(float(x)) for x in (depth, v0, m, k, g, f0))
        G = g - f0 / m
        if math.isinf(d1):
            w = v0**2 + 2 * G * s - k / m * s**2
        else:
            d1 = mpmath.mpf(float(d1))
            e = mpmath.exp(-2 * s / d1)
            w = v0**2 * e - k * d1 * s / m + (G * d1 + k * d1**2 / (2 * m)) * (1 - e)
        return mpmath.sqrt(max(w, 0))
