"""Linear change-point models of a track (free fall, contact, release, stop).

For fixed change times every model here is linear in its coefficients; the
change times minimise the least-squares profile (grid, then bounded Brent).
Used by :func:`fitting.locate_impact` for its first, robust estimates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar

__all__ = [
    "Linear", "ContactModelFit", "ContactSearch", "HeldContact", "contact_model",
    "profile_minimum", "curvature_sigma", "coarse_contact", "refine_contact", "refine_held",
    "refine_stop",
]


@dataclass(frozen=True)
class ContactModelFit:
    """The free fall + penetration model at one contact time (:func:`contact_model`).

    Attributes
    ----------
    sse : float
        Weighted residual sum of squares over the window.
    v_contact : float, cm/s
        Velocity at contact (signed, < 0 while falling).
    z_contact : float, cm
        Position at contact.
    var_v : float, (cm/s)^2
        Linear variance of ``v_contact`` (0 for a held rod: v is tied to the fall time).
    n_after : int
        Window samples at or after the contact.
    """

    sse: float
    v_contact: float
    z_contact: float
    var_v: float
    n_after: int


@dataclass(frozen=True)
class ContactSearch:
    """The bounded change-point search for the contact (:func:`refine_contact`).

    Attributes: ``t_contact`` [s], ``sse``, ``v_contact`` [cm/s, signed],
    ``z_contact`` [cm], ``var_v`` [(cm/s)^2] and the sample ``window`` used.
    """

    t_contact: float
    sse: float
    v_contact: float
    z_contact: float
    var_v: float
    window: slice


@dataclass(frozen=True)
class HeldContact:
    """Joint (release, contact) change points of a held rod (:func:`refine_held`).

    Attributes: ``t_release``, ``t_contact``, ``t_contact_err`` [s], ``sse``,
    ``v0``, ``v0_err`` [cm/s, downward, v0 = g (t_contact - t_release)] and
    ``z_contact`` [cm].
    """

    t_release: float
    t_contact: float
    sse: float
    v0: float
    v0_err: float
    t_contact_err: float
    z_contact: float


class Linear:
    """Weighted linear least squares returning (sse, coefficients, covariance)."""

    @staticmethod
    def solve(design: np.ndarray, target: np.ndarray, weight: np.ndarray):
        a = design * weight[:, None]
        b = target * weight
        coef, _, rank, _ = np.linalg.lstsq(a, b, rcond=None)
        resid = b - a @ coef
        try:
            cov = np.linalg.inv(a.T @ a)
        except np.linalg.LinAlgError:
            cov = np.full((design.shape[1],) * 2, np.nan)
        return float(resid @ resid), coef, cov


def contact_model(t, z, w, t_c, t_r, g) -> ContactModelFit:
    """Fit the free fall + penetration model with the contact at ``t_c``.

    Free fall with fixed ``g`` (untied, or tied to rest at the release
    ``t_r`` when it is not NaN) plus ``c2 tau^2 + c3 tau^3 + c4 tau^4`` after
    the contact (module docstring of :mod:`fitting._impact`), weighted linear
    least squares over the window samples ``t, z, w``.
    """
    tau = np.clip(t - t_c, 0.0, None)
    post = t >= t_c
    scale = max(float(np.max(tau)), 1e-300)
    u = tau / scale
    columns = [u**2, u**3, u**4]
    if math.isnan(t_r):
        target = z + 0.5 * g * t * t
        design = np.column_stack([np.ones_like(t), t - t_c] + columns)
        sse, coef, cov = Linear.solve(design, target, w)
        z_c = coef[0] - 0.5 * g * t_c * t_c
        v_c = coef[1] - g * t_c
        return ContactModelFit(float(sse), float(v_c), float(z_c), float(cov[1, 1]), int(post.sum()))
    fall = np.clip(t - t_r, 0.0, None)
    target = z + 0.5 * g * fall * fall
    design = np.column_stack([np.ones_like(t)] + columns)
    sse, coef, cov = Linear.solve(design, target, w)
    dt = max(t_c - t_r, 0.0)
    return ContactModelFit(float(sse), -g * dt, float(coef[0] - 0.5 * g * dt * dt), 0.0, int(post.sum()))


def profile_minimum(func, lo: float, hi: float, n_grid: int = 60):
    """Grid + bounded Brent minimum of a 1-d profile; returns (x, f(x))."""
    grid = np.linspace(lo, hi, n_grid)
    values = np.array([func(x) for x in grid])
    best = int(np.argmin(values))
    a = grid[max(best - 1, 0)]
    b = grid[min(best + 1, n_grid - 1)]
    if b > a:
        res = minimize_scalar(func, bounds=(a, b), method="bounded",
                              options={"xatol": 1e-9 * max(hi - lo, 1e-300)})
        if res.fun <= values[best]:
            return float(res.x), float(res.fun)
    return float(grid[best]), float(values[best])


def curvature_sigma(func, x0: float, f0: float, step: float) -> float:
    """1-sigma from a chi-square profile: Delta chi2 = 1 (parabola through 3 points)."""
    for _ in range(30):
        fp, fm = func(x0 + step), func(x0 - step)
        curv = (fp + fm - 2 * f0) / step**2
        if fp - f0 > 0.05 or fm - f0 > 0.05 or step > 1e6:
            break
        step *= 4.0
    if not curv > 0:
        return math.inf
    return math.sqrt(2.0 / curv)


def coarse_contact(t, y, w, first, i_rest, held) -> int:
    """Last index where a line (free fall) still fits y = z + g t^2/2 within noise."""
    end = max(i_rest, first + 3)
    tt, yy, ww = t[first:end], y[first:end], w[first:end] ** 2
    if held:
        # tied to rest: y stays constant during free fall
        s0, s1, s2 = np.cumsum(ww), np.cumsum(ww * yy), np.cumsum(ww * yy * yy)
        sse = s2 - s1 * s1 / s0
        dof = np.arange(1, tt.size + 1) - 1
    else:
        s0 = np.cumsum(ww)
        st, sy = np.cumsum(ww * tt), np.cumsum(ww * yy)
        stt, sty, syy = np.cumsum(ww * tt * tt), np.cumsum(ww * tt * yy), np.cumsum(ww * yy * yy)
        det = s0 * stt - st * st
        with np.errstate(divide="ignore", invalid="ignore"):
            b = (s0 * sty - st * sy) / det
            a = (sy - b * st) / s0
            sse = syy - a * sy - b * sty
        dof = np.arange(1, tt.size + 1) - 2
    with np.errstate(divide="ignore", invalid="ignore"):
        excess = (sse - dof) / np.sqrt(2.0 * np.maximum(dof, 1))
    bad = np.flatnonzero((excess > 6.0) & (dof >= 1))
    if bad.size == 0:
        return end - 1
    return first + max(int(bad[0]) - 1, 0)


def refine_contact(t, z, w, g, t_r, first, j0, i_rest) -> ContactSearch:
    """Bounded change-point search for the contact; up to two passes re-centre the window.

    ``first``/``i_rest`` bound the moving samples, ``j0`` is the coarse
    contact index, ``t_r`` the release time (NaN when not held).
    """
    n = t.size
    moving = max(i_rest - first, 4)
    lo_t = t[first] if math.isnan(t_r) else t_r
    result = None
    centre = j0
    for _ in range(3):
        half_post = int(np.clip(0.12 * (i_rest - centre), 6, 400))
        half_pre = int(np.clip(moving, 6, 2000))
        start = max(first if math.isnan(t_r) else 0, centre - half_pre)
        stop = min(i_rest, centre + half_post + 1, n)
        stop = max(stop, start + 7)
        sl = slice(start, min(stop, n))

        def chi2(tc, sl=sl):
            return contact_model(t[sl], z[sl], w[sl], tc, t_r, g).sse

        back = max(centre - max(6, 2 * half_post), start + (2 if math.isnan(t_r) else 0))
        lo = max(t[min(back, n - 1)], lo_t)
        hi = t[min(centre + 2, sl.stop - 4)]
        if hi <= lo:
            hi = lo + 1e-12 * max(abs(lo), 1.0)
        t_c, sse = profile_minimum(chi2, lo, hi)
        at = contact_model(t[sl], z[sl], w[sl], t_c, t_r, g)
        result = ContactSearch(t_c, sse, at.v_contact, at.z_contact, at.var_v, sl)
        new_centre = int(np.searchsorted(t, t_c))
        if abs(new_centre - centre) <= 1:
            break
        centre = new_centre
    return result


def refine_held(t, z, w, g, t_r, t_c, dt) -> HeldContact:
    """Joint (release, contact) change points for a held rod; v0 = g (t_c - t_r).

    Errors from the numerical Hessian of chi2 in (t_r, t_c - t_r); ``dt``
    is the sample interval [s] (simplex and Hessian steps).
    """

    def chi2(p):
        return contact_model(t, z, w, p[0] + abs(p[1]), p[0], g).sse

    x0 = np.array([t_r, max(t_c - t_r, 0.0)])
    simplex = np.array([x0, x0 + [dt, 0.0], x0 + [0.0, dt]])
    best = None
    for start in (simplex, np.array([x0, x0 + [0.3 * dt, 0.0], x0 + [0.0, 3 * dt]])):
        res = minimize(chi2, start[0], method="Nelder-Mead",
                       options={"initial_simplex": start, "xatol": 1e-6 * dt, "fatol": 1e-6,
                                "maxiter": 2000})
        if best is None or res.fun < best.fun:
            best = res
    t_r, delta = float(best.x[0]), abs(float(best.x[1]))
    f0 = float(best.fun)
    step = 0.05 * dt
    hess = np.empty((2, 2))
    p0 = np.array([t_r, delta])
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * step, np.eye(2)[j] * step
            hess[i, j] = (chi2(p0 + ei + ej) - chi2(p0 + ei - ej) - chi2(p0 - ei + ej)
                          + chi2(p0 - ei - ej)) / (4 * step * step)
    try:
        cov = 2.0 * np.linalg.inv(hess)
        var_delta = cov[1, 1] if cov[1, 1] > 0 else math.inf
        var_tc = cov[0, 0] + cov[1, 1] + 2 * cov[0, 1]
        var_tc = var_tc if var_tc > 0 else math.inf
    except np.linalg.LinAlgError:
        var_delta = var_tc = math.inf
    z_c = contact_model(t, z, w, t_r + delta, t_r, g).z_contact
    return HeldContact(t_release=t_r, t_contact=t_r + delta, sse=f0, v0=g * delta,
                       v0_err=g * math.sqrt(var_delta), t_contact_err=math.sqrt(var_tc), z_contact=z_c)


def refine_stop(t, z, w, i_rest, contact_index, *, z_contact):
    """Stop time and rest level from z_f + a H(t_s - t)(t_s - t)^2 near the end."""
    n = t.size
    z_f0 = float(np.median(z[i_rest:]))
    travel = max(abs(z_contact - z_f0), 1e-300)
    # samples within ~5% of the travel before the rest, plus the rest
    near = np.flatnonzero(np.abs(z[contact_index:i_rest] - z_f0) <= 0.05 * travel)
    start = contact_index + (int(near[0]) if near.size else max(i_rest - contact_index - 6, 0))
    start = max(min(start, i_rest - 4), contact_index)
    sl = slice(start, n)
    tt, zz, ww = t[sl], z[sl], w[sl]

    def chi2(ts):
        before = np.clip(ts - tt, 0.0, None) ** 2
        return Linear.solve(np.column_stack([np.ones_like(tt), before]), zz, ww)[0]

    hi = t[min(i_rest + max(3, (n - i_rest) // 4), n - 1)]
    t_stop, _ = profile_minimum(chi2, t[start], hi)
    before = np.clip(t_stop - tt, 0.0, None) ** 2
    coef = Linear.solve(np.column_stack([np.ones_like(tt), before]), zz, ww)[1]
    return t_stop, float(coef[0])
