"""Depth, v(depth) and trajectory predictions from the force law (paper Eqs. 1-3, 9-12).

The one implementation behind ``impactlab predict`` and ``POST
/api/v1/predictions/*``: the same inputs give the same JSON, with units in
every key (``mass_g``, ``k_g_s2``, ``d1_cm``, ``v0_cm_s``, ``f0_dyn``,
``g_cm_s2``, ``depth_cm``, ``stop_time_s``). The final depth and v(depth)
are closed forms (Eqs. 2-3); the stop time and the trajectory are computed
only when asked for (``n_points > 0``): for a projectile that stops, from
Eq. 2 and a Chebyshev series of t(depth) (``stop_trajectory``, ~0.5 ms of
CPU; the ODE took ~3.7 ms), else by the ODE over 1 s. ``quick=True`` never
integrates the ODE (:class:`NeedsSolver` instead), which bounds its cost to
a few ms: the server computes those inline and the rest in worker threads
under a time budget (api/http/routes/predictions.py).
"""

from __future__ import annotations

import functools
import math

import numpy as np

import fitting
from api.core import InvalidInput, json_flagged, json_safe

MOTION_CACHE_SIZE = 1024
"""Parameter sets whose depth, stop time and trajectory are kept (LRU)."""


def _solver_guard(compute):
    """Run a prediction; an arithmetic failure of the solver becomes InvalidInput (422)."""

    def guarded(*args, **kwargs):
        try:
            return compute(*args, **kwargs)
        except ArithmeticError as error:
            raise InvalidInput(
                f"no numerical answer for these parameters ({type(error).__name__}: {error})"
            ) from None

    guarded.__doc__, guarded.__name__ = compute.__doc__, compute.__name__
    return guarded


class NeedsSolver(Exception):
    """A quick prediction (``quick=True``) that needs the ODE: compute it where that may take
    seconds (a worker thread with a time budget), not inline."""


@functools.lru_cache(maxsize=MOTION_CACHE_SIZE)
def _motion(v0: float, m: float, k: float, d1: float, g: float, f0: float, n_points: int,
            quick: bool = False):
    """Final depth, stop time and trajectory (JSON-safe lists) of one parameter set, cached.

    Pure in its arguments, so repeated predictions (a page's sliders, a
    benchmark) are a dictionary look-up; an error is not cached. ``quick``
    raises :class:`NeedsSolver` rather than integrate the ODE.
    """
    law = {"m": m, "k": k, "d1": d1, "g": g, "f0": f0}
    trajectory = {"t_s": [], "depth_cm": [], "speed_cm_s": []}
    t_stop = None  # not asked for (n_points = 0); inf for a projectile that never stops
    if n_points >= 2:
        # contact to rest from Eq. 2 and its Chebyshev clock t(depth) (not the ODE); its last
        # sample is the final depth of Eq. 3, so that is not solved twice
        try:
            t_s, traj_depth, traj_speed = fitting.stop_trajectory(
                v0, **law, n_points=n_points, ode_fallback=not quick)
        except fitting.SolverBudgetExceeded:
            if quick:
                raise NeedsSolver from None
            raise
        except ValueError:
            if math.isfinite(float(np.asarray(fitting.final_depth(v0, **law)))):
                raise
        else:
            trajectory = {"t_s": t_s, "depth_cm": traj_depth, "speed_cm_s": traj_speed}
            return float(traj_depth[-1]), float(t_s[-1]), json_safe(trajectory)
    depth = float(np.asarray(fitting.final_depth(v0, **law)))
    stops = math.isfinite(depth)
    if n_points and quick:
        raise NeedsSolver  # a projectile that never stops is followed by the ODE
    if n_points:
        # one sample (the contact), or a projectile that never stops, followed for 1 s
        t_stop = float(fitting.time_to_stop(v0, **law)) if stops else math.inf
        t_s = np.linspace(0.0, t_stop if stops else 1.0, n_points)
        traj_depth, traj_speed = fitting.impact_trajectory(t_s, v0, **law)
        trajectory = {"t_s": t_s, "depth_cm": np.array(traj_depth, dtype=float),
                      "speed_cm_s": np.array(traj_speed, dtype=float)}
    return depth, t_stop, json_safe(trajectory)


