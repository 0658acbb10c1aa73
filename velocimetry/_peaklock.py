"""Peak locking: a shift error periodic in the shift's sub-pixel phase, found from the track's smoothness.

The rod-map model has a blind direction. Every row of a frame sees the map
at the same sub-pixel phase ``frac(-d_i)``, so a map warped by a
one-pixel-periodic function, ``R~(u) = R(u - e(frac u))``, together with
shifts in error by ``e(frac d_i)``, explains the frames exactly as well as
the true map and shifts (the classic PIV peak locking). Only a map too
coarse to carry the warp avoids it, and such a map cannot follow sharp
printed edges (edge blur of ~0.3 px: the 85 cm drop and the dropped-frames
scene were 1.75-2.9x the bound at 1 knot/px, all of it a ~3 mpx sine in the
sub-pixel phase). What the frames cannot decide, the motion does: the
rod's trajectory is smooth in time, and ``e(frac d)`` oscillates once per
pixel travelled. So the error is fitted as a few harmonics of the sub-pixel
phase, ``sum_h alpha_h cos(2 pi h d) + beta_h sin(2 pi h d)``, with
coefficients that vary slowly along the track (linear hats every ``span``
samples: the error depends on the part of the map in view and on the motion
blur), to the residuals of a local polynomial (Savitzky-Golay) smoother of
the shifts; the regressors go through the same smoother, so its partial
following of slow oscillations is accounted for. Where the rod moves too
slowly for the oscillation to stand out (at rest the error is a constant,
not identified by the motion; in slow motion it drifts with the phase)
a Gaussian prior of ``prior_px`` on the coefficients keeps the correction
near 0, and a random-walk prior between knots (``step_px``, scaled down
with the travel between them: at a rest the part of the print in view, and
so the locking, stays the same) lets a weakly seen stretch take its
neighbours' values. (A weaker prior, 30 mpx, would
correct a rest as the motion next to it, but it amplifies the noise of a
slow track: 13 mpx error for a rod creeping 3 px in 400 frames.) Frames far from the
smooth track (an impact inside the window) are down-weighted (Huber, one
re-fit).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solveh_banded


def smoother_weights(t_s: np.ndarray, window: int, order: int):
    """Start index (n,) and value weights (n, window) of the local-polynomial smoother.

    ``smooth[i] = sum_k weights[i, k] y[start[i] + k]`` (unweighted fit of
    degree ``order`` to the ``window`` nearest samples on the true times).
    Windows of evenly spaced samples share their weights (one solve per
    position in the window); only windows with a gap are solved one by one.
    """
    t = np.asarray(t_s, dtype=float)
    n = t.size
    window = int(min(window, n))
    order = int(min(order, window - 1))
    start = np.clip(np.arange(n) - window // 2, 0, n - window)
    scale = max((t[-1] - t[0]) / max(n - 1, 1) * window / 2.0, 1e-300)
    powers = np.arange(order + 1)

    def solve(tau):  # (m, window) offsets / scale -> (m, window) weights of the value
        vander = tau[..., None] ** powers
        normal = np.einsum("nwi,nwj->nij", vander, vander)
        normal += 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(order + 1)
        return np.linalg.solve(normal, np.transpose(vander, (0, 2, 1)))[:, 0, :]

    dt = np.diff(t)
    step = float(np.median(dt)) if dt.size else 1.0
    uneven = np.concatenate([[0], np.cumsum(np.abs(dt - step) > 1e-9 * abs(step))])
    even = uneven[start + window - 1] == uneven[start]  # no gap inside the window
    out = np.empty((n, window))
    position = np.arange(n) - start
    if even.any():
        lags = np.arange(window)[None, :] - np.arange(window)[:, None]  # [position, k]
        table = solve(lags * (step / scale))
        out[even] = table[position[even]]
    rest = np.flatnonzero(~even)
    for first in range(0, rest.size, 8192):
        rows = rest[first : first + 8192]
        idx = start[rows, None] + np.arange(window)[None, :]
        out[rows] = solve((t[idx] - t[rows, None]) / scale)
    return start, out


def smoother_residual(start: np.ndarray, weights: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``y`` minus its local-polynomial smooth; ``y`` is (n,) or (n, c)."""
    smooth = np.zeros_like(y, dtype=float)
    w = weights if y.ndim == 1 else weights[:, :, None]
    for k in range(weights.shape[1]):
        smooth += w[:, k] * y[start + k]
    return y - smooth


def _hats(n: int, span: float):
    """Knot count, and each sample's left knot and weight of the linear hats (knots every ~span samples)."""
    count = max(2, int(np.ceil((n - 1) / span)) + 1)
    step = (n - 1.0) / (count - 1)
    position = np.arange(n) / step
    left = np.minimum(np.floor(position).astype(np.int64), count - 2)
    return count, left, position - left


