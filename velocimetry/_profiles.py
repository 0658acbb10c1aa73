"""Column-averaged stripe profiles, the rod's columns and illumination flattening."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ._checks import check_frames
from ._errors import NoStripes
from ._parallel import parallel_map, workers

try:  # cv2 sums integer columns ~5x faster than numpy; optional
    import cv2
except ImportError:  # pragma: no cover - cv2 is a dependency
    cv2 = None

_CV2_DTYPES = (np.uint8, np.uint16, np.int16)
_CHUNK = 4096


def column_profiles(frames: np.ndarray, roi: tuple[int, int, int, int], *, out=None) -> np.ndarray:
    """Mean over the ROI's columns of every frame: (n, rows) float64 profiles.

    Parameters
    ----------
    frames : (n, rows, cols) ndarray, any integer or float dtype
    roi : (row_start, row_stop, col_start, col_stop)
    out : (n, rows) ndarray of float, optional
        Written in place and returned (any float dtype) instead of a new float64 array.
    """
    r0, r1, c0, c1 = roi
    n = frames.shape[0]
    ncols = c1 - c0
    if out is None:
        out = np.empty((n, r1 - r0), dtype=float)
    use_cv2 = cv2 is not None and frames.dtype.type in _CV2_DTYPES
    rows, cols = frames.shape[1:]
    # blocks of frames on the thread pool (cv2 and numpy release the GIL)
    block = min(_CHUNK, max(128, -(-n // workers())))

    def one_block(start):
        chunk = frames[start : start + block]
        m = chunk.shape[0]
        if use_cv2:
            if not chunk.flags.c_contiguous:
                chunk = np.ascontiguousarray(chunk)
            # a strided 2-D view of whole rows: no copy, cv2 sums the columns
            flat = chunk.reshape(m * rows, cols)[:, c0:c1]
            # integer sums, exact: int32 for 8-bit; float32 for 16-bit while the sum stays
            # below 2^24 (256 columns), 2x faster than float64
            if frames.dtype == np.uint8:
                depth = cv2.CV_32S
            elif ncols <= 256:
                depth = cv2.CV_32F
            else:
                depth = cv2.CV_64F
            sums = cv2.reduce(flat, 1, cv2.REDUCE_SUM, dtype=depth).reshape(m, rows)
            # one pass: cast and scale; the integer sums are exact in float32 (below 2^24), and the
            # float32 quotient is the float64 one rounded (no tie: ncols < 2^24), 5x faster
            np.divide(sums[:, r0:r1], ncols, out=out[start : start + m],
                      dtype=np.float32 if out.dtype == np.float32 and depth != cv2.CV_64F else None)
        else:
            out[start : start + m] = chunk[:, r0:r1, c0:c1].sum(axis=2, dtype=float)
            out[start : start + m] /= ncols

    parallel_map(one_block, range(0, n, block))
    return out


def _column_contrast(frames: np.ndarray) -> np.ndarray:
    """Per column: variance of the row profile after removing its slow trend."""
    n = frames.shape[0]
    picks = np.unique(np.linspace(0, n - 1, min(n, 16)).round().astype(int))
    # (frames, cols, rows) float32: the filter runs along contiguous rows (4x faster than float64 across)
    sample = np.ascontiguousarray(frames[picks].transpose(0, 2, 1), dtype=np.float32)
    sample -= ndimage.uniform_filter1d(sample, size=41, axis=2, mode="reflect")
    return sample.var(axis=2).mean(axis=0, dtype=float)


def find_rod(frames, *, threshold: float = 0.5) -> tuple[int, int, int, int]:
    """Find the striped rod: the run of columns with stripe contrast.

    Parameters
    ----------
    frames : (n, rows, cols) or (rows, cols) ndarray
        The rod axis runs along rows.
    threshold : float
        A column belongs to the rod when its stripe variance is above the
        background's by more than ``threshold`` times the peak excess.

    Returns
    -------
    roi : (row_start, row_stop, col_start, col_stop) tuple of int
        All rows; the contiguous columns around the most contrasted one.

    Raises
    ------
    NoStripes
        If no column shows stripe contrast.

    Examples
    --------
    >>> import numpy as np
    >>> frames = np.zeros((2, 64, 10))
    >>> frames[:, ::8, 3:7] = 100.0
    >>> find_rod(frames)
    (0, 64, 3, 7)
    """
    frames = np.asarray(frames)
    if frames.ndim == 2:
        frames = frames[None]
    frames = check_frames(frames, min_frames=1)
    if not 0 < threshold < 1:
        raise ValueError(f"`threshold` must be in (0, 1), got {threshold}")
    contrast = _column_contrast(frames)
    peak = float(contrast.max())
    floor = float(contrast.min())
    if not peak > 0:
        raise NoStripes("`frames` show no stripe contrast in any column")
    if floor < 0.25 * peak:
        keep = contrast > floor + threshold * (peak - floor)
    else:  # the rod fills the frame
        keep = contrast > threshold * peak
    centre = int(np.argmax(contrast))
    c0 = centre
    while c0 > 0 and keep[c0 - 1]:
        c0 -= 1
    c1 = centre + 1
    while c1 < keep.size and keep[c1]:
        c1 += 1
    return 0, int(frames.shape[1]), int(c0), int(c1)


def _boxcar(length_px: float) -> np.ndarray:
    """A normalised boxcar of fractional length: it averages a period exactly."""
    half = length_px / 2.0
    reach = int(np.ceil(half - 0.5))
    offsets = np.arange(-reach, reach + 1, dtype=float)
    # overlap of each pixel [o-1/2, o+1/2] with [-half, half]
    kernel = np.clip(np.minimum(offsets + 0.5, half) - np.maximum(offsets - 0.5, -half), 0, 1)
    return kernel / kernel.sum()


def envelope(profiles: np.ndarray, pitch_px: float) -> np.ndarray:
    """Smooth illumination envelope of each profile: two one-pitch boxcars."""
    kernel = _boxcar(pitch_px)
    env = ndimage.convolve1d(profiles, kernel, axis=-1, mode="reflect")
    return ndimage.convolve1d(env, kernel, axis=-1, mode="reflect")


def flatten(profiles: np.ndarray, pitch_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Divide out the illumination envelope: (profile / envelope - 1, ok).

    ``ok`` marks frames whose envelope is positive everywhere (others are
    returned as zeros and must be treated as unmeasurable).
    """
    env = envelope(profiles, pitch_px)
    scale = np.abs(env).max(axis=-1, keepdims=True)
    ok = (env > 1e-6 * np.maximum(scale, 1e-300)).all(axis=-1) & (scale[..., 0] > 0)
    safe = np.where(ok[:, None], env, 1.0)
    flat = np.where(ok[:, None], profiles / safe - 1.0, 0.0)
    return flat, ok
