"""Depth and speed versus time since contact (integration of paper Eq. 1)."""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from scipy.integrate import solve_ivp

from ._constants import G_CM_S2
from ._checks import check_nonnegative
from ._depth import _depth_core, _speed_sq, force_law_params
from ._budget import check_time_budget
from ._errors import SolverBudgetExceeded

__all__ = ["impact_trajectory", "stop_trajectory", "time_to_stop"]

_STIFF = 50.0  # c L above which the implicit Radau method is used
_MAX_STIFFNESS = 1e4  # c L above which the integration is refused (see _check_stiffness)
MAX_RHS_EVALUATIONS = 100_000
"""Budget of right-hand-side evaluations of one ODE solution (SolverBudgetExceeded past it)."""
MAX_HORIZON_STEPS = 12
"""Times time_to_stop may extend its integration horizon (x4 each) before giving up."""
_CLOCK_CHECK_EVERY = 64  # ODE evaluations between looks at the thread's time budget
_QUADRATURE_NODES = (64, 128)
_QUADRATURE_RTOL = 1e-10


class _Budget(Exception):
    """Internal: the ODE right-hand side reached MAX_RHS_EVALUATIONS."""


def _scales(t_max: float, stop: float, v0: float, kappa: float, c: float, grav: float):
    """Length and speed scales ``(L, V)`` of the motion up to ``t_max`` (finite, > 0).

    ``L`` bounds the depth reached by ``t_max`` (the final depth, or the reach
    at the largest possible speed ``max(v0 + G+ t, terminal)``); ``V`` is the
    largest of the speeds the force law can produce over ``L``. Python floats
    overflow to ``inf`` silently, and ``min`` picks the finite bound.
    """
    g_plus = max(grav, 0.0)
    reach = v0 * t_max + 0.5 * g_plus * t_max * t_max
    if c > 0:
        reach = min(reach, max(v0, math.sqrt(g_plus) / math.sqrt(c)) * t_max)
    length = min(stop, reach)
    if not 0.0 < length < math.inf:
        length = stop if 0.0 < stop < math.inf else max(v0 * t_max, 1e-300)
    velocity = max(v0, math.sqrt(abs(grav)) * math.sqrt(length), math.sqrt(kappa) * length)
    return length, velocity


def _check_stiffness(length: float, c: float) -> None:
    """Refuse ``d1`` so far below the depth scale that the integration is hopeless."""
    if c * length > _MAX_STIFFNESS:
        raise ValueError(
            f"`d1` must be >= {1 / _MAX_STIFFNESS:g} x the depth scale of the motion "
            f"({length:.6g} cm) for impact_trajectory/time_to_stop, got {1 / c:.6g}"
        )