def _local_basis(phases, left, frac, rows, first_knot, knots):
    """Basis columns (len(rows), knots * q) of ``rows`` for the knots first_knot.. (knot-major)."""
    q = phases.shape[1]
    out = np.zeros((rows.size, knots, q))
    j = left[rows] - first_knot
    at = np.arange(rows.size)
    out[at, j] = (1.0 - frac[rows])[:, None] * phases[rows]
    out[at, j + 1] = frac[rows][:, None] * phases[rows]
    return out.reshape(rows.size, knots * q)


def _quadratic(precision, b, left, q, count, *, window=32, margin=16):
    """``b_i^T C b_i`` with ``C = precision^-1``, ``b_i`` on the knots left_i, left_i + 1.

    The inverse is taken over windows of ``window`` knots (plus ``margin``
    on each side; exact when the whole fits one window): correlations along
    the chain of knots decay, so the marginal blocks are those of the
    whole inverse.
    """
    out = np.empty(b.shape[0])
    for first in range(0, count - 1, window):
        lo, hi = max(0, first - margin), min(count, first + window + 1 + margin)
        cov = np.linalg.inv(precision[lo * q : hi * q, lo * q : hi * q])
        rows = np.flatnonzero((left >= first) & (left < first + window))
        cols = np.concatenate([(left[rows, None] - lo) * q + np.arange(q),
                               (left[rows, None] + 1 - lo) * q + np.arange(q)], axis=1)
        out[rows] = np.einsum("ni,nij,nj->n", b[rows], cov[cols[:, :, None], cols[:, None, :]], b[rows])
    return out


def _walk_share(smooth_px, count, n, step_travel_px, *, floor=1e-4):
    """Per interval between knots: the random walk's variance in units of step_px^2 (see
    peak_locking's ``step_travel_px``), from the smoothed track's travel between the knots."""
    if step_travel_px is None:
        return np.ones(count - 1)
    knots = np.linspace(0.0, n - 1.0, count)
    travel = np.abs(np.diff(np.interp(knots, np.arange(n), smooth_px)))
    return np.clip(travel / float(step_travel_px), floor, 1.0)


def _banded_quadratic(upper, b, left, q, count):
    """``b_i^T C b_i`` with ``C`` the inverse of the banded matrix ``upper`` (solveh_banded's
    upper form), ``b_i`` on the knots left_i, left_i + 1: the whole inverse by one banded
    solve (O(size^2 x band), exact), then each knot pair's (2q, 2q) block."""
    size = upper.shape[1]
    cov = solveh_banded(upper, np.eye(size), check_finite=False)
    idx = (np.arange(count - 1)[:, None] * q + np.arange(2 * q)[None, :])  # (count - 1, 2q)
    blocks = cov[idx[:, :, None], idx[:, None, :]]
    out = np.empty(b.shape[0])
    # ``left`` is non-decreasing: the samples of each knot pair are one run
    edges = np.searchsorted(left, np.arange(count))
    for knot in np.flatnonzero(np.diff(edges) > 0):
        lo, hi = edges[knot], edges[knot + 1]
        out[lo:hi] = np.einsum("ni,ni->n", b[lo:hi] @ blocks[knot], b[lo:hi])
    return out


