"""The rod-map estimator: the rod's own print, learned once, every frame registered to it.

Each column profile is modelled as

    P_i(x) = a_i + g_i * I(x) * R(x - d_i)

with ``I(x)`` the illumination along the rows, fixed in the camera frame (lamp
fall-off, tilt, vignetting), ``R(u)`` the rod's printed pattern in rod
coordinates (the rod map: a cubic B-spline with ``knots_per_px`` knots per
px, learned from the frames, printing errors, duty and ink variations
included), ``a_i``/``g_i`` a per-frame offset and gain (background,
flicker) and ``d_i`` the shift toward larger rows. The print moves through
the light, so the two separate once the rod has moved; then every frame is
registered to its slice of the map by Gauss-Newton on (a_i, g_i, d_i),
vectorised over frames. Because every row of a frame sees the map at the
same sub-knot phase t, the model is the segments' cubics in t (the spline's
coefficients in the power basis, tabulated once per map): six contiguous
gathers per frame (value and slope) and Horner's rule, and every sum the Gauss-Newton step and
the errors need is a row-wise dot product.

Frames are split in two interleaved halves, each registered to the map
learned from the other (cross-fitting): a frame's own noise is never in the
map it is measured against, so the residuals and the errors stay honest.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import solveh_banded
from scipy.fft import irfft, next_fast_len, rfft

from ._derivatives import symmetric_adjugate3
from ._parallel import parallel_map, workers

_CHUNK = 512  # frames per block of learn_map and update_light
# Frames per block of register (each frame's sums are row-wise: the results do not depend on
# it). One thread: blocks whose few (frames, rows) float32 arrays stay in a core's cache. On the
# pool, blocks of up to _REGISTER_CHUNK_POOL frames: each numpy call on a block releases and takes
# the GIL back, and two threads doing many short calls wait on each other's hand-over. Measured
# on 2 quiet cores (steel-40cm, 512 rows, register of the final 20,000 frames): one thread,
# blocks of 128 / 256 / 1,024: 127 / 111 / 134 ms; two threads, 128 / 256 / 512 / 1,024 / 2,048:
# 149 / 109 / 87 / 72 / 78 ms (2,000 frames: 15-18.5 ms in blocks of 128, 8.2 in two of 1,000)
_REGISTER_CHUNK = 256
_REGISTER_CHUNK_POOL = 1024
_LOCAL = threading.local()


def register_chunk(n: int) -> int:
    """Frames per block of ``register`` for ``n`` frames (see ``_REGISTER_CHUNK``)."""
    threads = workers()
    if threads < 2:
        return _REGISTER_CHUNK
    return min(_REGISTER_CHUNK_POOL, max(64, -(-n // threads)))  # a few frames: one block per worker


def _workspace(count: int, frames: int, length: int) -> np.ndarray:
    """A (count, frames, length) float32 scratch array of this thread, reused from call to call
    (a fresh one would cost a page fault per 4 kB on first touch)."""
    space = getattr(_LOCAL, "space", None)
    need = count * frames * length
    if space is None or space.size < need:
        space = _LOCAL.space = np.empty(max(need, count * _REGISTER_CHUNK * length), np.float32)
    return space[:need].reshape(count, frames, length)


def _weights(t: np.ndarray):
    """Uniform cubic B-spline weights (4, n) and their t-derivatives at phase t in [0, 1)."""
    t2, t3 = t * t, t * t * t
    s = 1.0 - t
    w = np.stack([s * s * s / 6.0, (3 * t3 - 6 * t2 + 4) / 6.0, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6.0, t3 / 6.0])
    dw = np.stack([-0.5 * s * s, 1.5 * t2 - 2.0 * t, -1.5 * t2 + t + 0.5, 0.5 * t2])
    return w, dw


def _phase_windows(coef: np.ndarray, k: int, length: int) -> np.ndarray:
    """(k, m, length) view: [p, j] is coef[(j + x) k + p] for x = 0..length-1, contiguous in x.

    Every row of a frame sees the map at the same knot phase, so a frame's
    samples are one contiguous window of one phase's table (a fast copy),
    not a strided gather.
    """
    m = -(-coef.size // k)
    padded = np.zeros(m * k, dtype=coef.dtype)
    padded[: coef.size] = coef
    tables = np.ascontiguousarray(padded.reshape(m, k).T)
    return np.lib.stride_tricks.sliding_window_view(tables, length, axis=1)


@dataclass(frozen=True)
class RodMap:
    """The rod's printed profile R(u) in rod coordinates u = x - d (px).

    A uniform cubic B-spline: ``R(u) = sum_a c[j - 1 + a] w_a(t)`` with
    ``v = (u - origin_px) * knots_per_px``, ``j = floor(v)``, ``t = v - j``.
    ``seen`` counts the profile samples that taught each coefficient.
    """

    origin_px: float
    knots_per_px: int
    coef: np.ndarray
    seen: np.ndarray  # frames that saw each knot
    confidence: np.ndarray | None = None  # per knot: weight N / (N + 1) of a sample there
    cache: dict = field(default_factory=dict, compare=False, repr=False)  # sampling tables per length

    def _base(self, shift_px: np.ndarray):
        v0 = -(np.asarray(shift_px, dtype=float) + self.origin_px) * self.knots_per_px
        base = np.floor(v0)
        return base.astype(np.int64), v0 - base

    def _tables(self, length: int):
        """Per knot j, the segment's cubic in its phase t as float32 phase windows (see _phase_windows):
        R = P0 + t (P1 + t (P2 + t P3)) and dR/dt = P1 + t (2 P2 + 3 t P3), with P from
        coef[j .. j + 3] (the B-spline's four weights in the power basis); cached per length."""
        key = ("tables", length)
        if key not in self.cache:
            c = np.asarray(self.coef, dtype=float)
            c0, c1, c2, c3 = c[:-3], c[1:-2], c[2:-1], c[3:]
            p0 = (c0 + 4.0 * c1 + c2) / 6.0
            p1 = 0.5 * (c2 - c0)
            p2 = 0.5 * (c0 - 2.0 * c1 + c2)
            p3 = (3.0 * (c1 - c2) + c3 - c0) / 6.0
            self.cache[key] = [_phase_windows(v.astype(np.float32), self.knots_per_px, length)
                               for v in (p0, p1, p2, p3, 2.0 * p2, 3.0 * p3)]
        return self.cache[key]

    def _rows(self, shift_px: np.ndarray, length: int):
        """Each frame's first knot index (clipped inside the map) and its phase t."""
        base, t = self._base(shift_px)
        reach = self.knots_per_px * (length - 1)
        rows = np.clip(base - 1, 0, self.coef.size - 4 - reach)
        return rows, t

    def sample(self, shift_px: np.ndarray, length: int, *, slope_scale=None, value_only=False):
        """R(x - d_i) and dR/du at rows x = 0..length-1: two (n, length) float32 arrays.

        ``slope_scale`` (length,), optional: dR/du is returned times it (one pass fewer).
        ``value_only``: R alone.
        """
        rows, t = self._rows(shift_px, length)
        k = self.knots_per_px
        p0, p1, p2, p3, q2, q3 = self._tables(length)
        phase, at = rows % k, rows // k
        t = t.astype(np.float32)[:, None]
        value = p3[phase, at]
        value *= t
        value += p2[phase, at]
        value *= t
        value += p1[phase, at]
        value *= t
        value += p0[phase, at]
        if value_only:
            return value
        slope = q3[phase, at]
        slope *= t
        slope += q2[phase, at]
        slope *= t
        slope += p1[phase, at]
        scale = np.float32(k) if slope_scale is None else np.asarray(slope_scale, dtype=np.float32) * np.float32(k)
        slope *= scale
        return value, slope

    def sample_confidence(self, shift_px: np.ndarray, length: int):
        """The map's confidence at each row (n, length), or None."""
        if self.confidence is None:
            return None
        base, _ = self._base(shift_px)
        k = self.knots_per_px
        reach = k * (length - 1)
        rows = np.clip(base, 0, self.confidence.size - 1 - reach)
        key = ("confidence", length)
        if key not in self.cache:
            self.cache[key] = _phase_windows(self.confidence.astype(np.float32), k, length)
        return self.cache[key][rows % k, rows // k]

    def confidence_count(self, shift_px: np.ndarray, length: int):
        """Rows with a nonzero confidence in each frame's window, (n,) int (None without confidence):
        ``np.count_nonzero(sample_confidence(...), axis=1)`` from a cumulative count per phase."""
        if self.confidence is None:
            return None
        base, _ = self._base(shift_px)
        k = self.knots_per_px
        rows = np.clip(base, 0, self.confidence.size - 1 - k * (length - 1))
        key = ("confidence_count",)
        if key not in self.cache:  # per phase p, cum[p, j]: nonzero entries of the phase's table before j
            m = -(-self.confidence.size // k)
            padded = np.zeros(m * k, dtype=np.float32)  # as _phase_windows: zero beyond the knots
            padded[: self.confidence.size] = self.confidence
            nonzero = padded.reshape(m, k).T != 0
            self.cache[key] = np.concatenate([np.zeros((k, 1), np.int64), np.cumsum(nonzero, axis=1)], axis=1)
        cum = self.cache[key]
        phase, at = rows % k, rows // k
        return cum[phase, at + length] - cum[phase, at]

    def evaluate_refined(self, factor: int, count: int) -> np.ndarray:
        """R at ``count`` knots ``factor`` times finer from the same origin (u = origin + j / (K factor)):
        ``evaluate_u`` of those points, each a fixed phase s / factor of a knot interval (weights
        computed once per phase, not per point; equal to rounding)."""
        j = np.arange(count)
        knot, phase = j // factor, j % factor
        w, _ = _weights(np.arange(factor) / factor)  # (4, factor)
        idx = np.clip(knot - 1, 0, self.coef.size - 4)
        return sum(w[a][phase] * self.coef[idx + a] for a in range(4))

    def evaluate_u(self, u_px: np.ndarray) -> np.ndarray:
        """R at arbitrary rod coordinates (any shape; 0 outside the map's knots)."""
        v = (np.asarray(u_px, dtype=float) - self.origin_px) * self.knots_per_px
        j = np.floor(v).astype(np.int64)
        w, _ = _weights((v - j).ravel())
        j = np.clip(j.ravel() - 1, 0, self.coef.size - 4)
        return sum(w[a] * self.coef[j + a] for a in range(4)).reshape(np.shape(u_px))


def spline_map(values: np.ndarray, origin_px: float, knots_per_px: int) -> RodMap:
    """The interpolating cubic B-spline through ``values`` at the knots u = origin + j / K."""
    from scipy.ndimage import spline_filter1d

    coef = spline_filter1d(np.asarray(values, dtype=float), order=3, mode="mirror")
    return RodMap(float(origin_px), int(knots_per_px), coef, np.ones(coef.size))


def knot_u(origin_px: float, knots_per_px: int, size: int) -> np.ndarray:
    """Rod coordinates of the knots."""
    return origin_px + np.arange(size) / knots_per_px


def map_extent(shift_px: np.ndarray, length: int, knots_per_px: int) -> tuple[float, int]:
    """Origin (px) and coefficient count covering every frame's rod coordinates."""
    origin = float(np.floor(-np.max(shift_px))) - 2.0
    span = (length - 1) - float(np.min(shift_px)) - origin + 2.0
    return origin, int(np.ceil(span * knots_per_px)) + 4


def _deposit(target: np.ndarray, values: np.ndarray, start: int) -> None:
    """target[start + j] += values[j] where inside target."""
    lo = max(0, -start)
    hi = min(values.size, target.size - start)
    if hi > lo:
        target[start + lo : start + hi] += values[lo:hi]


def learn_map(profiles, shift_px, offset, gain, light, origin_px, size, knots_per_px, *, ridge=1e-6,
              base=None, frames=None):
    """Least-squares rod map from profiles at known shift, offset, gain and light.

    With ``base`` (a RodMap), the map learned is the correction to it. With
    ``frames`` (indices), only those rows of ``profiles`` (read a chunk at a
    time, never copied whole) and of the per-frame arrays are used.

    Minimises ``sum_ix (P_ix - a_i - g_i I_x R(x - d_i))^2`` plus a tiny
    second-difference penalty (``ridge`` x the largest diagonal) that keeps
    coefficients no frame has seen defined. The normal matrix is banded
    (bandwidth 3) and is built by bincounts; one banded Cholesky solves it.
    """
    if frames is not None:
        shift_px, offset, gain = shift_px[frames], offset[frames], gain[frames]
    n = shift_px.size
    length = profiles.shape[1]
    k = knots_per_px
    bands = np.zeros((4, size))
    rhs = np.zeros(size)
    x_index = k * np.arange(length)
    light2 = light * light
    origin_map = RodMap(origin_px, k, np.zeros(size), np.zeros(size))
    # frames with the same knot and phase weights deposit I(x)^2 along the same rows:
    # the matrix bands are a histogram over frames convolved with I^2 (per a, b)
    knot_all, t_all = origin_map._base(shift_px)
    w_all, _ = _weights(t_all)
    lo_knot = int(knot_all.min())
    hist_index = knot_all - lo_knot
    span = int(hist_index.max()) + 1
    kernel = np.zeros(k * (length - 1) + 1)
    kernel[::k] = light2
    pairs = [(a, b) for a in range(4) for b in range(a, 4)]
    gain2 = gain * gain
    hists = np.stack([np.bincount(hist_index, weights=w_all[a] * w_all[b] * gain2, minlength=span)
                      for a, b in pairs] + [np.bincount(hist_index, minlength=span).astype(float)])
    # FFT convolutions, the two kernels transformed once (row r of a result = knot index lo_knot + r - 1 + a)
    size_full = span + kernel.size - 1
    nfft = next_fast_len(size_full, real=True)
    spectra = rfft(np.stack([kernel, (kernel > 0).astype(float)]), nfft, axis=1)
    full = irfft(rfft(hists, nfft, axis=1) * spectra[[0] * len(pairs) + [1]], nfft, axis=1)[:, :size_full]
    for (a, b), row in zip(pairs, full):
        _deposit(bands[3 - (b - a)], row, lo_knot - 1 + a)
    frames_seen = np.zeros(size)
    _deposit(frames_seen, np.rint(full[-1]), lo_knot)
    inside = knot_all.min() - 1 >= 0 and knot_all.max() - 1 + k * (length - 1) <= size - 4
    light32 = light.astype(np.float32)

    def chunk_rhs(first):  # this block's four histograms (the increments of rhs, in order)
        sl = slice(first, min(first + block, n))
        knot = knot_all[sl]
        w = w_all[:, sl]
        index = (knot[:, None] - 1 + x_index[None, :]).ravel()
        g = gain[sl]
        resid = np.array(profiles[sl] if frames is None else profiles[frames[sl]], dtype=float)
        resid -= offset[sl][:, None]
        if base is not None:
            model = base.sample(shift_px[sl], length, value_only=True)
            model *= (-g).astype(np.float32)[:, None]
            model *= light32
            resid += model
        resid *= light[None, :]  # I_x (P - a - g I T)
        if inside:  # every sample on the map: one histogram per spline weight, shifted by a
            return [np.bincount(index, weights=(resid * (w[a] * g)[:, None]).ravel(), minlength=size)[: size - a]
                    for a in range(4)]
        ok = (index >= 0) & (index <= size - 4)
        index = np.where(ok, index, 0)
        return [np.bincount(index + a, weights=((w[a] * g)[:, None] * resid).ravel() * ok,
                            minlength=size + 4)[:size] for a in range(4)]

    # blocks of _CHUNK frames on the thread pool, their sums added in order (as one thread would);
    # fewer frames in two blocks, one per worker
    block = _CHUNK if n > _CHUNK else max(64, -(-n // workers()))
    if base is not None:
        base._tables(length)  # built once, before the threads
    for parts in parallel_map(chunk_rhs, range(0, n, block)):
        for a, part in enumerate(parts):
            if inside:
                rhs[a:] += part
            else:
                rhs += part
    lam = ridge * max(float(bands[3].max()), 1e-300)
    # second-difference penalty D^T D, stored by row i for columns i, i+1, i+2
    diag = np.full(size, 6.0)
    diag[[0, -1]], diag[[1, -2]] = 1.0, 5.0
    off1 = np.full(size, -4.0)
    off1[[0, -2]] = -2.0
    bands[3] += lam * diag
    bands[2, :-1] += lam * off1[:-1]
    bands[1, :-2] += lam
    # solveh_banded's upper form stores A[i, i + off] at [3 - off, i + off]
    upper = np.zeros_like(bands)
    upper[3] = bands[3]
    for off in (1, 2, 3):
        upper[3 - off, off:] = bands[3 - off, : size - off]
    coef = solveh_banded(upper, rhs, check_finite=False)
    return RodMap(origin_px, k, coef, frames_seen)


@dataclass(frozen=True)
class Registered:
    """Per-frame registration to the rod map."""

    shift_px: np.ndarray
    shift_err_px: np.ndarray  # 1-sigma from the residual noise
    offset: np.ndarray
    gain: np.ndarray
    noise: np.ndarray  # residual rms of each profile
    stretch: float  # pooled relative stretch of the frames against the map (map scale error)
    frame_stretch: np.ndarray  # (n,) each frame's own stretch against the map
    map_share: np.ndarray | None = None  # (n,) variance of the shift from the map's noise / shift_err^2
    stretch_var: np.ndarray | None = None  # (n,) variance of frame_stretch from the frame's residual noise


def _solve3(normal, grad):
    """Every frame's symmetric 3x3 system: (normal with its ridge, solution, (N^-1)[2, 2]).

    ``normal`` is the upper triangle (n00, n01, n02, n11, n12, n22) of (n,) arrays, ``grad`` (n, 3).
    A frame whose rows the map never saw (zero weights) keeps its start: a ridge of 1e-12 x the
    largest diagonal entry (plus 1e-30) is added, so no system is singular. Solved by the
    adjugate, vectorised over frames (numpy's batched LAPACK solve and inverse of 3x3 systems
    cost 1.4 us a frame, more than the rest of a step's small algebra).
    """
    n00, n01, n02, n11, n12, n22 = normal
    ridge = 1e-12 * np.maximum(np.maximum(np.abs(n00), np.abs(n11)), np.abs(n22)) + 1e-30
    n00, n11, n22 = n00 + ridge, n11 + ridge, n22 + ridge
    (c00, c01, c02, c11, c12, c22), det = symmetric_adjugate3(n00, n01, n02, n11, n12, n22)
    g0, g1, g2 = grad[:, 0], grad[:, 1], grad[:, 2]
    delta = np.stack([c00 * g0 + c01 * g1 + c02 * g2, c01 * g0 + c11 * g1 + c12 * g2,
                      c02 * g0 + c12 * g1 + c22 * g2], axis=1) / det[:, None]
    return (n00, n01, n02, n11, n12, n22), delta, c22 / det


def _quadratic3(normal, delta):
    """delta^T N delta per frame, N as ``_solve3`` returns it."""
    n00, n01, n02, n11, n12, n22 = normal
    d0, d1, d2 = delta[:, 0], delta[:, 1], delta[:, 2]
    return n00 * d0 * d0 + n11 * d1 * d1 + n22 * d2 * d2 + 2.0 * (n01 * d0 * d1 + n02 * d0 * d2 + n12 * d1 * d2)


def register(profiles, shift_px, offset, gain, light, rodmap: RodMap, *, steps=2, weights=None,
             max_step_px=0.3):
    """Gauss-Newton on (a_i, g_i, d_i) of every profile against its slice of the map.

    ``steps`` >= 1 evaluations of the map per frame; the errors come from
    the last step's normal matrix and its residual updated to first order.
    Every sum the step, the errors, the map's share and the stretch need is
    a row-wise dot product of a few (frames, rows) arrays (the model, its
    slope and the residual, each times the row weights), so the residual
    after the step is never formed: its sums follow from the step.
    """
    n, length = profiles.shape
    # float32 arithmetic on the (frames, rows) arrays (profiles are means of integers; the
    # noise is far above float32's resolution), float64 for the per-frame solutions
    w_rows = None if weights is None else np.asarray(weights, dtype=np.float32)
    if w_rows is not None and np.all(w_rows == 1.0):
        w_rows = None
    x = (np.arange(length) - (length - 1) / 2.0).astype(np.float32)
    light = np.asarray(light, dtype=np.float32)
    d_out = np.array(shift_px, dtype=float)
    a_out = np.array(offset, dtype=float)
    g_out = np.array(gain, dtype=float)
    err = np.empty(n)
    noise = np.empty(n)
    frame_stretch = np.empty(n)
    stretch_var = np.empty(n)
    map_share = np.zeros(n)
    rodmap._tables(length)  # built once, before the threads

    ones = np.ones(length, np.float32)

    # row sums and dot products without BLAS: the blocks run on the pool's threads, and a threaded
    # BLAS's matrix-vector products (these are above OpenBLAS's threading threshold) would put
    # its own threads beside them (per CPU-second at 2,000 frames: 26k -> 14k with 2 BLAS threads)
    def dot(u, v):
        return np.einsum("ij,ij->i", u, v).astype(float)

    def total(u):
        return u.sum(axis=1).astype(float)

    chunk = register_chunk(n)

    def one_chunk(first):
        sl = slice(first, min(first + chunk, n))
        d, a, g = d_out[sl].copy(), a_out[sl].copy(), g_out[sl].copy()
        count = d.size
        # one workspace per chunk: in-place products into it (fresh 1 MB arrays cost their page faults)
        p, r, wv, ws, wr = _workspace(5, count, length)
        p[...] = profiles[sl]
        for step in range(steps):
            vl, sl_ = rodmap.sample(d, length, slope_scale=light)  # dR/du * light
            vl *= light  # the model's shape: I(x) R(x - d)
            if step == 0:
                conf = rodmap.sample_confidence(d, length)
                if conf is None:
                    w = np.broadcast_to(ones if w_rows is None else w_rows, p.shape)
                else:
                    w = conf if w_rows is None else conf * w_rows
                sum_w = total(w)
                eff = rodmap.confidence_count(d, length) if conf is not None and w_rows is None else None
                if eff is None:
                    eff = np.count_nonzero(w, axis=1)
            np.multiply(vl, (-g).astype(np.float32)[:, None], out=r)
            r += p
            r -= a.astype(np.float32)[:, None]  # residual P - a - g I R
            np.multiply(vl, w, out=wv)
            np.multiply(sl_, w, out=ws)
            np.multiply(r, w, out=wr)
            s_v, s_vv, s_s, s_vs, s_ss = total(wv), dot(wv, vl), total(ws), \
                dot(wv, sl_), dot(ws, sl_)
            s_r, s_rv, s_rs, s_rr = total(wr), dot(wr, vl), dot(wr, sl_), dot(wr, r)
            # the model's derivative wrt the shift is jd = -g I R'
            normal = (sum_w, s_v, -g * s_s, s_vv, -g * s_vs, g * g * s_ss)  # float64, upper triangle
            grad = np.stack([s_r, s_rv, -g * s_rs], axis=1)
            normal, delta, inv22 = _solve3(normal, grad)
            delta[:, 2] = np.clip(delta[:, 2], -max_step_px, max_step_px)
            g_used = g.copy()
            a += delta[:, 0]
            g += delta[:, 1]
            d += delta[:, 2]
        # the last step's residual, updated to first order: r' = r - B delta (B = [1, I R, jd])
        quad = _quadratic3(normal, delta)
        wr2 = np.maximum(s_rr - 2.0 * np.einsum("ni,ni->n", delta, grad) + quad, 0.0)
        sigma2 = wr2 / np.maximum(eff - 3.0, 1.0)
        err[sl] = np.where(sum_w > 0, np.sqrt(np.maximum(inv22 * sigma2, 0.0)), np.inf)  # unseen: no measurement
        noise[sl] = np.sqrt(sigma2)
        if conf is not None:
            # the map's own noise at row x has variance ~ sigma^2 / N_x (N_x frames taught it), and the
            # rows are weighted by w = N / (N + 1): its share of the shift variance is
            # sum w (1 - conf) jd^2 / sum w jd^2 (the noise's is ~1)
            s_wc = dot(ws, ws) if w_rows is None else dot(ws, sl_ * conf)
            map_share[sl] = np.where(s_ss > 0, 1.0 - s_wc / np.where(s_ss > 0, s_ss, 1.0), 0.0)
        # stretch: the residual's projection on x * jd, pooled (a map scale error); with
        # wsx = w x I R' (jd = -g I R'): sum w x jd r' = -g (wsx.r - da sum wsx - dg wsx.IR - dd wsx.jd)
        wsx = np.multiply(ws, x, out=wv)
        xs = np.multiply(sl_, x, out=wr)
        s_xr, s_x, s_xv, s_xs, s_xx = dot(wsx, r), np.einsum("ij,j->i", ws, x).astype(float), dot(wsx, vl), dot(wsx, sl_), \
            dot(wsx, xs)
        num_i = -g_used * (s_xr - delta[:, 0] * s_x - delta[:, 1] * s_xv + delta[:, 2] * g_used * s_xs)
        den_i = g_used * g_used * s_xx
        frame_stretch[sl] = num_i / np.where(den_i > 0, den_i, np.inf)
        # var(num) = sigma^2 sum (w x jd)^2 for white residual noise
        stretch_var[sl] = sigma2 * g_used * g_used * dot(wsx, wsx) / np.where(den_i > 0, den_i, np.inf) ** 2
        d_out[sl], a_out[sl], g_out[sl] = d, a, g
        return float(num_i.sum()), float(den_i.sum())

    sums = parallel_map(one_chunk, range(0, n, chunk))
    st_num = sum(v[0] for v in sums)
    st_den = sum(v[1] for v in sums)
    stretch = st_num / st_den if st_den > 0 else 0.0
    return Registered(d_out, err, a_out, g_out, noise, stretch, frame_stretch, map_share, stretch_var)


def update_light(profiles, shift_px, offset, gain, maps, halves, *, degree=8):
    """Camera-fixed light I(x): per-row least squares over frames, then a
    Legendre polynomial of ``degree`` (light is slow: a free per-row light
    would absorb stripe-periodic errors), mean 1."""
    n, length = profiles.shape
    num = np.zeros(length)
    den = np.zeros(length)
    for rodmap, idx in zip(maps, halves):
        for first in range(0, idx.size, _CHUNK):
            sel = idx[first : first + _CHUNK]
            value = rodmap.sample(shift_px[sel], length, value_only=True)
            gv = gain[sel][:, None] * value
            num += np.sum(gv * (profiles[sel] - offset[sel][:, None]), axis=0)
            den += np.sum(gv * gv, axis=0)
    light = num / np.where(den > 0, den, 1.0)
    s = np.linspace(-1.0, 1.0, length)
    fit = np.polynomial.legendre.Legendre.fit(s, light, degree, w=np.sqrt(den / max(den.max(), 1e-300)))
    light = fit(s)
    return light / np.mean(light)


def warp_correction(shift_px: np.ndarray, frame_stretch: np.ndarray, reference: int, *, bin_px: float = 64.0,
                    weights=None, with_error: bool = False, stretch_var=None):
    """Per-frame shift correction from the frames' stretch against the map.

    A slowly varying error of the shifts (the map learned it: it is warped
    along the rod) shows as a stretch of each frame against the map; the
    correction is the stretch integrated along the rod,
    ``C(d) = int_{d_ref}^{d} stretch(s) ds``, with the stretch averaged in
    bins of ``bin_px`` of shift. A constant stretch (a scale error) gives
    ``C = stretch (d - d_ref)``. With ``with_error``, also the 1-sigma
    error of C at each frame: the bins' stretch means have the spread of the
    frames' stretches over sqrt(count); their errors add up along the rod
    from the reference (a random walk: the slow error's own uncertainty).
    (Shrinking each bin's mean toward its neighbours' by its noise was
    tried: the correction's error is the integral of the bins' noise, set by
    its lowest frequencies, which smoothing keeps; 30 noise draws: 4-7 %
    worse.)
    """
    d = np.asarray(shift_px, dtype=float)
    lo, hi = float(d.min()), float(d.max())
    nbins = max(1, int(np.ceil((hi - lo) / bin_px)))
    edges = lo + (hi - lo) * np.arange(nbins + 1) / nbins if hi > lo else np.array([lo, lo + 1.0])
    which = np.clip(np.searchsorted(edges, d, side="right") - 1, 0, edges.size - 2)
    w = np.ones_like(d) if weights is None else weights
    num = np.bincount(which, weights=w * frame_stretch, minlength=edges.size - 1)
    den = np.bincount(which, weights=w, minlength=edges.size - 1)
    filled = den > 0
    centres = 0.5 * (edges[:-1] + edges[1:])
    if not filled.any():
        return (np.zeros_like(d), np.zeros_like(d)) if with_error else np.zeros_like(d)
    mean = np.where(filled, num / np.where(filled, den, 1.0), 0.0)
    square = np.bincount(which, weights=w * frame_stretch**2, minlength=edges.size - 1)
    count = np.bincount(which, minlength=edges.size - 1)
    spread = np.sqrt(np.maximum(square / np.where(filled, den, 1.0) - mean**2, 0.0))
    var_mean = np.where(count > 1, spread**2 / np.maximum(count - 1, 1), 0.0)  # of each bin's mean
    if stretch_var is not None:
        # each bin mean's variance from the frames' own stretch noise (the spread also holds the
        # stretch's real variation within a bin, which the correction follows)
        model = np.bincount(which, weights=w * w * stretch_var, minlength=edges.size - 1)
        var_mean = np.where(filled, model / np.where(filled, den, 1.0) ** 2, 0.0)
    rate = np.interp(centres, centres[filled], mean[filled])
    # integrate the piecewise-linear stretch on a fine grid of shift
    grid = np.linspace(edges[0], edges[-1], 8 * (edges.size - 1) + 1)
    values = np.interp(grid, centres, rate)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(grid))])
    correction = np.interp(d, grid, integral)
    correction = correction - correction[reference]
    if not with_error:
        return correction
    var_bin = var_mean * np.diff(edges) ** 2  # each bin's mean's noise, times its width
    walk = np.concatenate([[0.0], np.cumsum(var_bin)])  # variance accumulated up to each edge
    at = np.interp(d, edges, walk)
    return correction, np.sqrt(np.abs(at - at[reference]))