def _one_trajectory(t_s: np.ndarray, v0: float, kappa: float, c: float, grav: float,
                    rtol: float = 1e-12, *, with_stop: bool = False, check: bool = False):
    """Depth and speed at sorted times ``t_s`` for one parameter set (and the stop time).

    Integrates Eq. 1 in units of ``L`` and ``V`` from :func:`_scales`
    (``s = L x``, ``u = V y``, ``t = (L/V) tau``), so that every coefficient
    of ``x' = y``, ``y' = G L/V^2 - c L y^2 - kappa L^2/V^2 x`` is at most
    ``c L`` and nothing in the solver over- or underflows. ``check`` refuses
    ``c L > 1e4`` (public callers); fits exploring parameters skip the check.
    """
    depth = np.zeros_like(t_s)
    speed = np.zeros_like(t_s)
    stop = float(_depth_core(*(np.array([x]) for x in (v0, kappa, c, grav)))[0])
    if stop == 0.0 or t_s.size == 0:
        return (depth, speed, 0.0 if stop == 0.0 else np.nan) if with_stop else (depth, speed)
    t_max = float(t_s[-1])
    if t_max == 0.0:
        speed[:] = v0
        return (depth, speed, np.nan) if with_stop else (depth, speed)
    length, velocity = _scales(t_max, stop, v0, kappa, c, grav)
    if check:
        _check_stiffness(length, c)
    time_unit = length / velocity
    accel = grav * (length / velocity) / velocity
    drag = c * length
    spring = kappa * (length / velocity) * (length / velocity)  # no float ** (OverflowError)
    tau_max = t_max / time_unit

    calls = [0]

    def rhs(_t, state):
        calls[0] += 1
        if calls[0] > MAX_RHS_EVALUATIONS:
            raise _Budget
        if not calls[0] % _CLOCK_CHECK_EVERY:
            check_time_budget("the force-law ODE")
        x, y = state
        return (y, accel - drag * y * y - spring * x)

    def jac(_t, state):
        return ((0.0, 1.0), (-spring, -2.0 * drag * state[1]))

    def stopped(_t, state):
        return state[1]

    stopped.terminal = True
    stopped.direction = -1
    options = dict(method="Radau", jac=jac) if drag > _STIFF else dict(method="DOP853")
    # under strong drag the speed creeps at ~sqrt((G + kappa L)/(c L)) V: resolve that too
    creep = min(1.0, math.sqrt((abs(accel) + spring) / drag)) if drag > 1.0 else 1.0
    try:
        solution = solve_ivp(
            rhs, (0.0, tau_max), (0.0, v0 / velocity), rtol=rtol,
            atol=(1e-2 * rtol, 1e-2 * rtol * creep), dense_output=True, events=stopped, **options,
        )
    except _Budget:
        raise SolverBudgetExceeded(
            f"the force-law ODE needed more than {MAX_RHS_EVALUATIONS} evaluations up to "
            f"t = {t_max:.6g} s (v0 {v0:.6g} cm/s, k/m {kappa:.6g} 1/s^2, 1/d1 {c:.6g} 1/cm, "
            f"G {grav:.6g} cm/s^2): ask for earlier times or less extreme parameters"
        ) from None
    t_stop = solution.t_events[0][0] * time_unit if solution.t_events[0].size else np.inf
    moving = t_s < t_stop
    if moving.any():
        states = solution.sol(t_s[moving] / time_unit)
        depth[moving] = np.clip(states[0] * length, 0.0, stop)
        speed[moving] = np.maximum(states[1] * velocity, 0.0)
        speed[moving & (t_s == 0.0)] = v0
    depth[~moving] = stop
    if with_stop:
        return depth, speed, t_stop
    return depth, speed


@functools.lru_cache(maxsize=1)
def _gauss_legendre():
    """Nodes and weights of the 64- and 128-point rules (computed once)."""
    return tuple(np.polynomial.legendre.leggauss(n) for n in _QUADRATURE_NODES)


def _stop_time_quadrature(v0: float, kappa: float, c: float, grav: float, stop: float):
    """``t_stop = int_0^d ds / u(s)`` by Gauss-Legendre in ``s = d (1 - cos theta) / 2``.

    The substitution removes the inverse-square-root end points (``u ~ sqrt(d - s)``
    at the stop, ``u ~ sqrt(s)`` from rest), so the integrand
    ``d sin(theta) / (2 u)`` is smooth. Returns ``(t, converged)`` with
    converged meaning the 64- and 128-node rules agree to 1e-10.
    """
    values = []
    for nodes, weights in _gauss_legendre():
        n = nodes.size
        theta = 0.5 * math.pi * (nodes + 1.0)
        depth = stop * np.sin(0.5 * theta) ** 2  # = d (1 - cos theta) / 2, no cancellation
        params = (np.full(n, v0), np.full(n, kappa), np.full(n, c), np.full(n, grav))
        w, scale = _speed_sq(depth, *params)
        speed = scale * np.sqrt(np.maximum(w, 0.0))
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            integrand = stop * np.sin(theta) / (2.0 * speed)
            values.append(float(0.5 * math.pi * np.sum(weights * integrand)))
    coarse, fine = values
    converged = math.isfinite(fine) and fine > 0 and abs(fine - coarse) <= _QUADRATURE_RTOL * fine
    return fine, converged