def peak_locking(t_s, shift_px, err_px, *, window: int = 15, order: int = 2, harmonics: int = 2,
                 span: float = 128.0, prior_px: float = 0.003, step_px: float = 0.0005,
                 step_travel_px: float | None = 64.0, huber: float = 4.0, with_error: bool = False):
    """The sub-pixel-phase error of the shifts (px, (n,)), to be subtracted.

    Parameters
    ----------
    t_s : (n,) ndarray, s
        Strictly increasing times of the samples.
    shift_px, err_px : (n,) ndarray, px
        Measured shifts and their 1-sigma errors (finite).
    window, order : int
        Local polynomial of the smoothness model.
    harmonics : int
        Harmonics of the sub-pixel phase fitted.
    span : float
        Samples between the knots of the coefficients' linear hats (at most
        512 knots: longer tracks get longer spans).
    prior_px, step_px : float
        Gaussian prior (1 sigma) of each coefficient, and of the difference
        between neighbouring knots' coefficients (a weakly seen stretch of
        the track takes its neighbours' error).
    step_travel_px : float or None
        The locking belongs to the part of the print in view, which changes
        only as the rod moves: between knots that the (smoothed) track
        travels less than this between, the coefficients' difference has
        variance ``step_px^2 * travel / step_travel_px`` (a rest's knots
        keep the coefficients of the motion next to it, evaluated at the
        rest's own sub-pixel phase, and so does their error); ``step_px``
        beyond. None: ``step_px`` between every pair of knots.
    huber : float
        Residuals beyond this many sigma are down-weighted.
    with_error : bool
        Also return the correction's 1-sigma error at each sample.

    Returns
    -------
    correction_px : (n,) ndarray
        ``shift_px - correction_px`` is the corrected track; zeros for fewer
        than ``4 * window`` samples.
    correction_err_px : (n,) ndarray
        With ``with_error``: the locking the correction may have missed at
        each sample: the locking's size (the RMS correction net of the
        fit's own noise) where the motion identifies it (the posterior
        variance under a quarter of the prior's), times the square root of the share of the prior variance
        the motion left unexplained: ~0 where the rod moves and at a rest
        next to the motion (its coefficients carry over, see
        ``step_travel_px``), up to the locking's full size where the motion
        says nothing (a rod that never moves, or a rest far from any motion
        with ``step_travel_px=None``). Common to neighbouring samples: a slow
        error.

    Notes
    -----
    The normal matrix is banded (the hats and the smoother are local), so
    the fit is accumulated in blocks of rows and solved as a band: the cost
    is linear in the number of samples.
    """
    d = np.asarray(shift_px, dtype=float)
    n = d.size
    if n < 4 * window:
        return (np.zeros(n), np.zeros(n)) if with_error else np.zeros(n)
    window = int(window)
    start, weights = smoother_weights(t_s, window, order)
    count, left, frac = _hats(n, max(float(span), (n - 1) / 511.0))
    phase = 2.0 * np.pi * d
    phases = np.stack([f(h * phase) for h in range(1, harmonics + 1) for f in (np.cos, np.sin)], axis=1)
    q = phases.shape[1]
    size = count * q
    resid = smoother_residual(start, weights, d)
    err = np.asarray(err_px, dtype=float)
    # the smoother's residual of white noise has variance ~ (1 - own weight) err^2
    own = weights[np.arange(n), np.arange(n) - start]
    w = 1.0 / np.maximum(err, 1e-9) / np.sqrt(np.maximum(1.0 - own, 0.05))
    walk = np.diff(np.eye(count), axis=0)
    precision = 1.0 / (step_px**2 * _walk_share(d - resid, count, n, step_travel_px))  # per interval
    chain = walk.T @ (walk * precision[:, None]) + np.eye(count) / prior_px**2  # tridiagonal
    prior = np.kron(chain, np.eye(q))  # knot-major
    block = max(256, int(4 * span))
    fitted = []  # per block of rows: the rows, their regressors through the smoother, their columns
    for first in range(0, n, block):
        rows = np.arange(first, min(first + block, n))
        lo, hi = int(start[rows[0]]), int(start[rows[-1]]) + window
        used = np.arange(lo, hi)
        k0, k1 = int(left[lo]), int(left[hi - 1]) + 1
        local = _local_basis(phases, left, frac, used, k0, k1 - k0 + 1)
        # the smoother on every column at once: each row's window of the local basis, weighted
        windows = np.lib.stride_tricks.sliding_window_view(local, window, axis=0)  # (used - w + 1, c, w)
        smooth = np.einsum("rk,rck->rc", weights[rows], windows[start[rows] - lo])
        fitted.append((rows, local[rows - lo] - smooth, slice(k0 * q, (k1 + 1) * q)))
    bandwidth = 3 * q
    for _ in range(2):  # the regressors do not depend on the weights: only the sums are redone
        normal = prior.copy()
        rhs = np.zeros(size)
        for rows, regress, cols in fitted:
            a = regress * w[rows, None]
            normal[cols, cols] += a.T @ a
            rhs[cols] += a.T @ (resid[rows] * w[rows])
        upper = np.zeros((bandwidth + 1, size))
        for off in range(bandwidth + 1):
            upper[bandwidth - off, off:] = np.diagonal(normal, off)
        coef = solveh_banded(upper, rhs, check_finite=False)
        for rows, regress, cols in fitted:
            z = (resid[rows] - regress @ coef[cols]) * w[rows]
            w[rows] *= np.minimum(1.0, huber / np.maximum(np.abs(z), 1e-12))
    coefs = coef.reshape(count, q)
    correction = np.einsum("nq,nq->n", phases, (1.0 - frac)[:, None] * coefs[left] + frac[:, None] * coefs[left + 1])
    if not with_error:
        return correction
    # the error: the posterior variance of the correction relative to its prior variance (the
    # share the motion left unexplained) times the locking's size where the motion identifies it
    b = np.concatenate([(1.0 - frac)[:, None] * phases, frac[:, None] * phases], axis=1)
    posterior = _banded_quadratic(upper, b, left, q, count)
    # the prior is kron(T, I_q) (T: the knots' tridiagonal precision), so its covariance is
    # kron(T^-1, I_q) and b^T C b needs only T^-1's diagonal and first off-diagonal
    cov = np.linalg.inv(chain)
    c_ll, c_lr, c_rr = cov[left, left], cov[left, left + 1], cov[left + 1, left + 1]
    g = 1.0 - frac
    prior_var = np.sum(phases * phases, axis=1) * (g * g * c_ll + 2.0 * g * frac * c_lr + frac * frac * c_rr)
    unexplained = posterior / np.maximum(prior_var, 1e-300)
    seen = unexplained < 0.25
    # the locking's size: the mean square correction where the motion identifies it, less the
    # correction's own noise there (a noisy fit of no locking has a non-zero RMS)
    size2 = float(np.mean(correction[seen] ** 2 - posterior[seen])) if seen.sum() > 4 * window else 0.0
    size2 = max(size2, 0.0)
    var = np.clip(unexplained, 0.0, 1.0) * size2
    return correction, np.sqrt(np.maximum(var, 0.0))
