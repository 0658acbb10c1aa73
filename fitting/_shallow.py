"""Shallow penetration: the drag acts on the immersed part of the projectile.

While the projectile is not yet fully immersed, paper Eq. 1's drag terms
(``m v^2/d1`` and ``k |z|``) scale with the immersed fraction ``phi(s)`` of
the projected area that the scaling laws (Eqs. 9-10, ``A ~ Dp^2``) refer to::

    m du/dt = m G - phi(s) (m u^2 / d1 + k s),      s = depth, u = speed,
    G = g - f0/m (f0, when given, acts in full from contact).

* sphere: the immersed cap's cross-section ``pi (Dp s - s^2)`` relative to
  ``pi Dp^2/4``: ``phi = 4 (s/Dp)(1 - s/Dp)`` up to ``s = Dp/2``;
* cylinder falling with its axis horizontal (the paper's cylinders): the
  immersed width (a chord) ``2 sqrt(s (Dp - s))`` relative to ``Dp``:
  ``phi = 2 sqrt((s/Dp)(1 - s/Dp))`` up to ``s = Dp/2``;
* "flat" (a flat end first): the full area from contact, ``phi = 1``: the
  constant-coefficient law.

Deeper than ``Dp/2`` the widest section is in the medium and ``phi = 1``:
the constant-coefficient law again, whose exact solution (Eqs. 2-3) applies
with the depth origin at ``Dp/2``: ``s = Dp/2 + x`` turns the spring term
into ``k x`` and the gravity into ``G - (k/m) Dp/2``. The paper (p. 2)
speculates that this regime, ``d < Dp/2`` for light projectiles at low
impact speed, is where its fitted k and d1 depend on the impact speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ._checks import check_nonnegative, check_positive
from ._constants import G_CM_S2
from ._depth import _depth_core, force_law_params
from ._errors import SolverBudgetExceeded
from ._trajectory import _one_trajectory, time_to_stop

__all__ = ["SHAPES", "immersed_fraction", "ShallowImpact", "shallow_impact",
           "shallow_impact_trajectory"]

SHAPES = ("sphere", "cylinder", "flat")
"""Projectile shapes of :func:`immersed_fraction` (cylinder: axis horizontal)."""
_MAX_RHS_EVALUATIONS = 100_000
_RTOL = 1e-12


def _check_shape(shape) -> str:
    if shape not in SHAPES:
        raise ValueError(f"`shape` must be one of {list(SHAPES)}, got {shape!r}")
    return shape


def immersed_fraction(depth_cm, *, diameter_cm, shape="sphere"):
    """Immersed fraction of the projected area at a depth below the surface.

    Parameters
    ----------
    depth_cm : float or ndarray, cm
        Depth of the projectile's lowest point below the surface, >= 0.
    diameter_cm : float, cm
        Projectile diameter Dp (> 0).
    shape : {"sphere", "cylinder", "flat"}
        "cylinder" falls with its axis horizontal (immersed width a chord);
        "flat" meets the surface with a flat face (full area from contact).

    Returns
    -------
    phi : float or ndarray
        In [0, 1]: ``4 x (1 - x)`` (sphere) or ``2 sqrt(x (1 - x))``
        (cylinder) with ``x = depth/Dp`` up to ``x = 1/2``, then 1.

    Examples
    --------
    >>> float(immersed_fraction(0.25, diameter_cm=1.0))  # pi (Dp s - s^2) / (pi Dp^2 / 4)
    0.75
    >>> float(immersed_fraction(0.5, diameter_cm=1.0, shape="cylinder"))
    1.0
    """
    depth = check_nonnegative(depth_cm, "depth_cm", allow_inf=True)
    diameter = float(check_positive(diameter_cm, "diameter_cm"))
    return _fraction(depth / diameter, _check_shape(shape))[()]


def _fraction(x, shape: str):
    """phi at depth/Dp ``x`` (array or float)."""
    x = np.minimum(np.asarray(x, dtype=float), 0.5)
    if shape == "flat":
        return np.ones_like(x)
    cap = x * (1.0 - x)
    return 4.0 * cap if shape == "sphere" else 2.0 * np.sqrt(np.maximum(cap, 0.0))


@dataclass(frozen=True)
class ShallowImpact:
    """The two phases of a shallow impact (one parameter set).

    Attributes
    ----------
    t_immersed_s : float, s
        Time from contact until the depth reaches Dp/2 (inf if it stops first).
    speed_immersed_cm_s : float, cm/s
        Speed at that moment (0 if it stopped first).
    immersion_depth_cm : float, cm
        Dp/2 (0 for "flat").
    t_stop_s : float, s
        Time the projectile stops (inf if never).
    final_depth_cm : float, cm
        Depth at rest (inf if never).
    """

    t_immersed_s: float
    speed_immersed_cm_s: float
    immersion_depth_cm: float
    t_stop_s: float
    final_depth_cm: float


def _cap_phase(v0: float, kappa: float, c: float, grav: float, length: float, shape: str,
               t_query: np.ndarray):
    """Integrate the immersed-fraction ODE from contact to depth ``length`` (= Dp/2) or the stop.

    Scaled like :func:`fitting._trajectory._one_trajectory` (``s = L x``,
    ``u = V y``, ``t = (L/V) tau``). Returns ``(depth, speed)`` at
    ``t_query`` (times inside the phase) and ``(t_end, u_end, stopped)``.
    """
    velocity = max(v0, math.sqrt(abs(grav)) * math.sqrt(length), math.sqrt(kappa) * length)
    time_unit = length / velocity
    accel = grav * time_unit / velocity
    drag = c * length
    spring = kappa * time_unit * time_unit
    calls = [0]

    def rhs(_t, state):
        calls[0] += 1
        if calls[0] > _MAX_RHS_EVALUATIONS:
            raise SolverBudgetExceeded(
                f"shallow_impact_trajectory's immersion phase needed more than "
                f"{_MAX_RHS_EVALUATIONS} evaluations (v0 {v0:.6g} cm/s, k/m {kappa:.6g} 1/s^2, "
                f"1/d1 {c:.6g} 1/cm, Dp/2 {length:.6g} cm)")
        x, y = state
        phi = float(_fraction(0.5 * x, shape))  # x = s/L = 2 s/Dp
        return (y, accel - phi * (drag * y * y + spring * x))

    def immersed(_t, state):
        return state[0] - 1.0

    def stopped(_t, state):
        return state[1]

    immersed.terminal = True
    immersed.direction = 1
    stopped.terminal = True
    stopped.direction = -1
    # the time to cross Dp/2 is at most a few L/V unless the projectile creeps; the
    # events end the integration, so the span only needs to be long enough
    span = 1e3 * (1.0 + drag + math.sqrt(spring) + 1.0 / max(math.sqrt(abs(accel)), 1e-150))
    solution = solve_ivp(rhs, (0.0, span), (0.0, v0 / velocity), method="DOP853", rtol=_RTOL,
                         atol=(1e-2 * _RTOL, 1e-2 * _RTOL), dense_output=True,
                         events=(immersed, stopped))
    if solution.t_events[0].size:
        tau_end, (x_end, y_end), was_stopped = solution.t_events[0][0], solution.y_events[0][0], False
    elif solution.t_events[1].size:
        tau_end, (x_end, y_end), was_stopped = solution.t_events[1][0], solution.y_events[1][0], True
    else:  # the span was too short: a projectile creeping toward Dp/2 forever
        raise SolverBudgetExceeded(
            f"shallow_impact_trajectory's immersion phase neither reached Dp/2 nor stopped within "
            f"{span * time_unit:.6g} s (v0 {v0:.6g} cm/s, k/m {kappa:.6g} 1/s^2, G {grav:.6g} cm/s^2)")
    inside = t_query < tau_end * time_unit
    depth = np.empty(int(inside.sum()))
    speed = np.empty_like(depth)
    if inside.any():
        states = solution.sol(t_query[inside] / time_unit)
        depth = np.clip(states[0] * length, 0.0, length)
        speed = np.maximum(states[1] * velocity, 0.0)
        speed[t_query[inside] == 0.0] = v0
    end_depth = min(float(x_end) * length, length)
    return (depth, speed, inside), (float(tau_end * time_unit), max(float(y_end) * velocity, 0.0),
                                    bool(was_stopped), end_depth)


def _solve(t_s: np.ndarray, v0: float, kappa: float, c: float, grav: float, diameter: float,
           shape: str):
    """Depth and speed at sorted ``t_s`` and the ShallowImpact summary."""
    depth = np.zeros_like(t_s)
    speed = np.zeros_like(t_s)
    length = 0.0 if shape == "flat" else 0.5 * diameter
    at_rest = v0 == 0.0 and grav <= 0.0
    if at_rest:
        return depth, speed, ShallowImpact(math.inf, 0.0, length, 0.0, 0.0)
    if length > 0.0:
        (d_cap, u_cap, inside), (t_end, u_end, was_stopped, s_end) = _cap_phase(
            v0, kappa, c, grav, length, shape, t_s)
        depth[inside], speed[inside] = d_cap, u_cap
        if was_stopped:
            depth[~inside] = s_end
            return depth, speed, ShallowImpact(math.inf, 0.0, length, t_end, s_end)
    else:
        inside = np.zeros(t_s.shape, dtype=bool)
        t_end, u_end = 0.0, v0
    # fully immersed: the constant law from s = Dp/2 with G' = G - kappa Dp/2
    grav_deep = grav - kappa * length
    stop = float(_depth_core(*(np.array([x]) for x in (u_end, kappa, c, grav_deep)))[0])
    later = ~inside
    if later.any():
        d_deep, u_deep = _one_trajectory(t_s[later] - t_end, u_end, kappa, c, grav_deep, check=True)
        depth[later], speed[later] = length + d_deep, u_deep
    if stop == 0.0:
        t_stop = t_end
    elif math.isfinite(stop):
        t_stop = t_end + float(time_to_stop(u_end, m=1.0, k=kappa, d1=1.0 / c if c > 0 else math.inf,
                                            g=grav_deep))
    else:
        t_stop = math.inf
    return depth, speed, ShallowImpact(t_end if length > 0 else 0.0, u_end, length, t_stop,
                                       length + stop)


def _check_inputs(v0, m, k, d1, g, f0, diameter_cm, shape):
    v0_a, kappa, c, grav = force_law_params(v0, m, k, d1, g, f0)
    if v0_a.size != 1:
        raise ValueError("`v0`, `m`, `k`, `d1`, `g` and `f0` must be scalars for the shallow law "
                         f"(one parameter set), got shape {v0_a.shape}")
    diameter = check_positive(diameter_cm, "diameter_cm")
    if diameter.size != 1:
        raise ValueError(f"`diameter_cm` must be a scalar, got shape {diameter.shape}")
    return (float(v0_a.flat[0]), float(kappa.flat[0]), float(c.flat[0]), float(grav.flat[0]),
            float(diameter.flat[0]), _check_shape(shape))


def shallow_impact(v0, *, m, k, d1, diameter_cm, shape="sphere", g=G_CM_S2, f0=0.0) -> ShallowImpact:
    """Stop time, final depth and immersion of a shallow-penetration impact.

    Parameters as in :func:`shallow_impact_trajectory`.

    Returns
    -------
    ShallowImpact

    Examples
    --------
    >>> from fitting import final_depth
    >>> deep = shallow_impact(400.0, m=70.5, k=6.1e4, d1=8.08, diameter_cm=1e-9)
    >>> bool(abs(deep.final_depth_cm - final_depth(400.0, m=70.5, k=6.1e4, d1=8.08)) < 1e-8)
    True
    """
    params = _check_inputs(v0, m, k, d1, g, f0, diameter_cm, shape)
    return _solve(np.zeros(1), *params)[2]


def shallow_impact_trajectory(t_s, v0, *, m, k, d1, diameter_cm, shape="sphere", g=G_CM_S2, f0=0.0):
    """Depth and speed at times since contact when the drag acts on the immersed part.

    Parameters
    ----------
    t_s : float or ndarray, s
        Times since contact, >= 0 (any order and shape).
    v0 : float, cm/s
        Impact speed (>= 0).
    m, k, d1, g, f0 : float
        As in :func:`fitting.impact_trajectory` (g, g/s^2, cm, cm/s^2, dyn);
        one parameter set (scalars).
    diameter_cm : float, cm
        Projectile diameter Dp.
    shape : {"sphere", "cylinder", "flat"}
        See :func:`immersed_fraction`.

    Returns
    -------
    depth_cm, speed_cm_s : float or ndarray
        Shaped like ``t_s``; the projectile rests at its final depth after
        the stop.

    Raises
    ------
    ValueError
        For the argument errors of :func:`fitting.impact_trajectory`, a
        non-scalar parameter, ``diameter_cm <= 0`` or an unknown shape.
    SolverBudgetExceeded
        When the immersion phase needs more than 100,000 evaluations.

    Notes
    -----
    ``m du/dt = m G - phi(s) (m u^2/d1 + k s)`` (module docstring; paper
    Eq. 1 with the drag on the immersed cross-section) integrated with DOP853
    at rtol 1e-12 until ``s = Dp/2`` or the stop; then the exact
    constant-coefficient solution with ``s = Dp/2 + x`` and
    ``G' = G - (k/m) Dp/2``. As ``Dp -> 0`` it is
    :func:`fitting.impact_trajectory`.

    Examples
    --------
    >>> from fitting import impact_trajectory
    >>> t = np.linspace(0.0, 0.05, 6)
    >>> shallow, _ = shallow_impact_trajectory(t, 80.0, m=8.15, k=2.08e4, d1=0.934, diameter_cm=2.54)
    >>> constant, _ = impact_trajectory(t, 80.0, m=8.15, k=2.08e4, d1=0.934)
    >>> bool(np.all(shallow >= constant))  # less drag while not yet immersed: deeper
    True
    """
    t_arr = check_nonnegative(t_s, "t_s")
    params = _check_inputs(v0, m, k, d1, g, f0, diameter_cm, shape)
    flat = t_arr.ravel()
    order = np.argsort(flat, kind="stable")
    depth_sorted, speed_sorted, _ = _solve(flat[order], *params)
    depth = np.empty_like(flat)
    speed = np.empty_like(flat)
    depth[order], speed[order] = depth_sorted, speed_sorted
    return depth.reshape(t_arr.shape)[()], speed.reshape(t_arr.shape)[()]