def time_to_stop(v0, *, m, k, d1, g=G_CM_S2, f0=0.0):
    """Time from contact until the projectile stops [s] (inf if it never does).

    Parameters and broadcasting as in :func:`fitting.final_depth`.

    Raises
    ------
    ValueError
        For the argument errors of :func:`fitting.final_depth`, and for d1
        below 1e-4 of the final depth (too stiff to integrate).
    SolverBudgetExceeded
        When neither the quadrature converges nor the ODE reaches the stop
        within its budgets (``MAX_RHS_EVALUATIONS`` evaluations,
        ``MAX_HORIZON_STEPS`` horizon extensions).

    Notes
    -----
    ``t_stop = int_0^d ds / u(s)`` with ``u(s)`` the exact Eq. 2 and ``d``
    Eq. 3, in ``s = d (1 - cos theta)/2`` (the substitution makes the
    integrand smooth at both ends): the integral of its Chebyshev
    interpolant at 64 points (Fejer's first rule), when the 32-point one
    agrees to 1e-10; else Gauss-Legendre quadrature, and when its 64- and
    128-node rules disagree by more than 1e-10 the stop is the first zero of
    the speed of Eq. 1 integrated in time (DOP853/Radau, rtol 1e-12) over a
    horizon started at the quadrature's estimate. The cost is therefore
    bounded whatever the parameters (issue 12: ``m = 1e-6, k = 1e-300,
    d1 = 1e9, v0 = 1e6, g = 1e-300`` stops after 8.67e145 s and used to grow
    the horizon without end).

    Examples
    --------
    >>> import math
    >>> w = math.sqrt(2e4 / 2.0)  # d1 = inf, v0 = 0: half a period of the oscillator
    >>> bool(abs(time_to_stop(0.0, m=2.0, k=2e4, d1=math.inf) - math.pi / w) < 1e-9)
    True
    """
    v0, kappa, c, grav = force_law_params(v0, m, k, d1, g, f0)
    shape = v0.shape
    flat = [a.ravel() for a in (v0, kappa, c, grav)]
    out = np.empty(flat[0].size)
    for i, row in enumerate(zip(*flat)):
        v, kk, cc, gg = map(float, row)
        stop = float(_depth_core(*(np.array([x]) for x in row))[0])
        if stop == 0.0:
            out[i] = 0.0
            continue
        if not np.isfinite(stop):
            out[i] = np.inf
            continue
        _check_stiffness(stop, cc)
        out[i] = _stop_time(v, kk, cc, gg, stop)
    return out.reshape(shape)[()]


_NO_QUADRATURE = ("the stop time's quadratures do not converge for these parameters and "
                  "ode_fallback=False")


def _stop_time(v: float, kk: float, cc: float, gg: float, stop: float, *,
               ode_fallback: bool = True) -> float:
    """The stop time of one parameter set: the Chebyshev clock, else Gauss-Legendre, else the ODE."""
    clock = _stop_clock(stop, (v, kk, cc, gg))
    if clock is not None:
        return clock.t_stop
    estimate, converged = _stop_time_quadrature(v, kk, cc, gg, stop)
    if converged:
        return estimate
    if not ode_fallback:
        raise SolverBudgetExceeded(_NO_QUADRATURE)
    return _stop_time_ode(v, kk, cc, gg, estimate)


def _stop_time_ode(v: float, kk: float, cc: float, gg: float, estimate: float) -> float:
    """First zero of the speed by integration, the horizon grown x4 at most MAX_HORIZON_STEPS times."""
    horizon = 1.25 * estimate if math.isfinite(estimate) and estimate > 0 else 1.0
    for _ in range(MAX_HORIZON_STEPS + 1):
        *_, t_stop = _one_trajectory(np.array([0.0, horizon]), v, kk, cc, gg, with_stop=True,
                                     check=True)
        if np.isfinite(t_stop):
            return float(t_stop)
        horizon *= 4.0
    raise SolverBudgetExceeded(
        f"time_to_stop found no stop within {horizon / 4.0:.6g} s after {MAX_HORIZON_STEPS} "
        f"horizon extensions (v0 {v:.6g} cm/s, k/m {kk:.6g} 1/s^2, 1/d1 {cc:.6g} 1/cm, "
        f"G {gg:.6g} cm/s^2)"
    )


