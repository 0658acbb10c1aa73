"""Exact solution of the force law: final depth and speed versus depth.

The equation of motion (paper Eq. 1) in depth ``s = -z >= 0`` and speed
``u = -v >= 0`` reads ``m du/dt = m G - m u^2/d1 - k s`` with ``G = g - f0/m``.
With ``w = u^2`` and ``c = 1/d1`` it is linear in ``s`` and gives Eq. 2,
written here cancellation-free with ``y = 2 c s``::

    w(s) = v0^2 e^{-y} + 2 G s (1 - e^{-y})/y - 2 (k/m) s^2 (y - 1 + e^{-y})/y^2

which at ``c = 0`` (``d1 = inf``) is the harmonic ``v0^2 + 2 G s - (k/m) s^2``.

The final depth (Eq. 3) is ``x = 2d/d1 = 1 + b + W0(X)`` with
``a = 2 v0^2/(k d1^2/m)``, ``b = 2 m G/(k d1)`` and ``X = (a-1-b) e^{-(1+b)}``.
Instead of evaluating that literally we solve the same defining equation in
one of two well-scaled forms, both by Newton's method from a start that is
accurate or bracketing:

* **near-harmonic** (``x_h = 2 c l < 1``, ``l`` the harmonic depth): with
  ``s = l sigma`` the root of
  ``P(sigma) = sigma^2 psi2(y sigma) - beta sigma psi1(y sigma) - alpha``,
  ``psi1(u) = expm1(u)/u``, ``psi2(u) = (u e^u - expm1(u))/u^2``; ``P`` is
  convex and increasing above the root and ``sigma = 1`` (the harmonic depth,
  an upper bound because inertial drag only slows the projectile) starts a
  monotone Newton sequence. This covers the Lambert-W branch point, d1 -> inf,
  v0 -> 0 and tiny k continuously, with every term of one sign;
* **strongly damped** (``x_h >= 1``): ``W0`` from ``scipy.special.lambertw``, or
  from ``w + ln w = ln X`` when ``X`` over- or underflows, then Newton on
  ``x - (1+b)(1-e^{-x}) - a e^{-x} = 0`` with ``a e^{-x}`` evaluated in logs.
"""

from __future__ import annotations

import numpy as np
from scipy.special import lambertw

from ._constants import G_CM_S2
from ._checks import check_finite, check_nonnegative, check_positive
from ._errors import SolverBudgetExceeded
from ._series import decay_gap_over_sq, expm1_over, one_minus_exp_over, phi_over_sq

__all__ = ["final_depth", "speed_at_depth", "force_law_params"]

_MAX_NEWTON = 60
_D1_MIN = 1.0 / np.finfo(float).max  # below it 1/d1 overflows
_SPRING_NEGLIGIBLE = 1e-17  # k d / (m |G|) below which the spring is dropped


def force_law_params(v0, m, k, d1, g, f0):
    """Check the force-law arguments; broadcast ``(v0, kappa=k/m, c=1/d1, G)``."""
    v0 = check_nonnegative(v0, "v0")
    m = check_positive(m, "m")
    k = check_nonnegative(k, "k")
    d1 = check_positive(d1, "d1", allow_inf=True)
    g = check_finite(g, "g")
    f0 = check_finite(f0, "f0")
    v0, m, k, d1, g, f0 = np.broadcast_arrays(v0, m, k, d1, g, f0)
    if (d1 < _D1_MIN).any():
        raise ValueError(f"`d1` must be >= {_D1_MIN:.4g} (1/d1 finite), got {d1[d1 < _D1_MIN].flat[0]}")
    with np.errstate(over="ignore"):  # overflow is rejected just below
        kappa = k / m
        f0_over_m = f0 / m
    for ratio, name in ((kappa, "k"), (f0_over_m, "f0")):
        bad = ~np.isfinite(ratio)
        if bad.any():
            raise ValueError(f"`{name}` / `m` must be finite, got {name}={({'k': k, 'f0': f0}[name])[bad].flat[0]}, "
                             f"m={m[bad].flat[0]}")
    grav = _effective_gravity(m, g, f0)
    bad = ~np.isfinite(grav)
    if bad.any():
        raise ValueError(f"`g` - `f0`/`m` must be finite, got g={g[bad].flat[0]}, f0/m={f0_over_m[bad].flat[0]}")
    return v0, kappa, 1.0 / d1, grav


