"""The fast estimator: the phase of the stripes' fundamental, and unwrapping."""

from __future__ import annotations

import numpy as np


def fundamental(profiles: np.ndarray, pitch_px: float, window: np.ndarray) -> np.ndarray:
    """Windowed DFT of each profile at the stripe frequency (one complex per frame).

    The phase origin is the centre of the profile, so that a small pitch error
    does not couple into the position.
    """
    length = profiles.shape[1]
    x = np.arange(length) - (length - 1) / 2.0
    theta = 2.0 * np.pi * x / pitch_px
    basis = np.stack([window * np.cos(theta), window * np.sin(theta)], axis=1)  # real: 2x faster
    parts = profiles @ basis
    return parts[:, 0] - 1j * parts[:, 1]


def pitch_correction(profiles: np.ndarray, pitch_px: float) -> float:
    """Relative pitch error from the phase offset between the profiles' two halves.

    With the right pitch, the fundamental's phase measured (against the same
    global origin) on the upper and lower half of the window agrees; a pitch
    error ``dp`` makes them differ by ``2 pi (L/2) dp / p^2``. Pooled over all
    frames (circular mean), this gives ``p_true / p - 1``.
    """
    length = profiles.shape[1]
    half = length // 2
    x = np.arange(length) - (length - 1) / 2.0
    theta = 2.0 * np.pi * x / pitch_px
    hann = np.hanning(half)
    basis = np.zeros((length, 4))
    basis[:half, 0], basis[:half, 1] = hann * np.cos(theta[:half]), hann * np.sin(theta[:half])
    basis[length - half :, 2] = hann * np.cos(theta[length - half :])
    basis[length - half :, 3] = hann * np.sin(theta[length - half :])
    parts = profiles @ basis
    top = parts[:, 0] - 1j * parts[:, 1]
    bottom = parts[:, 2] - 1j * parts[:, 3]
    phase = np.angle(np.sum(bottom * np.conj(top)))
    separation = float(length - half)  # distance between the halves' centres, px
    # the lower half lies separation px further along: its phase leads by 2 pi sep (1/p_true - 1/p)
    inv_true = 1.0 / pitch_px + phase / (2.0 * np.pi * separation)
    return float(1.0 / (inv_true * pitch_px) - 1.0)


def wrapped_shift_px(phasors: np.ndarray, pitch_px: float) -> np.ndarray:
    """Pattern shift toward larger rows, modulo one pitch, from its phasors.

    A pattern s(x - d) has fundamental phasor proportional to exp(-2 pi i d/p).
    """
    return -np.angle(phasors) * (pitch_px / (2.0 * np.pi))


def initial_step_px(
    wrapped_px: list, t_s: list, pitch_px: float, *, direction: str, margin: float, steps: int
) -> float | None:
    """The first step's shift from the declared direction (None for "any").

    A shift per frame is known only modulo one pitch from the stripes
    (temporal aliasing: ``s`` and ``s - p`` are equally smooth motions), so
    the first step is chosen in the declared direction: the circular mean of
    the wrapped steps between up to ``steps`` first frames at the first
    frame interval, taken in ``[-margin p, (1 - margin) p)`` for "down"
    (toward larger rows) and ``(-(1 - margin) p, margin p]`` for "up". The
    small opposite margin keeps a rod at rest with noise at ~0.
    """
    if direction == "any" or len(wrapped_px) < 2:
        return None
    p = float(pitch_px)
    dt0 = t_s[1] - t_s[0]
    angles = []
    for k in range(1, min(len(wrapped_px), steps + 1)):
        if abs((t_s[k] - t_s[k - 1]) - dt0) > 0.01 * dt0:
            break
        angles.append(2.0 * np.pi * (wrapped_px[k] - wrapped_px[k - 1]) / p)
    step = float(np.angle(np.mean(np.exp(1j * np.asarray(angles))))) * p / (2.0 * np.pi)
    if direction == "down":
        low = -margin * p
        return low + float(np.mod(step - low, p))
    high = margin * p
    return high - float(np.mod(high - step, p))


