"""The Cramer-Rao lower bound for a 1-D pattern shift in white Gaussian noise."""

from __future__ import annotations

import numpy as np


def crlb_px(profile_slope, noise_sigma, *, n_columns: int = 1) -> float:
    """Smallest possible standard deviation of an unbiased shift estimate, in px.

    For a column-averaged profile ``I(x - d)`` with white Gaussian noise,
    ``var(d) >= sigma_profile^2 / sum_x (dI/dd)^2`` where
    ``sigma_profile = noise_sigma / sqrt(n_columns)``.

    Parameters
    ----------
    profile_slope : (rows,) array_like of float, grey levels per px
        Derivative of the noise-free column-averaged profile with respect to
        the shift (for area-integrated stripes compute it exactly, e.g. by a
        central difference of the rendered profile in the shift).
    noise_sigma : float, grey levels
        Per-pixel noise standard deviation (before column averaging).
    n_columns : int
        Number of columns averaged into the profile.

    Returns
    -------
    crlb_px : float, px
        ``sqrt`` of the bound on the variance.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.arange(512)
    >>> slope = 80 * 2 * np.pi / 8 * np.sin(2 * np.pi * x / 8)  # d/dd of 80 cos(2 pi (x-d)/8)
    >>> bound = crlb_px(slope, 16.0, n_columns=24)
    >>> bool(np.isclose(bound, 16 / np.sqrt(24) / np.sqrt(np.sum(slope**2))))
    True
    """
    slope = np.asarray(profile_slope, dtype=float)
    if slope.ndim != 1 or slope.size < 2:
        raise ValueError(f"`profile_slope` must be a 1-D profile, got shape {slope.shape}")
    if not np.isfinite(slope).all():
        raise ValueError("`profile_slope` must be finite")
    sigma = float(noise_sigma)
    if not np.isfinite(sigma) or sigma < 0:
        raise ValueError(f"`noise_sigma` must be finite and >= 0, got {noise_sigma}")
    if isinstance(n_columns, bool) or int(n_columns) != n_columns or n_columns < 1:
        raise ValueError(f"`n_columns` must be an integer >= 1, got {n_columns}")
    energy = float(np.sum(slope**2))
    if energy == 0:
        return float("inf")
    return sigma / np.sqrt(n_columns) / np.sqrt(energy)