def _split(a: np.ndarray):
    """Dekker split of a float64 into two 26-bit halves (a = hi + lo exactly)."""
    t = 134217729.0 * a
    hi = t - (t - a)
    return hi, a - hi


def _effective_gravity(m: np.ndarray, g: np.ndarray, f0: np.ndarray) -> np.ndarray:
    """``G = g - f0/m`` accurate to rounding even when ``f0`` is close to ``m g``.

    ``m g`` is formed exactly as ``p + e`` (Dekker's two-product), so
    ``(p - f0) + e`` has no cancellation error (Sterbenz) before dividing by m.
    """
    if not f0.any():
        return np.array(g, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        p = m * g
        m_hi, m_lo = _split(m)
        g_hi, g_lo = _split(g)
        e = ((m_hi * g_hi - p) + m_hi * g_lo + m_lo * g_hi) + m_lo * g_lo
        grav = ((p - f0) + e) / m
    return np.where(np.isfinite(grav), grav, g - f0 / m)


def _check_newton(active: np.ndarray, step: np.ndarray, root: np.ndarray, routine: str) -> None:
    """Raise SolverBudgetExceeded when Newton stopped at its budget far from a root.

    Entries still active after ``_MAX_NEWTON`` steps are accepted when their
    last step is below 1e-10 of the root (rounding noise around it).
    """
    if active.size and np.any(~(np.abs(step) <= 1e-10 * np.abs(root))):
        raise SolverBudgetExceeded(
            f"{routine} did not converge in {_MAX_NEWTON} Newton steps "
            f"(last relative step {float(np.max(np.abs(step) / np.maximum(np.abs(root), 1e-300))):.3g})"
        )


def _solve_near_harmonic(y: np.ndarray, beta: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Root sigma in (beta, 1] of P(sigma) (module docstring); monotone Newton."""
    sigma = np.ones_like(y)
    active = np.arange(y.size)
    last = (np.zeros(0), np.zeros(0))
    for _ in range(_MAX_NEWTON):
        if active.size == 0:
            break
        s, yy, bb = sigma[active], y[active], beta[active]
        u = yy * s
        residual = s * s * phi_over_sq(u) - bb * s * expm1_over(u) - alpha[active]
        step = residual / ((s - bb) * np.exp(u))
        new = s - step
        sigma[active] = new
        keep = ~(np.abs(step) <= 4e-16 * np.abs(new))
        active, last = active[keep], (step[keep], new[keep])
    _check_newton(active, *last, "the near-harmonic depth solver")
    return sigma


def _lambert_w0_from_log(log_x: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """W0(X) for X = sign * exp(log_x), without forming X when it over/underflows."""
    w = np.zeros_like(log_x)
    tiny = log_x < -30.0
    x_tiny = sign[tiny] * np.exp(log_x[tiny])
    w[tiny] = x_tiny * (1.0 - x_tiny)
    mid = ~tiny & (log_x <= 700.0)
    arg = sign[mid] * np.exp(log_x[mid])
    w[mid] = lambertw(np.maximum(arg, -np.exp(-1.0)), 0).real
    huge = ~tiny & ~mid  # only X > 0 gets here
    if huge.any():
        lx = log_x[huge]
        wh = lx - np.log(lx)
        for _ in range(6):
            wh = wh - (wh + np.log(wh) - lx) / (1.0 + 1.0 / wh)
        w[huge] = wh
    return w


def _solve_damped(log_a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Root x = 2 d/d1 of x - (1+b)(1-e^-x) - a e^-x for x_h >= 1."""
    with np.errstate(over="ignore"):
        a = np.exp(log_a)
    q = a - 1.0 - b
    with np.errstate(divide="ignore", invalid="ignore"):
        log_q = np.where(np.isfinite(q), np.log(np.abs(q)), log_a)
    w = _lambert_w0_from_log(log_q - (1.0 + b), np.sign(q))
    x = 1.0 + b + w
    # a net constant force against the motion far above the spring (b -> -inf): with
    # B = -(1 + b) the root solves (a + B) e^-x = x + B, where 1 + b + W cancels to nothing;
    # x = ln(a + B) - ln(B + x) from x = ln(1 + a/B) converges at once (slope 1/(B + x))
    opposed = b < -50.0
    if opposed.any():
        log_big = np.log(-(1.0 + b[opposed]))
        log_sum = np.logaddexp(log_a[opposed], log_big)
        guess = log_sum - log_big
        for _ in range(4):
            guess = log_sum - np.log(np.exp(log_big) + guess)
        x[opposed] = guess
    active = np.arange(x.size)
    last = (np.zeros(0), np.zeros(0))
    for _ in range(_MAX_NEWTON):
        if active.size == 0:
            break
        xx, bb = x[active], b[active]
        a_exp = np.exp(log_a[active] - xx)
        residual = xx + (1.0 + bb) * np.expm1(-xx) - a_exp
        slope = 1.0 - (1.0 + bb) * np.exp(-xx) + a_exp
        step = residual / slope
        # the root has a e^-x <= x, so x >= ln a - 709 keeps a e^-x finite
        x[active] = np.maximum(xx - step, log_a[active] - 709.0)
        keep = ~(np.abs(step) <= 4e-16 * np.abs(x[active]))
        active, last = active[keep], (step[keep], x[active][keep])
    _check_newton(active, *last, "the damped depth solver (Eq. 3)")
    return x


def _depth_core(v0: np.ndarray, kappa: np.ndarray, c: np.ndarray, grav: np.ndarray) -> np.ndarray:
    """Final depth for 1-d arrays of speed, k/m, 1/d1 and effective gravity G."""
    depth = np.empty_like(v0)
    at_rest = (v0 == 0) & (grav <= 0)
    depth[at_rest] = 0.0

    braking = (grav < 0) & ~at_rest
    stop_braking = np.full_like(v0, np.inf)
    stop_braking[braking] = _braking_depth(v0[braking], c[braking], grav[braking])
    # the spring only shortens the braking depth; drop it when it adds < 1e-17
    with np.errstate(over="ignore", invalid="ignore"):
        negligible = kappa * stop_braking <= _SPRING_NEGLIGIBLE * -grav
    no_spring = ((kappa == 0) | (braking & negligible)) & ~at_rest
    depth[no_spring] = stop_braking[no_spring]

    spring = ~no_spring & ~at_rest
    if spring.any():
        depth[spring] = _spring_depth(v0[spring], kappa[spring], c[spring], grav[spring])
    return depth


def _braking_depth(vv: np.ndarray, cc: np.ndarray, gg: np.ndarray) -> np.ndarray:
    """Stop depth for k = 0 and G < 0: ``ln(1 + c v0^2/|G|)/(2c)`` (``v0^2/(2|G|)`` at c = 0)."""
    brake = -gg
    with np.errstate(over="ignore"):  # inf: the depth exceeds the float range
        harmonic = (vv / brake) * vv / 2.0
        z = cc * vv / brake * vv
    out = harmonic.copy()
    nz = (z != 0) & np.isfinite(z)
    out[nz] = np.log1p(z[nz]) / (2.0 * cc[nz])
    huge = ~np.isfinite(z)
    out[huge] = (np.log(cc[huge]) + 2.0 * np.log(vv[huge]) - np.log(brake[huge])) / (2.0 * cc[huge])
    return out


def _spring_depth(vv: np.ndarray, kk: np.ndarray, cc: np.ndarray, gg: np.ndarray) -> np.ndarray:
    """Stop depth for k > 0 (spring not negligible), near-harmonic or strongly damped."""
    # harmonic depth ell = (G + sqrt(G^2 + kappa v0^2))/kappa in units of q = sqrt(kappa)
    q = np.sqrt(kk)
    r = gg / q
    h = np.hypot(r, vv)
    up = gg > 0
    # q ell = r + h (G > 0) or v0^2/(h - r) (G <= 0), both cancellation-free; ell is inf
    # when the harmonic depth exceeds the float range (kappa subnormal: q down to 2e-162)
    with np.errstate(over="ignore", invalid="ignore"):
        q_ell = np.where(up, r + h, vv * (vv / np.where(up, 1.0, h - r)))
        ell = q_ell / q
        beta = r / q_ell
        alpha = 0.5 * (vv / q_ell) ** 2
        x_h = np.where(cc > 0, 2.0 * cc * ell, 0.0)  # inf only means "strongly damped"
    out = np.empty_like(vv)
    # without drag the depth is the harmonic one: beyond the float range, inf
    beyond = np.isinf(ell) & (cc == 0)
    out[beyond] = np.inf
    near = (x_h < 1.0) & ~beyond
    out[near] = ell[near] * _solve_near_harmonic(x_h[near], beta[near], alpha[near])
    far = ~near & ~beyond
    if far.any():
        vf, kf, cf, gf = vv[far], kk[far], cc[far], gg[far]
        with np.errstate(divide="ignore"):
            log_a = np.log(2.0) + 2.0 * np.log(vf) + 2.0 * np.log(cf) - np.log(kf)
        with np.errstate(over="ignore"):
            b = 2.0 * gf * (cf / kf)
        # b -> +inf: x = 1 + b to rounding, d = 1/(2c) + G/kappa (inf when that overflows)
        quasi_static = np.isinf(b) | ((b > 50.0) & (log_a - b < -40.0))
        res = np.empty_like(vf)
        with np.errstate(over="ignore"):
            res[quasi_static] = 0.5 / cf[quasi_static] + gf[quasi_static] / kf[quasi_static]
        rest = ~quasi_static
        res[rest] = _solve_damped(log_a[rest], b[rest]) / (2.0 * cf[rest])
        out[far] = res
    return out


def final_depth(v0, *, m, k, d1, g=G_CM_S2, f0=0.0):
    """Final penetration depth of the force law (paper Eq. 3).

    Parameters
    ----------
    v0 : float or ndarray, cm/s
        Impact speed at the surface, >= 0.
    m : float or ndarray, g
        Projectile mass (including rod), > 0.
    k : float or ndarray, g/s^2
        Frictional drag coefficient, >= 0 (0: no depth-proportional force).
    d1 : float or ndarray, cm
        Inertial drag length, > 0; ``inf`` for no inertial drag.
    g : float or ndarray, cm/s^2
        Gravitational acceleration (default `fitting.G_CM_S2` = 980).
    f0 : float or ndarray, dyn
        Constant stopping force (enters as ``g -> g - f0/m``).

    Returns
    -------
    depth_cm : float or ndarray, cm
        Depth where the speed first reaches 0, broadcast over all arguments;
        ``inf`` where the projectile never stops (``k = 0`` and ``f0 <= m g``),
        0 where it never moves (``v0 = 0`` and ``f0 >= m g``).

    Raises
    ------
    ValueError
        For NaN, negative ``v0``/``k``, non-positive ``m``/``d1``, non-finite ``g``/``f0``.

    Notes
    -----
    Eq. 3: ``2d/d1 = 1 + 2mG/(k d1) + W0((2 m v0^2 - 2 m G d1 - k d1^2) /
    (k d1^2 e^{1 + 2mG/(k d1)}))``, ``G = g - f0/m``, on the principal branch
    (W-1 gives the trivial root at v0 = 0 or a negative depth). It is solved
    in well-scaled variables (see the module docstring), agreeing with a
    50-digit evaluation to about 1e-15 relative at every extreme, including
    the branch point, ``d1 -> inf`` (harmonic limit
    ``d = (G + sqrt(G^2 + k v0^2/m)) m/k``) and overflowing exponentials.

    Examples
    --------
    Substituting back into Eq. 2 gives v^2(d) = 0:

    >>> m, k, d1, v0 = 50.0, 4.0e5, 5.0, 200.0
    >>> d = final_depth(v0, m=m, k=k, d1=d1)
    >>> e = np.exp(-2 * d / d1)
    >>> w = v0**2 * e - k * d1 * d / m + (980 * d1 + k * d1**2 / (2 * m)) * (1 - e)
    >>> bool(abs(w) < 1e-10 * v0**2)
    True
    """
    v0, kappa, c, grav = force_law_params(v0, m, k, d1, g, f0)
    shape = v0.shape
    depth = _depth_core(v0.ravel(), kappa.ravel(), c.ravel(), grav.ravel())
    return depth.reshape(shape)[()]


def _speed_sq(depth: np.ndarray, v0, kappa, c, grav) -> np.ndarray:
    """w(s)/S^2 of Eq. 2 in the cancellation-free form (module docstring) and the scale S.

    ``S = max(v0 e^(-y/2), sqrt(|G| s), sqrt(kappa) s)``, ``y = 2 c s``, keeps
    every term of order 1: with ``v0`` instead of its decayed value a huge
    ``v0`` far into its drag decay gave 0 (``v0`` 1e200, ``d1`` 10 cm: e^-y
    underflows while the speed is still ~1e4 cm/s).
    """
    with np.errstate(over="ignore"):  # y = inf is the limit e^-y = 0
        y = 2.0 * c * depth
    decayed = v0 * np.exp(-0.5 * y)
    lost = (decayed < 1e-290) & (v0 > 0) & np.isfinite(y)  # e^(-y/2) underflowed before v0 scaled it
    decayed[lost] = np.exp(np.log(v0[lost]) - 0.5 * y[lost])
    scale = np.maximum.reduce([decayed, np.sqrt(np.abs(grav)) * np.sqrt(depth), np.sqrt(kappa) * depth])
    scale = np.where(scale > 0, scale, 1.0)
    w = (
        (decayed / scale) ** 2
        + 2.0 * np.sign(grav) * (np.sqrt(np.abs(grav)) * np.sqrt(depth) / scale) ** 2 * one_minus_exp_over(y)
        - 2.0 * (np.sqrt(kappa) * depth / scale) ** 2 * decay_gap_over_sq(y)
    )
    return w, scale


def speed_at_depth(depth, v0, *, m, k, d1, g=G_CM_S2, f0=0.0):
    """Speed of the projectile at a given depth (paper Eq. 2).

    Parameters
    ----------
    depth : float or ndarray, cm
        Depth below the surface, >= 0.
    v0, m, k, d1, g, f0
        As in :func:`final_depth` (cm/s, g, g/s^2, cm, cm/s^2, dyn).

    Returns
    -------
    speed_cm_s : float or ndarray, cm/s
        ``|v|`` at that depth, broadcast over all arguments; 0 at and beyond
        the final depth (the projectile rests once stopped).

    Raises
    ------
    ValueError
        For negative or NaN depth and the argument errors of :func:`final_depth`.

    Notes
    -----
    Eq. 2 with ``z`` the depth (not the negative coordinate):
    ``v^2/v0^2 = e^{-2z/d1} - k d1 z/(m v0^2) + (g d1/v0^2 + k d1^2/(2 m v0^2))
    (1 - e^{-2z/d1})``, evaluated without cancellation at small ``z/d1``
    (``-expm1`` and series), so it reaches the harmonic form at ``d1 = inf``.

    Examples
    --------
    >>> float(speed_at_depth(0.0, 123.0, m=10.0, k=1.0e5, d1=3.0))
    123.0
    """
    depth = check_nonnegative(depth, "depth", allow_inf=True)
    v0, kappa, c, grav = force_law_params(v0, m, k, d1, g, f0)
    depth, v0, kappa, c, grav = np.broadcast_arrays(depth, v0, kappa, c, grav)
    shape = depth.shape
    depth, v0, kappa, c, grav = (a.ravel() for a in (depth, v0, kappa, c, grav))
    stop = _depth_core(v0, kappa, c, grav)
    moving = depth < stop
    speed = np.zeros_like(depth)
    w, scale = _speed_sq(depth[moving], v0[moving], kappa[moving], c[moving], grav[moving])
    speed[moving] = scale * np.sqrt(np.maximum(w, 0.0))
    return speed.reshape(shape)[()]
