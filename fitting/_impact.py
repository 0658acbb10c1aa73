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
from dataclasses import dataclass, field, fields

import numpy as np

from ._constants import G_CM_S2
from ._changepoints import (
    Linear,
    coarse_contact,
    contact_model,
    curvature_sigma,
    profile_minimum,
    refine_contact,
    refine_held,
    refine_stop,
)
from ._checks import check_finite, check_positive
from ._errors import ImpactNotFound
from ._impact_refine import ContactGuess, MovingTrack, force_law_refinement
from ._segment_noise import ContactNoise
from ._track_noise import TrackNoise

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
    z_contact_err_cm : float, cm
        1-sigma uncertainty of ``z_contact_cm`` (NaN when the force-law
        refinement failed); pass it to ``fit_trial(depth_err_cm=...)``.
    position_noise : ContactNoise or None
        The track's position-noise model (``noise_model`` when given, else
        fitted around the contact) and the
        contact position's linear response to the positions (None when the
        force-law refinement failed); :func:`fitting.segment_noise` turns it
        into ``fit_trial(segment_noise=...)``. Not part of :meth:`to_dict`.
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
    z_contact_err_cm: float = math.nan
    position_noise: ContactNoise | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """JSON-safe dict of the scalar fields (inf and NaN become None; no ``position_noise``)."""
        out = {}
        for item in fields(self):
            if item.name == "position_noise":
                continue
            key, value = item.name, getattr(self, item.name)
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


