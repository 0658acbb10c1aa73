"""Force-law refinement of the contact: free fall + exact penetration + rest.

The final step of :func:`fitting.locate_impact`: a nonlinear least-squares fit
of the whole track around the contact with the exact trajectory of Eq. 1,
whose parameters (k/m, 1/d1) are nuisance parameters here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ._fit_core import correlated_covariance, fit_correlated_noise
from ._segment_noise import ContactNoise
from ._trajectory import _one_trajectory

__all__ = ["MovingTrack", "ContactGuess", "RefinedContact", "force_law_refinement"]


@dataclass(frozen=True)
class MovingTrack:
    """A track as the refinement sees it.

    Attributes
    ----------
    t, z, w : (n,) ndarray
        Times [s], positions [cm] and weights 1/sigma [1/cm].
    g : float, cm/s^2
    first : int
        First moving sample (after an initial rest).
    i_rest : int
        First sample of the final rest (n if none).
    z_end : float, cm
        Rest level at the end.
    estimated_noise : bool
        Whether the position errors were estimated (not given).
    noise_model : TrackNoise or None
        The track's position-error covariance stated by its maker (None: a
        correlated-noise model is fitted to the refinement's residuals).
    """

    t: np.ndarray
    z: np.ndarray
    w: np.ndarray
    g: float
    first: int
    i_rest: int
    z_end: float
    estimated_noise: bool
    noise_model: object | None = None


@dataclass(frozen=True)
class ContactGuess:
    """Change-point estimates that start the refinement (``t_release`` NaN if not held)."""

    t_contact: float
    z_contact: float
    v0: float
    t_release: float = math.nan


@dataclass(frozen=True)
class RefinedContact:
    """The force-law refinement's contact.

    Attributes
    ----------
    t_contact, t_contact_err : float, s
    z_contact, z_contact_err : float, cm
        Errors from the covariance under the track's stated error model
        (``MovingTrack.noise_model``) or else a correlated-noise model fitted
        to the residuals (``fitting._fit_core.fit_correlated_noise``):
        velocimetry's position errors wander with print irregularities.
    v0, v0_err : float, cm/s
    t_release : float, s
        NaN when the rod was not held.
    chi2 : float
        Weighted residual sum of squares.
    n_window : int
        Samples in the fitted window.
    noise : ContactNoise
        The position-noise model used (stated or fitted) and ``z_contact``'s linear response
        to the track's positions (for errors propagated into a speed fit).
    """

    t_contact: float
    z_contact: float
    v0: float
    v0_err: float
    t_contact_err: float
    t_release: float
    chi2: float
    n_window: int
    z_contact_err: float
    noise: ContactNoise | None = None


def force_law_refinement(track: MovingTrack, guess: ContactGuess) -> RefinedContact | None:
    """Least-squares fit of free fall + exact force-law penetration + rest.

    Parameters are ``(t_c, z_c, v0 or delta, ln(k/m), c L)``; the free fall is
    untied (``z_c + v_c tau - g tau^2/2``) or, for a held rod, tied to rest at
    ``t_r = t_c - delta`` with ``v0 = g delta``. Returns None when every
    start fails.
    """
    t, z, w, g = track.t, track.z, track.w, track.g
    first, i_rest, z_end = track.first, track.i_rest, track.z_end
    estimated_noise = track.estimated_noise
    t_c, z_c, v0, t_r = guess.t_contact, guess.z_contact, guess.v0, guess.t_release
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
        # untied: (t_c, z_c, v_c, ...); held: (t_r, z_r, delta, ...), the
        # well-determined rest-to-fall onset plus the (maybe flat) fall time
        first_time, first_z, third, log_kappa, cl = p
        if held:
            delta = third
            tr, tc = first_time, first_time + delta
            vc, zc = -g * delta, first_z - 0.5 * g * delta * delta
        else:
            tc, zc, vc = first_time, first_z, third
        out = np.empty_like(tt)
        pre = tt < tc
        tau = tt[pre] - tc
        out[pre] = zc + vc * tau - 0.5 * g * tau * tau
        if held:
            out[tt < tr] = first_z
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
        t_c, z_c = t_c - third0, z_c + 0.5 * g * third0 * third0  # -> (t_r, z_r)
        bounds = ([-np.inf, -np.inf, 0.0, -np.inf, 0.0], np.inf)
    else:
        third0 = -v0
        bounds = ([-np.inf, -np.inf, -np.inf, -np.inf, 0.0], [np.inf, np.inf, 0.0, np.inf, np.inf])
    best = None
    x_scale = np.array([dt, 1e-3 * length, (dt if held else max(v0, 1.0) * 1e-2), 0.1, 0.1])
    starts = [(t_c, third0, 0.1), (t_c, third0, 2.0)]
    if held and third0 > 0:
        # released at the surface (delta = 0) is a separate basin
        starts.append((t_c, 0.0, 0.1))
    for tc0, th0, cl0 in starts:
        x0 = np.array([tc0, z_c, th0, math.log(kappa0), cl0])
        x0 = np.clip(x0, np.array(bounds[0]) + 0.0, np.array(bounds[1], dtype=float) + 0.0)
        try:
            res = least_squares(residual, x0, bounds=bounds, x_scale=x_scale,
                                diff_step=1e-7, max_nfev=200)
        except (ValueError, FloatingPointError, OverflowError):
            continue
        if best is None or res.cost < best.cost:
            best = res
    if best is None or not np.isfinite(best.cost):
        return None
    chi2 = 2.0 * best.cost
    # column-equilibrated inverse: (t_c, delta) are strongly correlated for a
    # held rod and a plain pseudo-inverse would drop that flat direction
    norms = np.linalg.norm(best.jac, axis=0)
    norms[norms == 0] = 1.0
    scaled = best.jac / norms
    try:
        cov = np.linalg.inv(scaled.T @ scaled) / np.outer(norms, norms)
    except np.linalg.LinAlgError:
        # a stop before the first sample after contact leaves the drag
        # parameters unconstrained (zero columns): they carry no information
        cov = np.linalg.pinv(scaled.T @ scaled) / np.outer(norms, norms)
    # velocimetry's position errors wander slowly (print irregularities over
    # 5-20 ms, RMS 0.1-0.2 um on the demo's drops) and the fit absorbs most of
    # that wander into the contact, so the residuals alone (a redchi x tau
    # inflation) understated the contact's error 1.4-2.4x at 3-50 cm: a noise
    # model (white + two exponentials) fitted to the residuals' lag sums *as
    # the fit leaves them*, and the parameters' covariance under it
    plain = cov
    # the track's own error model when its maker stated one (fitting._track_noise.TrackNoise)
    noise_model = track.noise_model
    if noise_model is None:
        noise_model = fit_correlated_noise(best.jac, best.fun, ww)
    cov = correlated_covariance(best.jac, ww, noise_model, start=lo)
    first_time, first_z, third = (float(x) for x in best.x[:3])
    if held:
        tr, tc = first_time, first_time + third
        zc = first_z - 0.5 * g * third * third
        delta_err = math.sqrt(max(cov[2, 2], 0.0))
        # the fall time can be nearly degenerate with the start of the
        # penetration (slow, light projectiles) and chi2 is far from quadratic
        # near delta = 0: use the profile likelihood (others re-fitted) instead
        delta_err = max(delta_err if third > 3.0 * delta_err else 0.0,
                        _profile_half_width(residual, best, bounds, x_scale, chi2, dt)
                        * math.sqrt(max(cov[2, 2], 0.0) / plain[2, 2]) if plain[2, 2] > 0 else math.inf)
        v0_fit, v0_err = g * third, g * delta_err
        tc_err = math.sqrt(max(cov[0, 0], 0.0) + delta_err**2)
        gd = g * third
        zc_var = cov[1, 1] + gd * gd * delta_err**2 - 2.0 * gd * cov[1, 2]
    else:
        tc, zc = first_time, first_z
        v0_fit, v0_err = -third, math.sqrt(max(cov[2, 2], 0.0))
        tc_err = math.sqrt(max(cov[0, 0], 0.0))
        tr = math.nan
        zc_var = cov[1, 1]
    zc_err = math.sqrt(max(zc_var, cov[1, 1], 0.0))
    # z_contact's linear response to the positions: d p = plain J' diag(ww) d z
    grad = np.zeros(best.x.size)
    grad[1] = 1.0
    if held:
        grad[2] = -g * third  # z_c = z_r - g delta^2 / 2
    response = ((grad @ plain) @ best.jac.T) * ww
    return RefinedContact(t_contact=tc, z_contact=zc, v0=v0_fit, v0_err=v0_err, t_contact_err=tc_err,
                          t_release=tr, chi2=chi2, n_window=int(tt.size), z_contact_err=zc_err,
                          noise=ContactNoise(noise_model, int(lo), response))


def _profile_half_width(residual, best, bounds, x_scale, chi2_min: float, dt: float) -> float:
    """Delta chi2 = 1 half-width in delta (parameter 2) of the profile chi2.

    The other parameters are re-fitted at each trial delta (warm start);
    steps grow geometrically from dt/4 and the crossing is interpolated in
    sqrt(Delta chi2). Both sides are tried (down only above 0); their mean is
    returned, or the upward side alone at the bound.
    """
    others = [0, 1, 3, 4]
    lower = np.array(bounds[0], dtype=float)[others]
    upper = np.broadcast_to(np.array(bounds[1], dtype=float), (5,))[others]
    x_best = np.array(best.x, dtype=float)
    widths = []
    for sign in (1.0, -1.0):
        h_prev, root_prev, start = 0.0, 0.0, x_best[others]
        h = dt / 4.0
        for _ in range(14):
            delta = x_best[2] + sign * h
            if delta < 0:
                break

            def reduced(y, delta=delta):
                p = x_best.copy()
                p[others] = y
                p[2] = delta
                return residual(p)

            res = least_squares(reduced, np.clip(start, lower, upper), bounds=(lower, upper),
                                x_scale=x_scale[others], diff_step=1e-7, max_nfev=60)
            root = math.sqrt(max(2.0 * res.cost - chi2_min, 0.0))
            if root >= 1.0:
                widths.append(h_prev + (h - h_prev) * (1.0 - root_prev) / max(root - root_prev, 1e-12))
                break
            h_prev, root_prev, start = h, root, res.x
            h *= 2.0
    return float(np.mean(widths)) if widths else math.inf
