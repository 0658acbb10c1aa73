"""Issue 12: every iterative routine is bounded; extreme materials raise by name or answer."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

import fitting
from fitting import (
    Medium, Projectile, SolverBudgetExceeded, empirical_depth, final_depth, impact_trajectory,
    predict_depth, predict_drag, speed_at_depth, time_to_stop,
)
from fitting import _depth, _trajectory

HANG = dict(m=1e-6, k=1e-300, d1=1e9, g=1e-300)  # the request that used to never return
STEEL = fitting.PROJECTILES["steel_ball_2p54cm"]


def _stop_time_by_quad(v0, **law):
    """t = int_0^d ds/u(s) with scipy's algebraic-weight quadrature (1/sqrt(d - s) at the stop)."""
    depth = float(final_depth(v0, **law))

    def regular(s):
        return math.sqrt(max(depth - s, 0.0)) / max(float(speed_at_depth(min(s, depth), v0, **law)), 1e-300)

    value, _ = quad(regular, 0.0, depth, weight="alg", wvar=(0.0, -0.5), epsabs=0.0, epsrel=1e-12,
                    limit=200)
    return value


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
def test_time_to_stop_of_the_hanging_request_answers():
    """8.67e145 s; scipy's adaptive quadrature (an independent rule) agrees to its 1e-6."""
    t_stop = float(time_to_stop(1e6, **HANG))
    assert 0 < t_stop < math.inf
    assert t_stop == pytest.approx(_stop_time_by_quad(1e6, **HANG), rel=1e-6)


@pytest.mark.parametrize(("v0", "law"), [
    (150.0, dict(m=60.0, k=5e5, d1=4.0)), (0.0, dict(m=2.0, k=2e4, d1=math.inf)),
    (300.0, dict(m=1.0, k=1e3, d1=0.3)), (400.0, dict(m=4.4, k=1.5e4, d1=0.5)),
    (50.0, dict(m=546.0, k=2.4e5, d1=15.7)),
])
def test_time_to_stop_quadrature_agrees_with_the_ode(v0, law):
    """The quadrature answer is the ODE's first zero of the speed (rtol 1e-9)."""
    t_stop = float(time_to_stop(v0, **law))
    kappa, c = law["k"] / law["m"], 1.0 / law["d1"]
    *_, t_ode = _trajectory._one_trajectory(np.array([0.0, 2.0 * t_stop]), v0, kappa, c, 980.0,
                                            with_stop=True)
    assert t_stop == pytest.approx(t_ode, rel=1e-9)


def test_ode_evaluation_budget_raises_by_name(monkeypatch):
    monkeypatch.setattr(_trajectory, "MAX_RHS_EVALUATIONS", 1000)
    with pytest.raises(SolverBudgetExceeded, match="more than 1000 evaluations up to t = 1e"):
        impact_trajectory(np.array([0.0, 1e100]), 1e6, **HANG)
    assert issubclass(SolverBudgetExceeded, RuntimeError)


def test_horizon_budget_raises_by_name(monkeypatch):
    """When the quadrature does not converge, the ODE horizon grows at most MAX_HORIZON_STEPS times."""
    monkeypatch.setattr(_trajectory, "_stop_clock", lambda *args: None)
    monkeypatch.setattr(_trajectory, "_stop_time_quadrature", lambda *args: (1e-9, False))
    monkeypatch.setattr(_trajectory, "MAX_HORIZON_STEPS", 2)
    with pytest.raises(SolverBudgetExceeded, match="after 2 horizon extensions"):
        time_to_stop(150.0, m=60.0, k=5e5, d1=4.0)
    monkeypatch.setattr(_trajectory, "MAX_HORIZON_STEPS", 12)  # 1e-9 * 1.25 * 4^12 s reaches the stop
    assert float(time_to_stop(150.0, m=60.0, k=5e5, d1=4.0)) == pytest.approx(0.01687439, rel=1e-6)


def test_newton_budget_raises_by_name():
    with pytest.raises(SolverBudgetExceeded, match="did not converge in 60 Newton steps"):
        _depth._check_newton(np.array([0]), np.array([1e-3]), np.array([1.0]), "the damped depth solver")
    _depth._check_newton(np.array([0]), np.array([1e-13]), np.array([1.0]), "rounding noise is accepted")


@pytest.mark.parametrize("diameter", [1e-320, 1e-160, 1e300])
@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
def test_projectile_with_degenerate_volume_is_refused_by_name(diameter, shape):
    length = 5.08 if shape == "cylinder" else None
    with pytest.raises(ValueError, match=r"`diameter_cm` must give a projectile volume in \[2.23e-308, inf\)"):
        Projectile("x", shape, 8.0, diameter, length)


def test_projectile_mass_underflow_is_refused_by_name():
    with pytest.raises(ValueError, match="`density_g_cm3` x volume must give a mass"):
        Projectile("x", "sphere", 1e-306, 0.01)


def test_medium_with_tiny_mu_answers():
    """mu = 1e-300 (repose angle 5.7e-299 deg): finite answers everywhere, no Overflow/ZeroDivision."""
    medium = Medium("slick", 1.45, math.degrees(math.atan(1e-300)), (0.3, 0.3))
    assert medium.mu == pytest.approx(1e-300, rel=1e-12)
    k, d1 = predict_drag(STEEL, medium)
    assert k == pytest.approx(12.0 * 1e-300 * (1.45 / STEEL.density_g_cm3) ** 0.5 * STEEL.mass_g * 980.0
                              / STEEL.effective_diameter_cm, rel=1e-12)
    assert d1 == pytest.approx(0.25 / 1e-300 * STEEL.density_g_cm3 / 1.45 * STEEL.effective_diameter_cm,
                               rel=1e-12)
    depth = float(predict_depth(STEEL, medium, free_fall_cm=10.0))
    assert depth == pytest.approx(float(final_depth(math.sqrt(2 * 980.0 * 10.0), m=STEEL.mass_g, k=k, d1=d1)))
    assert 0 < float(time_to_stop(300.0, m=STEEL.mass_g, k=k, d1=d1)) < math.inf
    assert float(empirical_depth(STEEL, medium, 10.0)) == pytest.approx(
        0.14 / medium.mu * math.sqrt(STEEL.density_g_cm3 / 1.45) * 2.54 ** (2 / 3) * 10 ** (1 / 3))


def test_scaling_laws_refuse_overflow_by_name():
    subnormal_mu = Medium("slicker", 1.45, 1e-320, (0.3, 0.3))  # mu ~ 1.7e-322: d1 overflows
    with pytest.raises(ValueError, match="the scaling laws give d1 = inf"):
        predict_drag(STEEL, subnormal_mu)
    with pytest.raises(ValueError, match="`projectile.density_g_cm3` / `medium.density_g_cm3` must be"):
        predict_drag(Projectile("p", "sphere", 1e-300, 2.54), Medium("dense", 1e300, 24.0, (0.3, 0.3)))
    with pytest.raises(ValueError, match="Eq. 12 overflows"):
        empirical_depth(Projectile("big", "sphere", 1.0, 1e100), subnormal_mu, 10.0)
    with pytest.raises(ValueError, match="`density_g_cm3` must be a finite number > 0"):
        Medium("void", math.inf, 24.0, (0.3, 0.3))