def locate_impact(t_s, z_cm, *, z_err_cm=None, g=G_CM_S2, scale_rel_err=0.0, noise_model=None) -> Impact:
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
    scale_rel_err : float, optional
        Relative 1-sigma uncertainty of the length scale of ``z_cm``
        (``Track.scale_rel_err``: true z = measured z times ``1 + eps``, one
        eps for the track). Added to ``v0_err_cm_s`` in quadrature as
        ``v0 scale_rel_err`` (the impact speed scales with the lengths; the
        contact time does not). ``z_contact_err_cm`` is left without it: the
        fit scales the depths as a whole (``fit_trial(scale_rel_err=...)``).
        Measured slope d ln v0 / d ln scale (re-located rescaled tracks):
        0.93-1.00 for tracks that start in free fall (the camera's); ~1.2
        for a held rod, whose v0 = g x fall time with g fixed, so there the
        term is ~20% short. ``fit_trial``'s v0 error uses re-fits instead.
    noise_model : TrackNoise, optional
        The covariance of the track's position errors as the track's maker
        states it (:class:`fitting.TrackNoise` over the ``n`` samples). Then
        the contact's errors and ``position_noise`` (for
        :func:`fitting.segment_noise`) use it; without it a correlated-noise
        model (white plus two exponentials in time) is fitted to the contact
        fit's residuals, allowing for what the fit absorbs.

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
    scale_rel_err = float(check_finite(scale_rel_err, "scale_rel_err"))
    if not 0.0 <= scale_rel_err < 0.5:
        raise ValueError(f"`scale_rel_err` must be in [0, 0.5) (a relative 1-sigma scale error), "
                         f"got {scale_rel_err!r}")
    if t.ndim != 1 or z.shape != t.shape:
        raise ValueError(f"`t_s` and `z_cm` must be 1-d of equal length, got {t.shape} and {z.shape}")
    n = t.size
    if n < _MIN_SAMPLES:
        raise ValueError(f"`t_s` must have at least {_MIN_SAMPLES} samples, got {n}")
    if not np.all(np.diff(t) > 0):
        raise ValueError("`t_s` must be strictly increasing")
    if noise_model is not None:
        if not isinstance(noise_model, TrackNoise):
            raise TypeError(f"`noise_model` must be a fitting.TrackNoise or None, got {type(noise_model).__name__}")
        if noise_model.size != n:
            raise ValueError(f"`noise_model` describes {noise_model.size} samples, the track has {n}")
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
            sse, _, _ = Linear.solve(np.ones((fall.size, 1)), z[sl] + 0.5 * g * fall**2, w[sl])
            return sse

        t_r, _ = profile_minimum(release_sse, t[lo_i], t[min(i_move + 1, n - 1)])

    # --- coarse contact: first sample where free fall (fixed g) stops fitting
    first = i_move
    y = z + 0.5 * g * (np.clip(t - t_r, 0, None) if held else t) ** 2
    j0 = coarse_contact(t, y, w, first, i_rest, held)

    # --- refined contact in a window of samples around the coarse estimate
    search = refine_contact(t, z, w, g, t_r, first, j0, i_rest)
    t_c, sse, z_c, sl = search.t_contact, search.sse, search.z_contact, search.window
    span = t[min(sl.stop, n) - 1] - t[sl.start]
    if held:
        found = refine_held(t[sl], z[sl], w[sl], g, t_r, t_c, float(np.median(np.diff(t))))
        t_r, t_c, sse, v0 = found.t_release, found.t_contact, found.sse, found.v0
        v0_err, t_c_err, z_c = found.v0_err, found.t_contact_err, found.z_contact
    else:
        def contact_chi2(tc):
            return contact_model(t[sl], z[sl], w[sl], tc, t_r, g).sse

        t_c_err = curvature_sigma(contact_chi2, t_c, sse, 1e-4 * span)
        v0 = -search.v_contact
        h = 1e-6 * span
        dv = (contact_model(t[sl], z[sl], w[sl], t_c + h, t_r, g).v_contact
              - contact_model(t[sl], z[sl], w[sl], t_c - h, t_r, g).v_contact) / (2 * h)
        v0_err = (math.sqrt(search.var_v + (dv * t_c_err) ** 2) if math.isfinite(t_c_err)
                  else math.inf)
    v0 = max(v0, 0.0)
    refined = force_law_refinement(
        MovingTrack(t, z, w, g, first, i_rest, z_end, estimated_noise=z_err_cm is None,
                    noise_model=noise_model),
        ContactGuess(t_c, z_c, v0, t_r if held else math.nan),
    )
    z_c_err = math.nan
    position_noise = None
    if refined is not None:
        position_noise = refined.noise
        t_c, z_c, v0, v0_err = refined.t_contact, refined.z_contact, refined.v0, refined.v0_err
        t_c_err, sse, n_window, z_c_err = (refined.t_contact_err, refined.chi2, refined.n_window,
                                           refined.z_contact_err)
        if held:
            t_r = refined.t_release
    else:
        n_window = sl.stop - sl.start
    contact_index = int(np.searchsorted(t, t_c, side="left"))
    rms = math.sqrt(sse / max(n_window, 1)) * sigma

    # --- stop: z_f + a (t_s - t)^2 before the stop, z_f after
    if stopped:
        t_stop, z_f = refine_stop(t, z, w, i_rest, contact_index, z_contact=z_c)
        stop_index = int(np.searchsorted(t, t_stop, side="left"))
        depth = z_c - z_f
    else:
        t_stop, stop_index, depth = math.inf, n, z_c - float(z[-1])
    v0_err = math.hypot(v0_err, v0 * scale_rel_err) if scale_rel_err else v0_err
    return Impact(
        t_contact_s=float(t_c), t_contact_err_s=float(t_c_err), z_contact_cm=float(z_c),
        v0_cm_s=float(v0), v0_err_cm_s=float(v0_err), contact_index=contact_index,
        stop_index=min(max(stop_index, contact_index), n), t_stop_s=float(t_stop),
        depth_cm=float(depth), stopped=bool(stopped), t_release_s=float(t_r),
        noise_cm=float(sigma), rms_residual_cm=float(rms), z_contact_err_cm=float(z_c_err),
        position_noise=position_noise,
    )


