"""Force-law refinement of the contact: free fall + exact penetration + rest.

The final step of :func:`fitting.locate_impact`: a nonlinear least-squares fit
of the whole track around the contact with the exact trajectory of Eq. 1,
whose parameters (k/m, 1/d1) are nuisance parameters here.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ._trajectory import _one_trajectory

__all__ = ["force_law_refinement"]


def force_law_refinement(t, z, w, g, t_c, z_c, v0, t_r, first, i_rest, z_end, *,
                          estimated_noise):
    """Least-squares fit of free fall + exact force-law penetration + rest.

    Parameters are ``(t_c, z_c, v0 or delta, ln(k/m), c L)``; the free fall is
    untied (``z_c + v_c tau - g tau^2/2``) or, for a held rod, tied to rest at
    ``t_r = t_c - delta`` with ``v0 = g delta``. Returns
    ``(t_c, z_c, v0, v0_err, t_c_err, t_r, chi2, n)`` or None on failure.
    """
    n = t.size
    held = not math.isnan(t_r)
    i_c = int(np.searchsorted(t, t_c))
    lo = max(0 if held else first, i_c - 2000)
    hi = min(n, i_rest + max(10, (n - i_rest) // 2)) if i_rest < n else n
    tt, zz, ww = t[lo:hi], z[lo:hi], w[lo:hi]
    depth_guess = max(z_c - z_end, 1e-6 * max(abs(z_c), 1.0)) if i_rest < n else max(np.ptp(zz), 1e-6)
    length = depth_guess
    kappa0 = max((2.0 * g * depth_guess + v0 * v0) / depth_guess**2, 1e-12)
    dt = float(np.median(np.diff(tt)))

    def model(p):
        tc, zc, third, log_kappa, cl = p
        if held:
            delta = third
            vc, tr = -g * delta, tc - delta
        else:
            vc = third
        out = np.empty_like(tt)
        pre = tt < tc
        tau = tt[pre] - tc
        out[pre] = zc + vc * tau - 0.5 * g * tau * tau
        if held:
            rest = tt < tr
            out[rest] = zc + 0.5 * g * delta * delta
        post = ~pre
        if post.any():
            depth, _ = _one_trajectory(tt[post] - tc, -vc, math.exp(log_kappa), cl / length, g,
                                       rtol=1e-9)
            out[post] = zc - depth
        return out

    def residual(p):
        return (model(p) - zz) * ww

    if held:
        third0 = max(v0 / g, 0.0)
        bounds = ([-np.inf, -np.inf, 0.0, -np.inf, 0.0], np.inf)
    else:
        third0 = -v0
        bounds = ([-np.inf, -np.inf, -np.inf, -np.inf, 0.0], [np.inf, np.inf, 0.0, np.inf, np.inf])
    best = None
    for cl0 in (0.1, 2.0):
        x0 = np.array([t_c, z_c, third0, math.log(kappa0), cl0])
        x0 = np.clip(x0, np.array(bounds[0]) + 0.0, np.array(bounds[1], dtype=float) + 0.0)
        try:
            res = least_squares(residual, x0, bounds=bounds, x_scale=np.array(
                [dt, 1e-3 * length, (dt if held else max(v0, 1.0) * 1e-2), 0.1, 0.1]),
                diff_step=1e-7, max_nfev=200)
        except (ValueError, FloatingPointError):
            continue
        if best is None or res.cost < best.cost:
            best = res
    if best is None or not np.isfinite(best.cost):
        return None
    chi2 = 2.0 * best.cost
    dof = max(tt.size - 5, 1)
    try:
        cov = np.linalg.pinv(best.jac.T @ best.jac)
    except np.linalg.LinAlgError:
        return None
    if estimated_noise:
        cov = cov * max(chi2 / dof, 1.0)
    tc, zc, third = (float(x) for x in best.x[:3])
    if held:
        v0_fit, v0_err = g * third, g * math.sqrt(max(cov[2, 2], 0.0))
        if not third > 3.0 * math.sqrt(max(cov[2, 2], 0.0)):
            # at the bound delta = 0 (release at the surface) chi2 grows like
            # delta^4: quote the one-sided Delta chi2 = 1 step in delta instead
            v0_err = g * _one_sided_step(lambda d: 2.0 * _cost_with(residual, best.x, 2, d),
                                         chi2, third, dt)
        tr = tc - third
    else:
        v0_fit, v0_err = -third, math.sqrt(max(cov[2, 2], 0.0))
        tr = math.nan
    return tc, zc, v0_fit, v0_err, math.sqrt(max(cov[0, 0], 0.0)), tr, chi2, tt.size


def _cost_with(residual, x, index, value):
    """Half the chi-square with parameter ``index`` set to ``value``."""
    p = np.array(x, dtype=float)
    p[index] = value
    r = residual(p)
    return 0.5 * float(r @ r)


def _one_sided_step(chi2_at, chi2_best: float, x_best: float, scale: float) -> float:
    """Smallest h > 0 with chi2(x_best + h) >= chi2_best + 1 (bisection in log h)."""
    lo, hi = 0.0, scale
    for _ in range(40):
        if chi2_at(x_best + hi) >= chi2_best + 1.0:
            break
        lo, hi = hi, hi * 2.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        if chi2_at(x_best + mid) >= chi2_best + 1.0:
            hi = mid
        else:
            lo = mid
    return hi


