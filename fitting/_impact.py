"""Impact segmentation of a measured track: release, contact, stop.

The track ``z(t)`` (up positive, any origin) is modelled piecewise, with only
what the data needs:

* optional initial rest (rod held) at ``z_r`` until the release ``t_r``;
* free fall with fixed ``g`` (``z = A + B t - g t^2/2``; tied to rest at the
  release when the rod was held) until the contact ``t_c``;
* penetration: the free-fall parabola continued plus a smooth correction
  ``c2 tau^2 + c3 tau^3 + c4 tau^4`` (``tau = t - t_c``) over a short window,
  which is the local (Taylor) form of the force-law trajectory with the
  acceleration jump ``v0^2/d1`` at contact and continuous position and speed;
* final rest at ``z_f`` after the stop ``t_s``, approached as
  ``z_f + a (t_s - t)^2`` (the speed reaches zero linearly in time).

For fixed change times the models are linear in their coefficients, so each
change time is the minimiser of a least-squares profile (grid, then bounded
scalar refinement); its uncertainty comes from the curvature of that profile.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy.optimize import least_squares, minimize, minimize_scalar

from ._checks import check_finite, check_positive
from ._errors import ImpactNotFound
from ._trajectory import _one_trajectory

__all__ = ["Impact", "locate_impact"]

_MIN_SAMPLES = 8
_REST_SIGMAS = 5.0


@dataclass(frozen=True)
class Impact:
    """Where and when a projectile hit the surface and stopped.

    Attributes
    ----------
    t_contact_s, t_contact_err_s : float, s
        Contact time (on the track's clock) and its 1-sigma uncertainty.
    z_contact_cm : float, cm
        Track position at contact; defines the surface ``z = 0``
        (depth = ``z_contact_cm - z_cm``).
    v0_cm_s, v0_err_cm_s : float, cm/s
        Impact speed (>= 0, downward) and its 1-sigma uncertainty.
    contact_index : int
        First sample at or after contact.
    stop_index : int
        First sample at rest after the stop (``len(t_s)`` if never).
    t_stop_s : float, s
        Time the speed reaches zero (``inf`` if the track ends moving).
    depth_cm : float, cm
        Final penetration depth (depth at the last sample if never stopped).
    stopped : bool
        Whether a final rest was found.
    t_release_s : float, s
        Release time when the track starts at rest, else NaN.
    noise_cm : float, cm
        Position noise used (given ``z_err_cm`` median, or estimated).
    rms_residual_cm : float, cm
        RMS residual of the piecewise model around the contact.
    """

    t_contact_s: float
    t_contact_err_s: float
    z_contact_cm: float
    v0_cm_s: float
    v0_err_cm_s: float
    contact_index: int
    stop_index: int
    t_stop_s: float
    depth_cm: float
    stopped: bool
    t_release_s: float
    noise_cm: float
    rms_residual_cm: float

    def to_dict(self) -> dict:
        """JSON-safe dict of the fields (inf and NaN become None)."""
        out = {}
        for key, value in asdict(self).items():
            if isinstance(value, float) and not math.isfinite(value):
                value = None
            out[key] = value
        return out


def _estimate_noise(z: np.ndarray) -> float:
    """Robust white-noise sigma from third differences (var = 20 sigma^2)."""
    if z.size < 8:
        return 0.0
    third = np.diff(z, 3)
    mad = np.median(np.abs(third - np.median(third)))
    return float(1.4826 * mad / math.sqrt(20.0))


def _run_length_from(z: np.ndarray, tol: np.ndarray, level: float, *, from_end: bool) -> int:
    """Length of the leading (or trailing) run with |z - level| <= tol."""
    inside = np.abs(z - level) <= tol
    if from_end:
        inside = inside[::-1]
    if inside.all():
        return inside.size
    return int(np.argmin(inside))


class _Linear:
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


def _contact_model(t, z, w, t_c, t_r, g):
    """Design of the free fall + penetration model at contact time ``t_c``.

    Returns (sse, v_contact, z_contact, var_v) for the window samples.
    """
    tau = np.clip(t - t_c, 0.0, None)
    post = t >= t_c
    scale = max(float(np.max(tau)), 1e-300)
    u = tau / scale
    columns = [u**2, u**3, u**4]
    if math.isnan(t_r):
        target = z + 0.5 * g * t * t
        design = np.column_stack([np.ones_like(t), t - t_c] + columns)
        sse, coef, cov = _Linear.solve(design, target, w)
        z_c = coef[0] - 0.5 * g * t_c * t_c
        v_c = coef[1] - g * t_c
        return sse, v_c, z_c, float(cov[1, 1]), int(post.sum())
    fall = np.clip(t - t_r, 0.0, None)
    target = z + 0.5 * g * fall * fall
    design = np.column_stack([np.ones_like(t)] + columns)
    sse, coef, cov = _Linear.solve(design, target, w)
    dt = max(t_c - t_r, 0.0)
    return sse, -g * dt, coef[0] - 0.5 * g * dt * dt, 0.0, int(post.sum())


def _profile_minimum(func, lo: float, hi: float, n_grid: int = 60):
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


def _curvature_sigma(func, x0: float, f0: float, step: float) -> float:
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


def locate_impact(t_s, z_cm, *, z_err_cm=None, g=980.0) -> Impact:
    """Find contact, impact speed and stop in a measured position track.

    Parameters
    ----------
    t_s : (n,) ndarray of float, s
        Sample times, strictly increasing.
    z_cm : (n,) ndarray of float, cm
        Position, up positive, any origin (for example displacement since frame 0).
    z_err_cm : float or (n,) ndarray of float, cm, optional
        Position 1-sigma errors; estimated from the data when omitted.
    g : float, cm/s^2

    Returns
    -------
    Impact
        Contact time/position/speed with uncertainties, stop and depth.

    Raises
    ------
    ValueError
        For mismatched, too short (< 8), non-finite or non-increasing input.
    ImpactNotFound
        When the track never moves.

    Notes
    -----
    Free fall with fixed ``g`` before contact, a local Taylor form of the
    force law after it (module docstring); works from ``v0 = 0`` (released at
    the surface: the track starts at rest) to several hundred cm/s. The
    contact is the change point minimising the weighted residual; its
    uncertainty (and that of ``v0``) comes from the chi-square profile
    (``Delta chi2 = 1``) combined with the linear covariance of ``v0``.

    Examples
    --------
    >>> t = np.linspace(-0.05, 0.0, 51)
    >>> impact = locate_impact(np.r_[t, t[-1] + 1e-3 * np.arange(1, 41)],
    ...                        np.r_[-100 * t - 490 * t**2, np.zeros(40)])
    >>> bool(abs(impact.v0_cm_s - 100.0) < 5.0)
    True
    """
    t = check_finite(t_s, "t_s")
    z = check_finite(z_cm, "z_cm")
    g = float(check_positive(g, "g"))
    if t.ndim != 1 or z.shape != t.shape:
        raise ValueError(f"`t_s` and `z_cm` must be 1-d of equal length, got {t.shape} and {z.shape}")
    n = t.size
    if n < _MIN_SAMPLES:
        raise ValueError(f"`t_s` must have at least {_MIN_SAMPLES} samples, got {n}")
    if not np.all(np.diff(t) > 0):
        raise ValueError("`t_s` must be strictly increasing")
    if z_err_cm is None:
        sigma = _estimate_noise(z)
        span = float(np.ptp(z))
        sigma = max(sigma, 1e-9 * max(span, 1e-12))
        err = np.full(n, sigma)
    else:
        err = np.broadcast_to(check_positive(z_err_cm, "z_err_cm"), (n,)).astype(float)
        sigma = float(np.median(err))
    w = 1.0 / err
    if np.ptp(z) <= 10 * sigma:
        raise ImpactNotFound("`z_cm` never moves beyond its noise: no impact in the track")

    tail = max(3, n // 50)
    tol = _REST_SIGMAS * err
    z_end = float(np.median(z[-tail:]))
    n_rest_end = _run_length_from(z, tol, z_end, from_end=True)
    stopped = n_rest_end >= tail
    z_start = float(np.median(z[:tail]))
    n_rest_start = _run_length_from(z, tol, z_start, from_end=False)
    held = n_rest_start >= 3
    i_move = n_rest_start if held else 0
    i_rest = n - n_rest_end if stopped else n

    # --- release (held rod): z = z_r - H(t - t_r) g/2 (t - t_r)^2 near the onset
    t_r = math.nan
    if held:
        drop = z_start - z
        lo_i = max(0, i_move - max(20, i_move // 2))
        onset_end = i_move + int(np.argmax(drop[i_move:] > max(200 * sigma, 1e-3 * np.ptp(z)))) + 1
        onset_end = min(max(onset_end, i_move + 4), n)
        sl = slice(lo_i, onset_end)

        def release_sse(tr):
            fall = np.clip(t[sl] - tr, 0.0, None)
            sse, _, _ = _Linear.solve(np.ones((fall.size, 1)), z[sl] + 0.5 * g * fall**2, w[sl])
            return sse

        t_r, _ = _profile_minimum(release_sse, t[lo_i], t[min(i_move + 1, n - 1)])

    # --- coarse contact: first sample where free fall (fixed g) stops fitting
    first = i_move
    y = z + 0.5 * g * (np.clip(t - t_r, 0, None) if held else t) ** 2
    j0 = _coarse_contact(t, y, w, first, i_rest, held)

    # --- refined contact in a window of samples around the coarse estimate
    t_c, sse, v_c, z_c, var_v, sl = _refine_contact(t, z, w, g, t_r, first, j0, i_rest, sigma)
    span = t[min(sl.stop, n) - 1] - t[sl.start]
    if held:
        t_r, t_c, sse, v0, v0_err, t_c_err, z_c = _refine_held(t[sl], z[sl], w[sl], g, t_r, t_c,
                                                            float(np.median(np.diff(t))))
    else:
        def contact_chi2(tc):
            return _contact_model(t[sl], z[sl], w[sl], tc, t_r, g)[0]

        t_c_err = _curvature_sigma(contact_chi2, t_c, sse, 1e-4 * span)
        v0 = -v_c
        h = 1e-6 * span
        dv = (_contact_model(t[sl], z[sl], w[sl], t_c + h, t_r, g)[1]
              - _contact_model(t[sl], z[sl], w[sl], t_c - h, t_r, g)[1]) / (2 * h)
        v0_err = math.sqrt(var_v + (dv * t_c_err) ** 2) if math.isfinite(t_c_err) else math.inf
    v0 = max(v0, 0.0)
    refined = _force_law_refinement(t, z, w, g, t_c, z_c, v0, t_r if held else math.nan,
                                    first, i_rest, z_end, estimated_noise=z_err_cm is None)
    if refined is not None:
        t_c, z_c, v0, v0_err, t_c_err, t_r_fit, sse, n_window = refined
        if held:
            t_r = t_r_fit
    else:
        n_window = sl.stop - sl.start
    contact_index = int(np.searchsorted(t, t_c, side="left"))
    rms = math.sqrt(sse / max(n_window, 1)) * sigma

    # --- stop: z_f + a (t_s - t)^2 before the stop, z_f after
    if stopped:
        t_stop, z_f = _refine_stop(t, z, w, i_rest, contact_index, z_contact=z_c)
        stop_index = int(np.searchsorted(t, t_stop, side="left"))
        depth = z_c - z_f
    else:
        t_stop, stop_index, depth = math.inf, n, z_c - float(z[-1])
    return Impact(
        t_contact_s=float(t_c), t_contact_err_s=float(t_c_err), z_contact_cm=float(z_c),
        v0_cm_s=float(v0), v0_err_cm_s=float(v0_err), contact_index=contact_index,
        stop_index=min(max(stop_index, contact_index), n), t_stop_s=float(t_stop),
        depth_cm=float(depth), stopped=bool(stopped), t_release_s=float(t_r),
        noise_cm=float(sigma), rms_residual_cm=float(rms),
    )


def _coarse_contact(t, y, w, first, i_rest, held) -> int:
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


def _refine_contact(t, z, w, g, t_r, first, j0, i_rest, sigma):
    """Bounded change-point search for the contact; two passes re-centre the window."""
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
            return _contact_model(t[sl], z[sl], w[sl], tc, t_r, g)[0]

        back = max(centre - max(6, 2 * half_post), start + (2 if math.isnan(t_r) else 0))
        lo = max(t[min(back, n - 1)], lo_t)
        hi = t[min(centre + 2, sl.stop - 4)]
        if hi <= lo:
            hi = lo + 1e-12 * max(abs(lo), 1.0)
        t_c, sse = _profile_minimum(chi2, lo, hi)
        _, v_c, z_c, var_v, _ = _contact_model(t[sl], z[sl], w[sl], t_c, t_r, g)
        result = (t_c, sse, v_c, z_c, var_v, sl)
        new_centre = int(np.searchsorted(t, t_c))
        if abs(new_centre - centre) <= 1:
            break
        centre = new_centre
    return result


def _force_law_refinement(t, z, w, g, t_c, z_c, v0, t_r, first, i_rest, z_end, *,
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
            v0_err = g * _one_sided_step(lambda d: 2.0 * least_squares_cost(residual, best.x, 2, d),
                                         chi2, third, dt)
        tr = tc - third
    else:
        v0_fit, v0_err = -third, math.sqrt(max(cov[2, 2], 0.0))
        tr = math.nan
    return tc, zc, v0_fit, v0_err, math.sqrt(max(cov[0, 0], 0.0)), tr, chi2, tt.size


def least_squares_cost(residual, x, index, value):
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


def _refine_held(t, z, w, g, t_r, t_c, dt):
    """Joint (release, contact) change points for a held rod; v0 = g (t_c - t_r).

    Returns (t_r, t_c, chi2, v0, v0_err, t_c_err, z_c); errors from the
    numerical Hessian of chi2 in (t_r, t_c - t_r).
    """

    def chi2(p):
        return _contact_model(t, z, w, p[0] + abs(p[1]), p[0], g)[0]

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
    z_c = _contact_model(t, z, w, t_r + delta, t_r, g)[2]
    return t_r, t_r + delta, f0, g * delta, g * math.sqrt(var_delta), math.sqrt(var_tc), z_c


def _refine_stop(t, z, w, i_rest, contact_index, *, z_contact):
    """Stop time and rest level from z_f + a H(t_s - t)(t_s - t)^2 near the end."""
    n = t.size
    z_f0 = float(np.median(z[i_rest:]))
    travel = max(abs(z_contact - z_f0), 1e-300)
    # samples within ~5% of the travel before the rest, plus the rest
    near = np.flatnonzero((np.abs(z[contact_index:i_rest] - z_f0) <= 0.05 * travel))
    start = contact_index + (int(near[0]) if near.size else max(i_rest - contact_index - 6, 0))
    start = max(min(start, i_rest - 4), contact_index)
    sl = slice(start, n)
    tt, zz, ww = t[sl], z[sl], w[sl]

    def chi2(ts):
        before = np.clip(ts - tt, 0.0, None) ** 2
        return _Linear.solve(np.column_stack([np.ones_like(tt), before]), zz, ww)[0]

    hi = t[min(i_rest + max(3, (n - i_rest) // 4), n - 1)]
    t_stop, _ = _profile_minimum(chi2, t[start], hi)
    before = np.clip(t_stop - tt, 0.0, None) ** 2
    coef = _Linear.solve(np.column_stack([np.ones_like(tt), before]), zz, ww)[1]
    return t_stop, float(coef[0])
