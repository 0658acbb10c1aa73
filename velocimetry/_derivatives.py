"""Savitzky-Golay style local polynomials on non-uniform times, with error propagation."""

from __future__ import annotations

import numpy as np

_BLOCK = 8192


def local_polynomial(t_s, y, y_err=None, *, window: int = 21, order: int = 2):
    """Value, first and second derivative of ``y(t)`` by local polynomial fits.

    At each sample a polynomial of degree ``order`` is fitted by weighted
    least squares (weights ``1/y_err^2``) to the ``window`` nearest samples
    in index (a centred window, shifted inward at the ends), using the true
    times ``t_s``, so dropped frames are handled. Each estimate is a linear
    combination ``sum_j a_ij y_j``; its standard error is
    ``sqrt(sum_j a_ij^2 y_err_j^2)``.

    Parameters
    ----------
    t_s : (n,) array_like of float, s
        Strictly increasing times.
    y : (n,) array_like of float
        Samples (any unit; derivatives are per s and per s^2).
    y_err : (n,) array_like of float, optional
        1-sigma errors of ``y``; uniform weights (and no errors) if omitted.
    window : int
        Samples per fit (odd; reduced to ``n`` if larger).
    order : int
        Polynomial degree, 1 <= order < window (derivatives above ``order``
        are 0).

    Returns
    -------
    smooth, dy_dt, d2y_dt2, smooth_err, dy_dt_err, d2y_dt2_err : (n,) ndarray
        The errors are NaN when ``y_err`` is not given.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.array([0.0, 1.0, 2.0, 4.0, 5.0, 6.0, 7.0])  # t = 3 dropped
    >>> s, v, a, *_ = local_polynomial(t, 3.0 * t**2 - t, window=5, order=2)
    >>> bool(np.allclose(v, 6.0 * t - 1.0) and np.allclose(a, 6.0))
    True
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    n = t.size
    if y.shape != (n,) or t.ndim != 1:
        raise ValueError(f"`y` must have the shape of `t_s` ({n},), got {y.shape}")
    if isinstance(window, bool) or int(window) != window or window < 2:
        raise ValueError(f"`window` must be an integer >= 2, got {window}")
    if isinstance(order, bool) or int(order) != order or order < 1:
        raise ValueError(f"`order` must be an integer >= 1, got {order}")
    if n < 2:
        raise ValueError(f"need at least 2 samples, got {n}")
    window = int(min(window, n))
    order = int(min(order, window - 1))
    if y_err is None:
        err = np.ones(n)
        have_err = False
    else:
        err = np.asarray(y_err, dtype=float)
        if err.shape != (n,):
            raise ValueError(f"`y_err` must have shape ({n},), got {err.shape}")
        have_err = True
    weight = np.where(np.isfinite(err) & (err > 0), 1.0 / np.where(err > 0, err, 1.0) ** 2, 0.0)
    if have_err and not (weight > 0).any():
        weight = np.ones(n)
    start_all = np.clip(np.arange(n) - window // 2, 0, n - window)
    scale = (t[-1] - t[0]) / max(n - 1, 1) * window / 2.0
    powers = np.arange(order + 1)
    factors = np.array([1.0, 1.0 / scale, 2.0 / scale**2])
    values = [np.zeros(n) for _ in range(3)]
    errors = [np.full(n, np.nan) for _ in range(3)]
    dt = np.diff(t)
    step = float(np.median(dt)) if dt.size else 1.0
    uneven = np.concatenate([[0], np.cumsum(np.abs(dt - step) > 1e-9 * abs(step))])
    even = uneven[start_all + window - 1] == uneven[start_all]  # no gap inside the window
    if even.any():
        rows = np.flatnonzero(even)
        coef, var = _even_windows(t, y, weight, start_all, rows, window, order, step / scale)
        _store(values, errors, rows, coef, var, factors, order,
               have_err and ~_windowed_all(np.isfinite(err), window)[start_all[rows]])
    rest = np.flatnonzero(~even)
    for first in range(0, rest.size, _BLOCK):  # blocks of samples: memory independent of n
        rows = rest[first : first + _BLOCK]
        idx = start_all[rows, None] + np.arange(window)[None, :]
        tau = (t[idx] - t[rows, None]) / scale  # (m, window)
        vander = tau[..., None] ** powers  # (m, window, q)
        w = weight[idx]
        vw = vander * w[..., None]
        normal = np.einsum("nwi,nwj->nij", vw, vander)
        normal += 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(order + 1)
        inverse = np.linalg.inv(normal)
        coef = np.einsum("nqp,np->nq", inverse, np.einsum("nwp,nw->np", vw, y[idx]))
        _store(values, errors, rows, coef.T, np.diagonal(inverse, axis1=1, axis2=2).T, factors, order,
               have_err and ~np.isfinite(err[idx]).all(axis=1))
    return (*values, *errors)


def _store(values, errors, rows, coef, var, factors, order, unknown):
    """Write the fits' value and derivatives, (q, m) ``coef``, and their errors from the
    (q, m) diagonal ``var`` of the inverse normal matrices (unless ``unknown`` is False)."""
    for k in range(min(order, 2) + 1):
        values[k][rows] = coef[k] * factors[k]
    if unknown is not False:
        # weights 1/err^2: cov = N^-1 (V^T W E^2 W V) N^-1 = N^-1 (a non-finite error: NaN)
        for k in range(3):
            if k <= order:
                e = np.sqrt(var[k]) * abs(factors[k])
                e[unknown] = np.nan
                errors[k][rows] = e
            else:
                errors[k][rows] = 0.0


def _windowed_all(flags: np.ndarray, window: int) -> np.ndarray:
    """``flags[s : s + window].all()`` for every start s (n - window + 1,)."""
    bad = np.concatenate([[0], np.cumsum(~flags)])
    return (bad[window:] - bad[:-window]) == 0


def _even_windows(t, y, weight, start_all, rows, window, order, h):
    """The fits at ``rows``, whose windows are evenly spaced (no gap), from windowed moments.

    On an even window the offsets are ``tau = (k - c) h`` (k = 0..window-1,
    c the row's place in it), so every normal matrix and right-hand side is
    a binomial combination of the moments ``sum_k w kc^p`` and ``sum_k w y kc^p``
    (kc = k centred on the window), each one correlation along the samples:
    a few passes over the samples instead of a (window, order^2) product per
    sample. Returns the (q, m) coefficients and the (q, m) diagonal of the
    inverse normal matrices.
    """
    from math import comb

    q = order + 1
    kc = np.arange(window) - (window - 1) / 2.0
    wy = weight * y
    s = start_all[rows]
    moments = [np.correlate(weight, kc**p, mode="valid")[s] for p in range(2 * q - 1)]
    sums = [np.correlate(wy, kc**p, mode="valid")[s] for p in range(q)]
    neg = (window - 1) / 2.0 - (rows - s)  # minus the row's centred place in its window
    power = [np.ones(rows.size)]
    for _ in range(2 * q - 2):
        power.append(power[-1] * neg)
    shifted = [sum(comb(p, l) * power[p - l] * moments[l] for l in range(p + 1)) * h**p for p in range(2 * q - 1)]
    rhs = [sum(comb(i, l) * power[i - l] * sums[l] for l in range(i + 1)) * h**i for i in range(q)]
    ridge = 1e-12 * sum(shifted[2 * i] for i in range(q))
    if q == 3:
        (c00, c01, c02, c11, c12, c22), det = symmetric_adjugate3(
            shifted[0] + ridge, shifted[1], shifted[2], shifted[2] + ridge, shifted[3], shifted[4] + ridge)
        inv_det = 1.0 / det
        cof = ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))
        coef = np.stack([(cof[i][0] * rhs[0] + cof[i][1] * rhs[1] + cof[i][2] * rhs[2]) * inv_det
                         for i in range(3)])
        return coef, np.stack([c00 * inv_det, c11 * inv_det, c22 * inv_det])
    normal = np.empty((rows.size, q, q))
    for i in range(q):
        for j in range(q):
            normal[:, i, j] = shifted[i + j] + (ridge if i == j else 0.0)
    inverse = np.linalg.inv(normal)
    coef = np.einsum("nqp,pn->qn", inverse, np.stack(rhs))
    return coef, np.diagonal(inverse, axis1=1, axis2=2).T


def symmetric_adjugate3(a00, a01, a02, a11, a12, a22):
    """Cofactors ``(c00, c01, c02, c11, c12, c22)`` and determinant of symmetric 3x3 matrices.

    The arguments are the upper triangle, as arrays (one matrix per entry):
    ``inverse = cofactors / det``, vectorised where numpy's batched LAPACK
    calls cost more than the algebra (registration, local polynomials).
    """
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return (c00, c01, c02, c11, c12, c22), a00 * c00 + a01 * c01 + a02 * c02
