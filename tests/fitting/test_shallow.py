"""Shallow penetration (drag on the immersed part): an independent ODE solution and the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fitting import (
    final_depth, immersed_fraction, impact_trajectory, shallow_impact, shallow_impact_trajectory,
)

WOOD = dict(m=8.15, k=2.08e4, d1=0.934)  # the wood ball into glass beads (Dp = 2.54 cm)
DP = 2.54


def _reference(t_s, v0, *, m, k, d1, diameter_cm, shape, g=980.0):
    """Eq. 1 with phi(s) written out afresh, one solve_ivp over the whole motion (rtol 1e-12)."""
    def phi(s):
        x = min(s / diameter_cm, 0.5)
        return 4 * x * (1 - x) if shape == "sphere" else 2 * math.sqrt(max(x * (1 - x), 0.0))

    def rhs(_t, y):
        s, u = y
        return (u, g - phi(s) * (u * u / d1 + k / m * s))

    def stop(_t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0.0, float(t_s[-1])), (0.0, v0), method="DOP853", rtol=1e-12, atol=1e-14,
                    dense_output=True, events=stop, max_step=1e-4)
    t_end = sol.t_events[0][0] if sol.t_events[0].size else math.inf
    depth = np.where(t_s < t_end, sol.sol(np.minimum(t_s, sol.t[-1]))[0], sol.y_events[0][0][0]
                     if sol.t_events[0].size else np.nan)
    return depth


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
@pytest.mark.parametrize("v0", [0.0, 30.0, 80.0, 300.0])
def test_matches_an_independent_ode_solution(shape, v0):
    t = np.linspace(0.0, 0.08, 161)
    depth, speed = shallow_impact_trajectory(t, v0, **WOOD, diameter_cm=DP, shape=shape)
    expected = _reference(t, v0, **WOOD, diameter_cm=DP, shape=shape)
    np.testing.assert_allclose(depth, expected, rtol=1e-8, atol=1e-9)
    summary = shallow_impact(v0, **WOOD, diameter_cm=DP, shape=shape)
    assert depth[-1] == pytest.approx(summary.final_depth_cm, rel=1e-9)
    assert speed[-1] == 0.0 and summary.t_stop_s < t[-1]


def test_vanishing_diameter_is_the_constant_coefficient_solution():
    t = np.linspace(0.0, 0.04, 81)
    for v0 in (0.0, 80.0, 300.0):
        shallow = shallow_impact_trajectory(t, v0, **WOOD, diameter_cm=1e-10)
        exact = impact_trajectory(t, v0, **WOOD)
        np.testing.assert_allclose(shallow[0], exact[0], rtol=1e-8, atol=1e-9)
        np.testing.assert_allclose(shallow[1], exact[1], rtol=1e-7, atol=1e-6)
        assert shallow_impact(v0, **WOOD, diameter_cm=1e-10).final_depth_cm == pytest.approx(
            float(final_depth(v0, **WOOD)), rel=1e-8)


def test_flat_face_is_the_constant_coefficient_solution():
    t = np.linspace(0.0, 0.04, 41)
    shallow = shallow_impact_trajectory(t, 150.0, **WOOD, diameter_cm=DP, shape="flat")
    exact = impact_trajectory(t, 150.0, **WOOD)
    np.testing.assert_allclose(shallow, exact, rtol=1e-12, atol=1e-12)


def test_deep_drops_converge_to_the_constant_coefficient_law():
    """Less drag before full immersion only shifts the depth by a bounded amount (< Dp/2)."""
    speeds = [50.0, 200.0, 800.0, 3200.0, 12800.0]
    dense = dict(m=70.5, k=6.1e4, d1=8.08)  # the steel ball, whose depth grows far past Dp
    gaps = []
    for v0 in speeds:
        deep = float(final_depth(v0, **dense))
        shallow = shallow_impact(v0, **dense, diameter_cm=DP).final_depth_cm
        assert 0.0 < shallow - deep < DP / 2
        gaps.append((shallow - deep) / deep)
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
    assert gaps[-1] < 0.5 * gaps[0]  # the shift saturates (~Dp/7 here) while the depth grows like ln v0


def test_immersed_fraction_known_values():
    depth = np.array([0.0, 0.25, 0.5, 2.0])
    np.testing.assert_allclose(immersed_fraction(depth, diameter_cm=1.0), [0.0, 0.75, 1.0, 1.0])
    np.testing.assert_allclose(immersed_fraction(depth, diameter_cm=1.0, shape="cylinder"),
                               [0.0, math.sqrt(0.75), 1.0, 1.0])
    np.testing.assert_array_equal(immersed_fraction(depth, diameter_cm=1.0, shape="flat"), 1.0)


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(shape="cone"), "`shape` must be one of"),
    (dict(diameter_cm=0.0), "`diameter_cm` must be > 0"),
    (dict(v0=np.array([1.0, 2.0])), "must be scalars"),
    (dict(k=-1.0), "`k` must be >= 0"),
])
def test_bad_input(kwargs, match):
    args = {**WOOD, "v0": 80.0, "diameter_cm": DP, **kwargs}
    v0 = args.pop("v0")
    with pytest.raises(ValueError, match=match):
        shallow_impact_trajectory(np.array([0.0, 0.01]), v0, **args)
