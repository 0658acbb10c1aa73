"""A speed fit's errors propagated from the position track's noise.

Through the camera pipeline the fitted speeds are not independent
measurements: each is a local-polynomial derivative of ~20 positions, the
depths are the same positions subtracted from the contact position, and the
contact position is itself a fit to the same track. All three are linear in
the track's position errors ``dz``, whose covariance ``Sigma`` (white plus
exponentially correlated parts) :func:`fitting.locate_impact` fits to its
contact fit's residuals. So the speed fit's parameter error is a linear
function of ``dz`` too, and its covariance follows exactly (to first order)
as ``B Y Sigma Y' B`` (``B`` the inverse information of the weighted fit,
``Y = J' dr/dz``), with no inflation factor: the derivative filter's
anti-correlation (speed noise that integrates to position noise, so smooth
parameters are much better determined than a white or tau-inflated model
says) and the contact's correlation with the nearby depths (a shared
position error that cancels in ``z_contact - z``) are both in it.

:func:`segment_noise` builds the description of one segment
(:class:`SegmentNoise`); ``fit_trial(segment_noise=...)`` uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ._checks import check_finite, check_positive
from ._fit_core import CorrelatedNoise, _w_and_grad
from ._track_noise import TrackNoise

__all__ = ["ContactNoise", "SegmentNoise", "segment_noise", "propagated_meat"]


@dataclass(frozen=True, eq=False)
class ContactNoise:
    """The track's position noise near the contact and the contact's response to it.

    Attributes
    ----------
    model : CorrelatedNoise or TrackNoise
        Position-error model (cm^2): the track's stated ``TrackNoise`` (over
        the whole track) or a stationary ``CorrelatedNoise`` (lags in
        samples) fitted to the force-law contact fit's residuals; either
        applies its covariance with ``times(x, start)``.
    start : int
        Track sample of ``weights[0]``.
    weights : (n,) ndarray of float
        ``d z_contact / d z[start + j]``: the contact position's linear
        response to the track's positions (sums to 1: a common shift of the
        track shifts the contact with it).
    """

    model: CorrelatedNoise | TrackNoise
    start: int
    weights: np.ndarray


@dataclass(frozen=True, eq=False)
class SegmentNoise:
    """How a segment's depths and speeds depend on the track's position errors.

    Built by :func:`segment_noise`; pass it as ``fit_trial(segment_noise=...)``.

    Attributes
    ----------
    indices : (m,) ndarray of int
        Track sample of each segment sample (``depth = z_contact - z[indices]``).
    filter_start : (m,) ndarray of int
        First track sample of each speed's local-polynomial window.
    filter_weights : (m, window) ndarray of float, 1/s
        ``d speed_i / d z[filter_start_i + j]`` (speed = -dz/dt).
    contact : ContactNoise
        The position-noise model and the contact position's response.
    """

    indices: np.ndarray
    filter_start: np.ndarray
    filter_weights: np.ndarray
    contact: ContactNoise

    @property
    def size(self) -> int:
        """Number of segment samples."""
        return int(self.indices.size)

    @cached_property
    def depth_origin_err_cm(self) -> float:
        """1-sigma error [cm] of the depths' common origin: the contact relative to the segment.

        ``sqrt(w' Sigma w)`` with ``w = a - mean_i e_i`` (``a`` the contact's
        response, ``e_i`` the segment sample of depth i): the error of
        ``z_contact - mean(z[indices])``, the part of the depth errors
        ``a.dz - dz[i]`` common to the whole segment. A shift of the whole
        track (the origin's error) and the slow walk of the track's error
        over the segment cancel in it, as they do in the depths; the
        absolute ``Impact.z_contact_err_cm`` holds them. The fits use it as
        the width of the depth offset's prior when this noise is given
        (``fit_trial(segment_noise=...)``): a prior's width only weights
        the fit, its error is propagated through ``a`` either way.
        """
        contact = self.contact
        lo = int(min(contact.start, self.indices.min()))
        hi = int(max(contact.start + contact.weights.size, self.indices.max() + 1))
        w = np.zeros((hi - lo, 1))
        w[contact.start - lo:contact.start - lo + contact.weights.size, 0] += contact.weights
        np.add.at(w[:, 0], self.indices - lo, -1.0 / self.indices.size)
        var = float((w.T @ contact.model.times(w, lo))[0, 0])
        return math.sqrt(max(var, 0.0))


def _derivative_rows(t: np.ndarray, weight: np.ndarray, rows: np.ndarray, window: int, order: int):
    """First-derivative weights of the local polynomial at ``rows`` (velocimetry's definition).

    Degree ``order``, ``window`` nearest samples in index (centred, shifted
    inward at the ends), weighted least squares with ``weight`` on the true
    times; returns ``(start, coefficients)`` with ``dy/dt[i] = sum_j
    coefficients[i, j] y[start[i] + j]``.
    """
    n = t.size
    start = np.clip(rows - window // 2, 0, n - window)
    idx = start[:, None] + np.arange(window)[None, :]
    scale = (t[-1] - t[0]) / max(n - 1, 1) * window / 2.0
    tau = (t[idx] - t[rows, None]) / scale
    vander = tau[..., None] ** np.arange(order + 1)
    w = weight[idx]
    vw = vander * w[..., None]
    normal = np.einsum("nwi,nwj->nij", vw, vander)
    normal += 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(order + 1)
    slope = np.linalg.solve(normal, np.broadcast_to(np.eye(order + 1)[1], (rows.size, order + 1))[..., None])
    coef = np.einsum("np,nwp->nw", slope[..., 0], vw) / scale
    return start, coef


def segment_noise(impact, t_s, indices, *, window: int, order: int = 3, z_err_cm=None) -> SegmentNoise:
    """Describe how a segment's depths and speeds derive from a track's positions.

    Parameters
    ----------
    impact : Impact
        :func:`fitting.locate_impact`'s result for the track (it carries the
        track's position-noise model and the contact's response to it).
    t_s : (n,) ndarray of float, s
        The track times given to ``locate_impact``.
    indices : (m,) ndarray of int
        Track sample of each segment sample, increasing
        (``depth_cm = z_contact_cm - z_cm[indices]``).
    window, order : int
        The local polynomial that made the speeds from ``z_cm`` (samples per
        fit, degree), as ``velocimetry.local_polynomial``.
    z_err_cm : (n,) ndarray of float, cm, optional
        The position errors that weighted the local polynomial (uniform
        weights when omitted).

    Returns
    -------
    SegmentNoise

    Raises
    ------
    ValueError
        For a failed contact refinement (no noise model in ``impact``),
        mismatched shapes, indices out of range or not increasing, or a bad
        window or order.

    Examples
    --------
    >>> from fitting import impact_trajectory, locate_impact
    >>> t = np.linspace(-0.05, 0.0, 501)
    >>> t = np.r_[t, t[-1] + 1e-4 * np.arange(1, 401)]
    >>> s, _ = impact_trajectory(np.clip(t, 0, None), 150.0, m=70.0, k=6e4, d1=3.0)
    >>> z = np.where(t < 0, -150 * t - 490 * t**2, -s) + 1e-5 * np.random.default_rng(0).standard_normal(t.size)
    >>> impact = locate_impact(t, z, z_err_cm=1e-5)
    >>> noise = segment_noise(impact, t, np.arange(520, 800), window=21)
    >>> bool(np.allclose(noise.filter_weights.sum(axis=1), 0.0, atol=1e-6 * 1e4))
    True
    """
    contact = getattr(impact, "position_noise", None)
    if not isinstance(contact, ContactNoise):
        raise ValueError("`impact` has no position-noise model (its force-law contact refinement "
                         "failed): fit without `segment_noise`")
    t = check_finite(t_s, "t_s")
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"`t_s` must be 1-d with at least 2 samples, got shape {t.shape}")
    idx = np.asarray(indices)
    if idx.ndim != 1 or idx.size < 1 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"`indices` must be a 1-d array of integers, got {idx.dtype} of shape {idx.shape}")
    if idx[0] < 0 or idx[-1] >= t.size or np.any(np.diff(idx) <= 0):
        raise ValueError(f"`indices` must be increasing track samples in [0, {t.size}), "
                         f"got {idx[0]}..{idx[-1]}")
    if contact.start + contact.weights.size > t.size:
        raise ValueError(f"`t_s` has {t.size} samples, fewer than the track `impact` was located on")
    if isinstance(window, bool) or int(window) != window or window < 2:
        raise ValueError(f"`window` must be an integer >= 2, got {window}")
    if isinstance(order, bool) or int(order) != order or order < 1:
        raise ValueError(f"`order` must be an integer >= 1, got {order}")
    window = int(min(window, t.size))
    order = int(min(order, window - 1))
    if z_err_cm is None:
        weight = np.ones(t.size)
    else:
        err = check_positive(z_err_cm, "z_err_cm")
        if err.shape != t.shape:
            raise ValueError(f"`z_err_cm` must have the shape of `t_s` {t.shape}, got {err.shape}")
        weight = 1.0 / err**2
    start, coef = _derivative_rows(t, weight, idx.astype(np.int64), window, order)
    return SegmentNoise(idx.astype(np.int64), start, -coef, contact)  # speed = -dz/dt


def propagated_meat(noise: SegmentNoise, mask: np.ndarray, jac_speed: np.ndarray, err: np.ndarray,
                    jac_prior: np.ndarray | None, prior_err: float | None, slope: np.ndarray) -> np.ndarray:
    """``Y Sigma Y'`` for one trial: the covariance of ``J' r`` under the track's position noise.

    Parameters
    ----------
    noise : SegmentNoise
    mask : (m,) bool
        Segment samples that are fitted (the rows of ``jac_speed``).
    jac_speed : (k, p) ndarray
        Jacobian of the weighted speed residuals ``(u_model - u)/err``.
    err : (k,) ndarray
        The speed errors that weighted those rows.
    jac_prior : (1, p) ndarray or None
        The depth offset's prior row (None without a depth offset).
    prior_err : float or None, cm
        That prior's 1-sigma width.
    slope : (k,) ndarray, 1/s
        ``du/ds`` of the model at the fitted samples.

    Notes
    -----
    At the true parameters the residual's error is ``u'(s) d_depth -
    d_speed`` with ``d_speed = S dz`` (the filter rows) and ``d_depth =
    a.dz - dz[i]`` (``a`` the contact's response); with a depth offset the
    offset's true value is ``-a.dz`` and its prior row's error is ``-a.dz /
    prior_err``, so the speed rows lose the ``a.dz`` term.
    """
    idx = noise.indices[mask]
    f_start = noise.filter_start[mask]
    f_w = noise.filter_weights[mask]
    contact = noise.contact
    window = f_w.shape[1]
    lo = int(min(f_start.min(), idx.min(), contact.start))
    hi = int(max(f_start.max() + window, idx.max() + 1, contact.start + contact.weights.size))
    p = jac_speed.shape[1]
    c = jac_speed / err[:, None]                      # (k, p): d(J'r)/d(row's unweighted error)
    y = np.zeros((hi - lo, p))
    cols = (f_start - lo)[:, None] + np.arange(window)[None, :]
    np.add.at(y, cols.ravel(), -(f_w[..., None] * c[:, None, :]).reshape(-1, p))
    np.add.at(y, idx - lo, -slope[:, None] * c)
    a_cols = slice(contact.start - lo, contact.start - lo + contact.weights.size)
    if jac_prior is not None:
        y[a_cols] -= np.outer(contact.weights, jac_prior[0]) / prior_err
    else:
        y[a_cols] += np.outer(contact.weights, slope @ c)
    return y.T @ contact.model.times(y, lo)


def model_slope(s: np.ndarray, p: float, kappa: float, c: float, grav: float, m: float) -> np.ndarray:
    """``du/ds`` of Eq. 2 at depths ``s`` (Eq. 1: ``u du/ds = grav - c u^2 - kappa s``)."""
    w = _w_and_grad(s, p, kappa, c, grav, m)[0]
    u = np.sqrt(np.maximum(w, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(u > 0, (grav - c * w - kappa * s) / u, 0.0)