def unwrap_by_prediction(
    wrapped_px: np.ndarray,
    t_s: np.ndarray,
    valid: np.ndarray,
    pitch_px: float,
    *,
    lag: int = 4,
    direction: str = "any",
    margin: float = 0.1,
) -> np.ndarray:
    """Resolve the one-pitch ambiguity frame by frame with a motion predictor.

    Each valid frame's shift is taken as the wrapped value plus the multiple of
    the pitch nearest a constant-velocity extrapolation of the previous valid
    frames (velocity over up to ``lag`` frames, in time, so dropped frames and
    invalid frames are bridged). The first valid frame is kept as it is. The
    first step has no motion to extrapolate: with ``direction`` "down" or
    "up" it is chosen in that direction (:func:`initial_step_px`, shifts up
    to ``(1 - margin)`` pitch per frame); with "any" the motion is assumed to
    start slowly (the nearest multiple, under half a pitch per frame).

    Returns the unwrapped shifts (NaN where ``valid`` is False).
    """
    out = np.full(wrapped_px.shape, np.nan)
    index = np.flatnonzero(valid)
    if index.size == 0:
        return out
    w = wrapped_px[index]
    t = t_s[index]
    p = float(pitch_px)
    first = initial_step_px(w.tolist(), t.tolist(), p, direction=direction, margin=margin, steps=lag)
    d = _guess(w, p, first)
    bad = _mismatch(d, w, t, p, first, lag)
    if bad < w.size:  # the guess fails from frame `bad` on: the frame-by-frame rule from there
        d = d.tolist()
        wl, tl = w.tolist(), t.tolist()
        for k in range(bad, len(wl)):
            if k == 1:
                pred = d[0] + (first or 0.0)
            else:
                j = max(0, k - 1 - lag)
                v = (d[k - 1] - d[j]) / (tl[k - 1] - tl[j])
                pred = d[k - 1] + v * (tl[k] - tl[k - 1])
            d[k] = wl[k] + p * round((pred - wl[k]) / p)
    out[index] = d
    return out


def _guess(w: np.ndarray, p: float, first) -> np.ndarray:
    """Vectorised guess of the unwrapped shifts: each step within half a pitch of the one before
    (the first step from ``first``, or the nearest multiple), i.e. smooth steps."""
    d = w.copy()
    if w.size < 2:
        return d
    steps = np.diff(w)
    start = 0.0 if first is None else float(first)
    steps[0] = steps[0] + p * np.round((start - steps[0]) / p)
    steps = np.unwrap(steps, period=p)
    multiples = np.round((w[0] + np.concatenate([[0.0], np.cumsum(steps)]) - w) / p)
    return w + p * multiples


def _mismatch(d, w, t, p, first, lag) -> int:
    """First frame where ``d`` breaks the frame-by-frame prediction rule of
    unwrap_by_prediction (len(d) when it holds everywhere, so ``d`` is its result)."""
    n = d.size
    if n < 2:
        return n
    pred = np.empty(n)
    pred[0] = d[0]
    pred[1] = d[0] + (first or 0.0)
    if n > 2:
        k = np.arange(2, n)
        j = np.maximum(0, k - 1 - lag)
        v = (d[k - 1] - d[j]) / (t[k - 1] - t[j])
        pred[2:] = d[k - 1] + v * (t[k] - t[k - 1])
    ok = d == w + p * np.round((pred - w) / p)
    ok[0] = d[0] == w[0]
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else n


def debias(shift_px: np.ndarray, template, length: int, *, samples: int = 64) -> np.ndarray:
    """Remove the fundamental-phase estimator's bias versus sub-pixel phase.

    The bias curve comes from applying this estimator to ``template`` (any
    object with ``evaluate(shift_px, x)`` and ``pitch_px``) at ``samples``
    sub-pixel shifts; a fixed-point step inverts it.
    """
    pitch = template.pitch_px
    x = np.arange(length) - (length - 1) / 2.0
    grid = np.arange(samples) / samples
    model, _ = template.evaluate(grid, x)
    estimate = wrapped_shift_px(fundamental(model, pitch, np.hanning(length)), pitch)
    bias = np.mod(estimate - grid + 0.5 * pitch, pitch) - 0.5 * pitch
    bias -= bias.mean()
    corrected = shift_px - np.interp(np.mod(shift_px, 1.0), grid, bias, period=1.0)
    return shift_px - np.interp(np.mod(corrected, 1.0), grid, bias, period=1.0)
