"""A position track's error model stated by its maker: white plus parts correlated in time or along the rod.

Velocimetry's slow position errors come from the print: the error of a frame
is set by the part of the rod in view, so two frames that see the same part
of the rod share it whatever time lies between them (at rest it is a
constant; in fast motion it decorrelates within a few frames). Measured on
96 synthetic-camera drops against the truth (the demo's 64x16 px scenes at
20 kHz, bench_fitting's table-5 drops): the RMS difference of two frames'
errors, as a function of the distance the rod moved between them, is the
same for frames moving 0.2-1.5 and > 1.5 px per frame at 30-300 px (7-13
mpx), while as a function of the time between them it is not. So the
covariance here has, besides the white part, exponentially correlated parts
in either coordinate, time (samples) or position:

``Sigma_ij = white_scale err_i^2 [i == j] + sum_k var_k exp(-|x_k,i - x_k,j| / length_k)``

with ``x_k`` the sample index or the position and ``err`` the per-sample
errors the track states. ``fitting.locate_impact(noise_model=...)`` uses it
for the contact's error and its propagation into the speed fit instead of a
model fitted to the contact fit's own residuals. Such a model must come from
the track's maker: a per-track fit of its slow variance has the few degrees
of freedom of one realisation of a slow process (on those drops, table and
check seeds, this position form fitted to each track's own residuals gave k
pulls 1.45/1.11 wide; one fixed set of its parameters, fitted to the other
seed set's actual errors, 0.98/0.83 and d1 1.04/0.86, bench_fitting table
5c; v0 stays conservative there, 0.60/0.54).
``TrackNoise.times`` applies it in O(n log n) per column (an exponential
kernel on sorted coordinates is a two-sided first-order recursion, done with
blocked cumulative sums).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TrackNoise", "exp_kernel_times"]

_BLOCK = 400.0  # a block of the cumulative sums spans at most this many lengths (e^400 < 1e174)


def _one_sided(s: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``F_i = sum_{j <= i} exp(-(s_i - s_j)) x_j`` for non-decreasing ``s`` (x is (n, p))."""
    n = s.size
    out = np.empty_like(x)
    start, carry, s_prev = 0, None, 0.0
    while start < n:
        stop = int(np.searchsorted(s, s[start] + _BLOCK, side="right"))
        local = s[start:stop] - s[start]
        block = np.exp(-local)[:, None] * np.cumsum(np.exp(local)[:, None] * x[start:stop], axis=0)
        if carry is not None:
            block += np.exp(-(s[start:stop] - s_prev))[:, None] * carry[None, :]
        out[start:stop] = block
        carry, s_prev = block[-1], s[stop - 1]
        start = stop
    return out


def exp_kernel_times(coord: np.ndarray, length: float, x: np.ndarray) -> np.ndarray:
    """``K x`` with ``K_ij = exp(-|coord_i - coord_j| / length)``, in O(n log n).

    Parameters
    ----------
    coord : (n,) ndarray of float
        The samples' coordinates (any order).
    length : float
        Correlation length, in the units of ``coord`` (> 0).
    x : (n,) or (n, p) ndarray

    Examples
    --------
    >>> c = np.array([0.0, 2.0, 0.5, 7.0])
    >>> x = np.array([1.0, -2.0, 0.5, 3.0])
    >>> dense = np.exp(-np.abs(c[:, None] - c[None, :]) / 1.5) @ x
    >>> bool(np.allclose(exp_kernel_times(c, 1.5, x), dense, rtol=1e-12))
    True
    """
    vector = x.ndim == 1
    x2 = x[:, None] if vector else x
    order = np.argsort(coord, kind="stable")
    s = (coord[order] - coord[order[0]]) / length
    xs = x2[order].astype(float)
    forward = _one_sided(s, xs)
    backward = _one_sided(s[-1] - s[::-1], xs[::-1])[::-1]
    out = np.empty_like(xs)
    out[order] = forward + backward - xs
    return out[:, 0] if vector else out


@dataclass(frozen=True, eq=False)
class TrackNoise:
    """Position-error covariance of a whole track (cm^2), white plus exponentially correlated parts.

    Attributes
    ----------
    white_scale : float
        The white part's variance over ``err_cm**2`` (1 when the stated
        errors are right).
    err_cm : (n,) ndarray of float, cm
        The track's stated per-sample position errors.
    position_cm : (n,) ndarray of float, cm
        The track's positions (the coordinate of the "position" parts).
    corr_var : tuple of float, cm^2
    corr_length : tuple of float
        Correlation lengths, in samples for a "time" part, in cm for a
        "position" part.
    corr_axis : tuple of str
        "time" or "position" for each part.
    """

    white_scale: float
    err_cm: np.ndarray
    position_cm: np.ndarray
    corr_var: tuple = ()
    corr_length: tuple = ()
    corr_axis: tuple = ()

    def __post_init__(self):
        err = np.asarray(self.err_cm, dtype=float)
        pos = np.asarray(self.position_cm, dtype=float)
        if err.ndim != 1 or pos.shape != err.shape:
            raise ValueError(f"`err_cm` and `position_cm` must be 1-d of equal length, got {err.shape} "
                             f"and {pos.shape}")
        if not (np.all(np.isfinite(err)) and np.all(err >= 0) and np.all(np.isfinite(pos))):
            raise ValueError("`err_cm` must be finite and >= 0 and `position_cm` finite")
        if not (np.isfinite(self.white_scale) and self.white_scale >= 0):
            raise ValueError(f"`white_scale` must be finite and >= 0, got {self.white_scale!r}")
        parts = (len(self.corr_var), len(self.corr_length), len(self.corr_axis))
        if len(set(parts)) != 1:
            raise ValueError(f"`corr_var`, `corr_length` and `corr_axis` must have equal lengths, got {parts}")
        for var, length, axis in zip(self.corr_var, self.corr_length, self.corr_axis):
            if not (np.isfinite(var) and var >= 0):
                raise ValueError(f"`corr_var` must be finite and >= 0, got {var!r}")
            if not (np.isfinite(length) and length > 0):
                raise ValueError(f"`corr_length` must be finite and > 0, got {length!r}")
            if axis not in ("time", "position"):
                raise ValueError(f"`corr_axis` entries must be 'time' or 'position', got {axis!r}")
        object.__setattr__(self, "err_cm", err)
        object.__setattr__(self, "position_cm", pos)

    @property
    def size(self) -> int:
        """Number of track samples the model covers."""
        return int(self.err_cm.size)

    def times(self, x: np.ndarray, start: int = 0) -> np.ndarray:
        """``Sigma[start:start+m, start:start+m] @ x`` for the track samples ``start .. start+m-1``."""
        m = x.shape[0]
        stop = start + m
        if start < 0 or stop > self.size:
            raise ValueError(f"samples {start}..{stop} lie outside the model's {self.size} samples")
        err2 = self.err_cm[start:stop] ** 2
        out = self.white_scale * (err2[:, None] * x if x.ndim > 1 else err2 * x)
        index = np.arange(m, dtype=float)
        for var, length, axis in zip(self.corr_var, self.corr_length, self.corr_axis):
            coord = index if axis == "time" else self.position_cm[start:stop]
            out = out + var * exp_kernel_times(coord, length, x)
        return out
