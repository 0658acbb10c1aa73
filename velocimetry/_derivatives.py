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
    for first in range(0, n, _BLOCK):  # blocks of samples: memory independent of n
        rows = np.arange(first, min(first + _BLOCK, n))
        idx = start_all[rows, None] + np.arange(window)[None, :]
        tau = (t[idx] - t[rows, None]) / scale  # (m, window)
        vander = tau[..., None] ** powers  # (m, window, q)
        w = weight[idx]
        vw = vander * w[..., None]
        normal = np.einsum("nwi,nwj->nij", vw, vander)
        normal += 1e-12 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(order + 1)
        inverse = np.linalg.inv(normal)
        coef = np.einsum("nqp,np->nq", inverse, np.einsum("nwp,nw->np", vw, y[idx]))
        for k in range(min(order, 2) + 1):
            values[k][rows] = coef[:, k] * factors[k]
        if have_err:
            # weights 1/err^2: cov = N^-1 (V^T W E^2 W V) N^-1 = N^-1 (a non-finite error: NaN)
            var = np.diagonal(inverse, axis1=1, axis2=2).copy()
            var[~np.isfinite(err[idx]).all(axis=1)] = np.nan
            for k in range(3):
                errors[k][rows] = np.sqrt(var[:, k]) * abs(factors[k]) if k <= order else 0.0
    return (*values, *errors)