def impact_trajectory(t_s, v0, *, m, k, d1, g=G_CM_S2, f0=0.0):
    """Depth and speed of the projectile at times since contact.

    Parameters
    ----------
    t_s : float or ndarray, s
        Times since contact, >= 0.
    v0, m, k, d1, g, f0
        As in :func:`fitting.final_depth` (cm/s, g, g/s^2, cm, cm/s^2, dyn).

    Returns
    -------
    depth_cm : float or ndarray, cm
        Depth below the surface, broadcast over all arguments.
    speed_cm_s : float or ndarray, cm/s
        Downward speed ``-v``; 0 once the projectile has stopped.

    Raises
    ------
    ValueError
        For negative or NaN times and the argument errors of ``final_depth``.

    Notes
    -----
    Integrates ``ds/dt = u``, ``du/dt = G - u^2/d1 - (k/m) s`` (paper Eq. 1 with
    ``G = g - f0/m``) with DOP853 at rtol 1e-12 up to the first ``u = 0`` (in
    time the stop is a regular point: ``u`` reaches 0 linearly, the
    ``sqrt(d - s)`` singularity is only in the depth domain). After the stop
    the projectile rests at the final depth (``k d >= m G`` there); when it
    never stops (``k = 0``, ``f0 <= m g``) it keeps moving. Each distinct
    parameter set is integrated once.

    Examples
    --------
    >>> from fitting import final_depth
    >>> t = np.linspace(0.0, 0.2, 5)
    >>> depth, speed = impact_trajectory(t, 150.0, m=60.0, k=5.0e5, d1=4.0)
    >>> bool(np.isclose(depth[-1], final_depth(150.0, m=60.0, k=5.0e5, d1=4.0)))
    True
    """
    t_s = check_nonnegative(t_s, "t_s")
    v0, kappa, c, grav = force_law_params(v0, m, k, d1, g, f0)
    t_s, v0, kappa, c, grav = np.broadcast_arrays(t_s, v0, kappa, c, grav)
    shape = t_s.shape
    t_flat = t_s.ravel()
    params = np.stack([a.ravel() for a in (v0, kappa, c, grav)], axis=1)
    depth = np.empty_like(t_flat)
    speed = np.empty_like(t_flat)
    unique, inverse = np.unique(params, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    for index, row in enumerate(unique):
        members = np.flatnonzero(inverse == index)
        order = np.argsort(t_flat[members], kind="stable")
        chosen = members[order]
        d_part, u_part = _one_trajectory(t_flat[chosen], *map(float, row), check=True)
        depth[chosen] = d_part
        speed[chosen] = u_part
    return depth.reshape(shape)[()], speed.reshape(shape)[()]


_CLOCK_ORDERS = (32, 64)  # Chebyshev orders of the stop clock (the first checks the second)
_CLOCK_RTOL = 1e-10  # their stop times must agree to this
_CLOCK_GRID = 513  # points of the clock's table for the first guess of its inverse


class _Clock(NamedTuple):
    """``t(x)`` with ``theta = pi (x + 1) / 2`` as Chebyshev coefficients, ``dt/dx`` too."""

    series: np.ndarray  # t(x) [s], n + 1 coefficients, t(-1) = 0
    rate: np.ndarray  # dt/dx [s], n coefficients
    t_stop: float  # t(1) [s]


def _chebyshev_basis(x: np.ndarray, n: int) -> np.ndarray:
    """``T_k(x) = Re(e^{i k arccos x})`` for k < n at each x (rows), by repeated products."""
    turn = np.exp(1j * np.arccos(np.clip(x, -1.0, 1.0)))
    powers = np.empty((x.size, n), dtype=complex)
    powers[:, 0] = 1.0
    powers[:, 1:] = turn[:, None]
    return np.cumprod(powers, axis=1).real


@functools.lru_cache(maxsize=1)
def _clock_rules():
    """The clock's linear maps, from Eq. 2's values at the points (computed once).

    Returns ``theta`` (every order's first-kind Chebyshev points, one
    evaluation), the coarse order's stop-time weights (Fejer's first rule),
    the fine order's maps to the coefficients of ``dt/dx`` and of ``t(x)``
    (the antiderivative vanishing at x = -1), and the table's grid with the
    basis there.
    """
    maps = []
    for n in _CLOCK_ORDERS:
        angle = math.pi * (np.arange(n) + 0.5) / n
        to_rate = (0.5 * math.pi) * (2.0 / n) * np.cos(np.outer(np.arange(n), angle))
        to_rate[0] *= 0.5  # values -> Chebyshev coefficients of dt/dx (d/dx = pi/2 d/dtheta)
        integrate = np.polynomial.chebyshev.chebint(np.eye(n), lbnd=-1.0, axis=0)  # (n + 1, n)
        maps.append((np.cos(angle), to_rate, integrate @ to_rate))
    (coarse_x, _, coarse_series), (fine_x, fine_rate, fine_series) = maps
    theta = 0.5 * math.pi * (np.concatenate([coarse_x, fine_x]) + 1.0)
    grid = np.linspace(-1.0, 1.0, _CLOCK_GRID)
    return (theta, coarse_series.sum(axis=0), fine_rate, fine_series, grid,
            _chebyshev_basis(grid, fine_series.shape[0]))


def _stop_clock(stop: float, params) -> _Clock | None:
    """The time since contact as a Chebyshev series in theta (``s = d sin^2(theta/2)``).

    ``dt/dtheta = d sin(theta) / (2 u)`` is smooth on [0, pi] (see
    :func:`_theta_integrand`); its interpolant at 64 Chebyshev points,
    integrated term by term, is ``t(theta)`` (at ``theta = pi`` this is
    Fejer's first rule for the stop time). None when the 32-point rule's
    stop time differs by more than ``_CLOCK_RTOL`` (an integrand that changes
    faster than 32 points resolve) or a value is not finite and positive.
    """
    theta, coarse_weights, to_rate, to_series, _, _ = _clock_rules()
    values, _ = _theta_integrand(theta, stop, params)
    if not (np.all(np.isfinite(values)) and np.all(values > 0)):
        return None
    n_coarse = coarse_weights.size
    coarse = float(coarse_weights @ values[:n_coarse])
    series = to_series @ values[n_coarse:]
    t_stop = float(np.sum(series))  # T_k(1) = 1
    if not (math.isfinite(t_stop) and t_stop > 0 and abs(t_stop - coarse) <= _CLOCK_RTOL * t_stop):
        return None
    return _Clock(series, to_rate @ values[n_coarse:], t_stop)


def _invert_clock(n: int, stop: float, params, clock: _Clock):
    """``(t_s, theta(t_s), u(theta))`` at ``t_s = linspace(0, t_stop, n)`` (inner samples) from
    the clock: a cubic Hermite guess from its table, then Newton steps on the series; None
    when they do not reach ``_INVERSION_RTOL`` of the stop time."""
    *_, grid, on_grid = _clock_rules()
    times = np.linspace(0.0, clock.t_stop, n)
    t_s = times[1:-1]
    table = on_grid @ clock.series
    slopes = on_grid[:, :clock.rate.size] @ clock.rate  # dt/dx at the grid
    if not np.all(np.diff(table) > 0):
        return None
    cell = np.clip(np.searchsorted(table, t_s, side="right") - 1, 0, grid.size - 2)
    low, span = table[cell], table[cell + 1] - table[cell]
    width = grid[cell + 1] - grid[cell]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        f = np.clip((t_s - low) / span, 0.0, 1.0)
        m_low, m_high = span / (width * slopes[cell]), span / (width * slopes[cell + 1])
        hermite = np.isfinite(m_low) & np.isfinite(m_high) & (m_low > 0) & (m_high > 0)
        curve = np.where(hermite, f * f * (3 - 2 * f) + f * (1 - f) ** 2 * m_low
                         + f * f * (f - 1) * m_high, f)
    x = grid[cell] + np.clip(curve, 0.0, 1.0) * width
    tolerance = _INVERSION_RTOL * clock.t_stop
    for _ in range(_NEWTON_STEPS + 1):
        basis = _chebyshev_basis(x, clock.series.size)
        residual = basis @ clock.series - t_s
        rate = basis[:, :clock.rate.size] @ clock.rate
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(np.isfinite(rate) & (rate > 0), residual / rate, 0.0)
        x = np.clip(x - step, -1.0, 1.0)
        if np.all(np.abs(residual) <= tolerance):
            break  # converged; the step just taken (quadratic from there) polishes it
    else:
        return None
    theta = 0.5 * math.pi * (x + 1.0)
    _, speed = _theta_integrand(theta, stop, params)
    return times, theta, speed


_PANELS = 128  # panels of stop_trajectory's cumulative quadrature in theta
_PANEL_NODES = 4  # Gauss-Legendre nodes per panel (error ~ (pi/128)^8 of a smooth integrand)
_NEWTON_STEPS = 3
_INVERSION_RTOL = 1e-10


def _theta_integrand(theta: np.ndarray, stop: float, params):
    """``dt/dtheta = d sin(theta) / (2 u(s))`` with ``s = d sin^2(theta/2)``, and ``u`` (Eq. 2)."""
    depth = stop * np.sin(0.5 * theta) ** 2
    w, scale = _speed_sq(depth, *(np.full(depth.shape, p) for p in params))
    speed = scale * np.sqrt(np.maximum(w, 0.0))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return stop * np.sin(theta) / (2.0 * speed), speed


@functools.lru_cache(maxsize=1)
def _panel_rule():
    """The per-panel Gauss-Legendre rule, and every node of one call in theta (computed once).

    One evaluation of Eq. 2 serves the panels (``_PANELS`` x ``_PANEL_NODES``
    nodes) and the 64- and 128-node rules of :func:`_stop_time_quadrature`.
    """
    nodes, weights = np.polynomial.legendre.leggauss(_PANEL_NODES)
    edges = np.linspace(0.0, math.pi, _PANELS + 1)
    half = 0.5 * (edges[1] - edges[0])
    inner = (edges[:-1, None] + half * (nodes + 1.0)).ravel()
    whole = [0.5 * math.pi * (x + 1.0) for x, _ in _gauss_legendre()]
    return nodes, weights, edges, half, np.concatenate([inner, *whole, edges])


def _theta_of_time(n: int, stop: float, params, t_stop_known: float | None = None):
    """``(t_s, theta(t_s), u(theta))`` at ``t_s = linspace(0, t_stop, n)`` (inner samples);
    None where the quadrature or the inversion fails. ``t_stop_known`` (the clock's, which
    :func:`time_to_stop` gives) is used as the stop time when the rules agree with it."""
    nodes, weights, edges, half, everywhere = _panel_rule()
    values, _ = _theta_integrand(everywhere, stop, params)
    n_inner = _PANELS * _PANEL_NODES
    panels = values[:n_inner].reshape(_PANELS, _PANEL_NODES)
    rules = []
    start = n_inner
    for _, rule_weights in _gauss_legendre():  # as _stop_time_quadrature
        rules.append(float(0.5 * math.pi * np.sum(rule_weights * values[start:start + rule_weights.size])))
        start += rule_weights.size
    edge_slope = values[start:]  # dt/dtheta at the panel edges (0 or NaN at the ends)
    coarse, t_stop = rules
    if not (math.isfinite(t_stop) and t_stop > 0
            and abs(t_stop - coarse) <= _QUADRATURE_RTOL * t_stop):
        return None
    cumulative = np.concatenate(([0.0], np.cumsum(half * panels @ weights)))
    total = cumulative[-1]
    if not (math.isfinite(total) and abs(total - t_stop) <= 1e-9 * t_stop):
        return None
    if t_stop_known is not None:
        if abs(t_stop_known - t_stop) > 1e-9 * t_stop:
            return None
        t_stop = t_stop_known
    cumulative *= t_stop / total  # the stop time of the 128-node rule, to the last digit
    times = np.linspace(0.0, t_stop, n)
    t_s = times[1:-1]
    panel = np.clip(np.searchsorted(cumulative, t_s, side="right") - 1, 0, _PANELS - 1)
    low, high = edges[panel], edges[panel + 1]
    span = cumulative[panel + 1] - cumulative[panel]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        fraction = np.clip(np.where(span > 0, (t_s - cumulative[panel]) / span, 0.0), 0.0, 1.0)
        # cubic Hermite of theta(t) on the panel (d theta/dt = 1/slope at its edges), where
        # both edge slopes are finite and > 0; else the straight line
        dtheta = high - low
        m_low = span / (dtheta * edge_slope[panel])
        m_high = span / (dtheta * edge_slope[panel + 1])
        hermite = np.isfinite(m_low) & np.isfinite(m_high) & (m_low > 0) & (m_high > 0)
        f = fraction
        h10, h01, h11 = f * (1 - f) ** 2, f * f * (3 - 2 * f), f * f * (f - 1)
        curve = np.where(hermite, h01 + h10 * m_low + h11 * m_high, f)
    theta = low + np.clip(curve, 0.0, 1.0) * dtheta
    residual = np.full_like(theta, np.inf)
    speed = np.zeros_like(theta)
    for _ in range(_NEWTON_STEPS):
        # t(theta) = t(panel start) + the panel rule over [panel start, theta]; and dt/dtheta
        width = 0.5 * (theta - low)
        points = np.concatenate([low[:, None] + width[:, None] * (nodes + 1.0), theta[:, None]],
                                axis=1)
        values, speeds = _theta_integrand(points, stop, params)
        residual = cumulative[panel] + width * (values[:, :-1] @ weights) - t_s
        slope, speed = values[:, -1], speeds[:, -1]
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(np.isfinite(slope) & (slope > 0), residual / slope, 0.0)
        theta = np.clip(theta - step, low, high)
        if np.all(np.abs(residual) <= _INVERSION_RTOL * t_stop):
            break  # the step just taken converged quadratically from there
    # the last residual was measured before the last (quadratically converging) step,
    # and the speed there: the step moves theta by at most that residual / slope
    if not np.all(np.abs(residual) <= _INVERSION_RTOL * t_stop):
        return None
    return times, theta, speed


def stop_trajectory(v0, *, m, k, d1, g=G_CM_S2, f0=0.0, n_points=100, ode_fallback=True):
    """Depth and speed at ``n_points`` times evenly spaced from contact to the stop.

    The cheap trajectory of a projectile that stops: the exact v(depth) of
    Eq. 2 and ``t(depth) = int ds / v`` by quadrature instead of the ODE
    (about 20x less work than :func:`impact_trajectory`); the same answers
    to ~1e-9 of the final depth.

    Parameters
    ----------
    v0, m, k, d1, g, f0 : float
        As in :func:`fitting.final_depth` (cm/s, g, g/s^2, cm, cm/s^2, dyn);
        scalars (one parameter set).
    n_points : int
        Number of samples, >= 2: ``t_s = linspace(0, t_stop, n_points)``.
    ode_fallback : bool
        Where the quadratures do not hold, integrate the ODE (True) or raise
        SolverBudgetExceeded (False): without it the cost is bounded by a
        few fixed-size quadratures (~1 ms), which a service may compute
        inline and leave the rest to a worker.

    Returns
    -------
    t_s : (n_points,) ndarray, s
        Times since contact; ``t_s[-1]`` is :func:`time_to_stop`.
    depth_cm : (n_points,) ndarray, cm
        Depth; the last sample is the final depth (Eq. 3).
    speed_cm_s : (n_points,) ndarray, cm/s
        Downward speed; 0 at the stop.

    Raises
    ------
    ValueError
        If the projectile never stops (infinite final depth: use
        :func:`impact_trajectory`), `n_points` < 2, a parameter is not a
        scalar, and the argument errors of :func:`fitting.final_depth`.
    SolverBudgetExceeded
        As :func:`time_to_stop`; with ``ode_fallback=False``, where the
        quadratures do not hold.

    Notes
    -----
    With ``s = d sin^2(theta/2)`` (``d`` the final depth) the time
    ``t(theta) = int_0^theta d sin(theta') / (2 u(s(theta'))) dtheta'`` has
    a smooth integrand even at the stop's ``u ~ sqrt(d - s)`` (as in
    :func:`time_to_stop`). It is summed over 128 panels of 4-node
    Gauss-Legendre rules; each requested time is found in its panel by
    interpolation and Newton steps on the same rule, to 1e-10 of the stop
    time, and then ``depth = s(theta)`` and ``speed = u(depth)`` (Eq. 2).
    Where that check fails (parameters for which the quadrature does not
    converge), the ODE of :func:`impact_trajectory` answers instead.

    Examples
    --------
    >>> t, depth, speed = stop_trajectory(150.0, m=60.0, k=5.0e5, d1=4.0, n_points=5)
    >>> ode_depth, ode_speed = impact_trajectory(t, 150.0, m=60.0, k=5.0e5, d1=4.0)
    >>> bool(np.allclose(depth, ode_depth, rtol=0, atol=1e-9 * depth[-1]))
    True
    """
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 2:
        raise ValueError(f"`n_points` must be an integer >= 2, got {n_points!r}")
    arrays = force_law_params(v0, m, k, d1, g, f0)
    if arrays[0].shape != ():
        raise ValueError(f"stop_trajectory takes one parameter set (scalars), got shape "
                         f"{arrays[0].shape}")
    v, kappa, c, grav = (float(a) for a in arrays)
    params = tuple(np.array([x]) for x in (v, kappa, c, grav))
    stop = float(_depth_core(*params)[0])
    if not math.isfinite(stop):
        raise ValueError("the projectile never stops (infinite final depth); "
                         "use impact_trajectory over a chosen time span")
    n = int(n_points)
    if stop == 0.0:
        return np.zeros(n), np.zeros(n), np.zeros(n)
    _check_stiffness(stop, c)
    if n == 2:  # contact and stop: the stop time alone
        t_stop = _stop_time(v, kappa, c, grav, stop, ode_fallback=ode_fallback)
        return np.array([0.0, t_stop]), np.array([0.0, stop]), np.array([v, 0.0])
    clock = _stop_clock(stop, (v, kappa, c, grav))
    solved = None if clock is None else _invert_clock(n, stop, (v, kappa, c, grav), clock)
    if solved is None:  # the clock's series does not hold: Gauss-Legendre panels
        solved = _theta_of_time(n, stop, (v, kappa, c, grav),
                                None if clock is None else clock.t_stop)
    if solved is None and not ode_fallback:
        raise SolverBudgetExceeded(_NO_QUADRATURE)
    if solved is None:  # the quadrature does not hold here: time_to_stop and the ODE answer
        d1_cm = 1.0 / c if c > 0 else math.inf
        t_s = np.linspace(0.0, float(time_to_stop(v, m=1.0, k=kappa, d1=d1_cm, g=grav)), n)
        depth, speed = impact_trajectory(t_s, v, m=1.0, k=kappa, d1=d1_cm, g=grav)
        depth, speed = np.array(depth, dtype=float), np.array(speed, dtype=float)
    else:
        t_s, theta, inner_speed = solved
        depth, speed = np.empty(n), np.empty(n)
        depth[1:-1] = stop * np.sin(0.5 * theta) ** 2
        speed[1:-1] = inner_speed
    depth[0], speed[0] = 0.0, v
    depth[-1], speed[-1] = stop, 0.0
    return t_s, depth, speed