@_solver_guard
def predict_from_parameters(*, mass_g: float, k_g_s2: float, d1_cm: float | None,
                            v0_cm_s: float, f0_dyn: float = 0.0,
                            g_cm_s2: float = fitting.G_CM_S2, n_points: int = 100,
                            depth_cm: list[float] | None = None,
                            n_depths: int = 0, quick: bool = False) -> dict:
    """Final depth, stop time, v(depth) and the trajectory z(t), v(t) after contact.

    Parameters
    ----------
    mass_g, k_g_s2, d1_cm, v0_cm_s, f0_dyn, g_cm_s2 : float
        Force-law parameters [g, g/s^2, cm, cm/s, dyn, cm/s^2];
        ``d1_cm=None`` means no inertial drag (d1 = inf).
    n_points : int
        Trajectory samples from contact to rest, or over 1 s when it never
        stops (0: no trajectory and no stop time, which need the ODE solver).
    depth_cm : list of float, cm
        Depths at which to give the speed (Eq. 2).
    n_depths : int
        Alternatively, that many depths evenly from the surface to the
        final depth (``impactlab predict --profile N``).
    quick : bool
        Answer only from the closed forms and fixed-size quadratures (at
        most a few ms, fit to compute inline in a server's event loop):
        raise :class:`NeedsSolver` where the answer needs the ODE.

    Returns
    -------
    dict
        JSON-safe: the inputs, ``depth_cm`` (None: it never stops),
        ``stop_time_s``, ``trajectory`` {t_s, depth_cm, speed_cm_s} and
        ``speed_at_depth`` {depth_cm, speed_cm_s}.
    """
    d1 = math.inf if d1_cm is None else float(d1_cm)
    depth, t_stop, trajectory = _motion(float(v0_cm_s), float(mass_g), float(k_g_s2), d1,
                                        float(g_cm_s2), float(f0_dyn), int(n_points),
                                        bool(quick))
    trajectory = {key: list(values) for key, values in trajectory.items()}  # callers' copies
    stops = math.isfinite(depth)
    law = {"m": mass_g, "k": k_g_s2, "d1": d1, "g": g_cm_s2, "f0": f0_dyn}
    if n_depths and not stops:
        raise InvalidInput("the projectile never stops (infinite depth): no speeds down to"
                           " the final depth")
    depths = list(depth_cm or [])
    if n_depths:
        depths = list(np.linspace(0.0, depth, int(n_depths)))
    speeds = (np.atleast_1d(fitting.speed_at_depth(np.asarray(depths, dtype=float),
                                                   v0_cm_s, **law))
              if depths else [])
    out = json_flagged({
        "mass_g": mass_g, "k_g_s2": k_g_s2, "d1_cm": d1, "v0_cm_s": v0_cm_s,
        "f0_dyn": f0_dyn, "g_cm_s2": g_cm_s2, "depth_cm": depth, "stop_time_s": t_stop,
        "trajectory": None,
        "speed_at_depth": {"depth_cm": np.asarray(depths, dtype=float) if depths else [],
                           "speed_cm_s": speeds},
        "free_fall_cm": None, "total_drop_cm": None, "empirical_depth_cm": None,
    })
    out["trajectory"] = trajectory  # JSON-safe already (cached), in its place
    return out


@_solver_guard
def predict_from_materials(projectile: fitting.Projectile, medium: fitting.Medium, *,
                           free_fall_cm: float | None, total_drop_cm: float | None = None,
                           g_cm_s2: float = fitting.G_CM_S2, n_points: int = 100,
                           depth_cm: list[float] | None = None, n_depths: int = 0,
                           quick: bool = False) -> dict:
    """Scaling-law (k, d1) (Eqs. 9-10), then :func:`predict_from_parameters`.

    One of ``free_fall_cm`` (h) and ``total_drop_cm`` (H = h + d) is given;
    the answer adds both heights and the empirical depth of Eq. 12 at that H;
    ``quick`` as there.
    """
    if (free_fall_cm is None) == (total_drop_cm is None):
        raise InvalidInput("give exactly one of `free_fall_cm` and `total_drop_cm`")
    k, d1 = fitting.predict_drag(projectile, medium, g=g_cm_s2)
    depth = float(np.asarray(fitting.predict_depth(
        projectile, medium, free_fall_cm=free_fall_cm, total_drop_cm=total_drop_cm, g=g_cm_s2)))
    h = float(free_fall_cm) if free_fall_cm is not None else float(total_drop_cm) - depth
    v0 = math.sqrt(2.0 * g_cm_s2 * max(h, 0.0))
    out = predict_from_parameters(mass_g=projectile.mass_g, k_g_s2=float(k), d1_cm=float(d1),
                                  v0_cm_s=v0, g_cm_s2=g_cm_s2, n_points=n_points,
                                  depth_cm=depth_cm, n_depths=n_depths, quick=quick)
    empirical = float(np.asarray(fitting.empirical_depth(projectile, medium, h + depth)))
    return json_flagged({**out, "depth_cm": depth, "free_fall_cm": h, "total_drop_cm": h + depth,
                         "empirical_depth_cm": empirical})
