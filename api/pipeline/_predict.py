"""Depth, v(depth) and trajectory predictions from the force law (paper Eq. 1-3)."""

from __future__ import annotations

import math

import numpy as np

import fitting
from api.core import InvalidInput, json_safe


def _solver_guard(compute):
    """Run a prediction; a numerical failure of the solver becomes InvalidInput (422)."""

    def guarded(*args, **kwargs):
        try:
            return compute(*args, **kwargs)
        except ArithmeticError as error:
            raise InvalidInput(
                f"no numerical answer for these parameters ({type(error).__name__}: {error})"
            ) from None

    guarded.__doc__, guarded.__name__ = compute.__doc__, compute.__name__
    return guarded


@_solver_guard
def predict_from_parameters(*, mass_g: float, k_g_s2: float, d1_cm: float | None,
                            v0_cm_s: float, f0_dyn: float = 0.0, g_cm_s2: float = fitting.G_CM_S2,
                            n_points: int = 100, depth_cm: list[float] | None = None) -> dict:
    """Final depth, stop time, v(depth) at ``depth_cm`` and the trajectory z(t), v(t).

    ``d1_cm=None`` means no inertial drag (d1 = inf).
    """
    d1 = math.inf if d1_cm is None else float(d1_cm)
    law = {"m": mass_g, "k": k_g_s2, "d1": d1, "g": g_cm_s2, "f0": f0_dyn}
    depth = float(np.asarray(fitting.final_depth(v0_cm_s, **law)))
    t_stop = float(fitting.time_to_stop(v0_cm_s, **law)) if math.isfinite(depth) else math.inf
    t_stop = t_stop if math.isfinite(t_stop) else None
    t_end = t_stop if t_stop is not None else 1.0
    t_s = np.linspace(0.0, t_end, int(n_points))
    traj_depth, traj_speed = fitting.impact_trajectory(t_s, v0_cm_s, **law)
    speeds = []
    if depth_cm:
        speeds = fitting.speed_at_depth(np.asarray(depth_cm, dtype=float), v0_cm_s, **law)
    return json_safe({
        "mass_g": mass_g, "k_g_s2": k_g_s2, "d1_cm": d1_cm, "v0_cm_s": v0_cm_s, "f0_dyn": f0_dyn,
        "g_cm_s2": g_cm_s2, "depth_cm": depth, "stop_time_s": t_stop,
        "trajectory": {"t_s": t_s, "depth_cm": np.asarray(traj_depth),
                       "speed_cm_s": np.asarray(traj_speed)},
        "speed_at_depth": {"depth_cm": list(depth_cm or []),
                           "speed_cm_s": np.atleast_1d(np.asarray(speeds, dtype=float))},
    })


@_solver_guard
def predict_from_materials(projectile, medium, *, free_fall_cm: float | None,
                           total_drop_cm: float | None, g_cm_s2: float = fitting.G_CM_S2,
                           n_points: int = 100, depth_cm: list[float] | None = None) -> dict:
    """Scaling-law (k, d1), then the exact solution, for a drop height (one of the two)."""
    k, d1 = fitting.predict_drag(projectile, medium, g=g_cm_s2)
    depth = float(np.asarray(fitting.predict_depth(
        projectile, medium, free_fall_cm=free_fall_cm, total_drop_cm=total_drop_cm, g=g_cm_s2)))
    h = float(free_fall_cm) if free_fall_cm is not None else float(total_drop_cm) - depth
    v0 = math.sqrt(2.0 * g_cm_s2 * max(h, 0.0))
    out = predict_from_parameters(mass_g=projectile.mass_g, k_g_s2=float(k), d1_cm=float(d1),
                                  v0_cm_s=v0, g_cm_s2=g_cm_s2, n_points=n_points,
                                  depth_cm=depth_cm)
    out["depth_cm"] = json_safe(depth)
    out["free_fall_cm"] = h
    out["total_drop_cm"] = json_safe(h + depth)
    out["empirical_depth_cm"] = json_safe(float(np.asarray(
        fitting.empirical_depth(projectile, medium, h + depth))))
    return out
