"""stop_trajectory (Eq. 2 and a quadrature of dt = ds / v) against the ODE of impact_trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fitting
from fitting._trajectory import stop_trajectory

CASES = [  # (v0, m, k, d1, g, f0): the paper's range and its corners
    (150.0, 60.0, 5.0e5, 4.0, 980.0, 0.0),
    (300.0, 66.9, 1.0e5, 5.0, 980.0, 0.0),     # the benchmark's prediction
    (0.0, 60.0, 5.0e5, 4.0, 980.0, 0.0),       # dropped from rest at the surface
    (300.0, 10.0, 1.0e5, math.inf, 980.0, 0.0),  # no inertial drag
    (400.0, 60.0, 5.0e5, 0.05, 980.0, 1.0e4),  # strong inertial drag and friction
    (200.0, 28.0, 3.0e3, 2.0, 980.0, 0.0),     # soft medium: a long, slow stop
    (50.0, 5.0, 2.0e6, 1.0, 980.0, 0.0),       # stiff medium: a short stop
]


@pytest.mark.parametrize("v0, m, k, d1, g, f0", CASES)
def test_matches_the_ode_and_time_to_stop(v0, m, k, d1, g, f0):
    law = dict(m=m, k=k, d1=d1, g=g, f0=f0)
    t_s, depth, speed = stop_trajectory(v0, **law, n_points=101)
    final = float(fitting.final_depth(v0, **law))
    assert t_s[-1] == float(fitting.time_to_stop(v0, **law))
    np.testing.assert_array_equal(t_s, np.linspace(0.0, t_s[-1], 101))
    ode_depth, ode_speed = fitting.impact_trajectory(t_s, v0, **law)
    np.testing.assert_allclose(depth, ode_depth, rtol=0, atol=1e-9 * final)
    scale = max(v0, float(np.max(ode_speed)))
    np.testing.assert_allclose(speed, ode_speed, rtol=0, atol=1e-9 * scale)
    assert (depth[0], speed[0], depth[-1], speed[-1]) == (0.0, v0, final, 0.0)
    assert np.all(np.diff(depth) > 0)
    # the speed is Eq. 2's at each depth (substituted back)
    np.testing.assert_allclose(speed, fitting.speed_at_depth(depth, v0, **law), rtol=0,
                               atol=1e-9 * scale)


def test_falls_back_to_the_ode_where_the_quadrature_does_not_converge():
    # v0 tiny but not 0: the integrand changes over ~1e-6 of the range near the surface
    law = dict(m=60.0, k=5.0e5, d1=0.5)
    t_s, depth, speed = stop_trajectory(1e-3, **law, n_points=50)
    ode_depth, ode_speed = fitting.impact_trajectory(t_s, 1e-3, **law)
    np.testing.assert_allclose(depth[:-1], ode_depth[:-1], rtol=1e-12)
    assert depth[-1] == float(fitting.final_depth(1e-3, **law))


def test_at_rest_and_never_stopping():
    t_s, depth, speed = stop_trajectory(0.0, m=1.0, k=0.0, d1=1.0, g=980.0, f0=2000.0, n_points=3)
    assert (t_s.tolist(), depth.tolist(), speed.tolist()) == ([0.0] * 3, [0.0] * 3, [0.0] * 3)
    with pytest.raises(ValueError, match="never stops"):
        stop_trajectory(100.0, m=1.0, k=0.0, d1=10.0, n_points=10)


@pytest.mark.parametrize("n_points, match", [(1, "`n_points` must be an integer >= 2, got 1"),
                                             (2.5, "`n_points` must be an integer >= 2"),
                                             (True, "`n_points` must be an integer >= 2")])
def test_rejects_bad_n_points(n_points, match):
    with pytest.raises(ValueError, match=match):
        stop_trajectory(100.0, m=1.0, k=1e5, d1=1.0, n_points=n_points)


def test_rejects_arrays_and_bad_parameters():
    with pytest.raises(ValueError, match="one parameter set"):
        stop_trajectory(np.array([1.0, 2.0]), m=1.0, k=1e5, d1=1.0)
    with pytest.raises(ValueError, match="`m` must be"):
        stop_trajectory(100.0, m=-1.0, k=1e5, d1=1.0)


@pytest.mark.parametrize("v0, m, k, d1, g, f0", CASES)
def test_the_chebyshev_clock_answers_and_agrees_with_gauss_legendre(v0, m, k, d1, g, f0):
    """The paper's range is answered by the clock (no fallback), within 1e-10 of the 128-node
    Gauss-Legendre stop time."""
    from fitting._depth import _depth_core, force_law_params
    from fitting._trajectory import _stop_clock, _stop_time_quadrature

    params = tuple(float(a) for a in force_law_params(v0, m, k, d1, g, f0))
    stop = float(_depth_core(*(np.array([x]) for x in params))[0])
    clock = _stop_clock(stop, params)
    assert clock is not None
    legendre, converged = _stop_time_quadrature(*params, stop)
    assert converged and clock.t_stop == pytest.approx(legendre, rel=1e-10)
    assert clock.t_stop == float(fitting.time_to_stop(v0, m=m, k=k, d1=d1, g=g, f0=f0))


def test_panels_answer_when_the_clock_inversion_fails(monkeypatch):
    """Without the clock's inverse, Gauss-Legendre panels give the same samples (to 1e-9)
    at the same times (the clock's stop time)."""
    from fitting import _trajectory

    law = dict(m=66.9, k=1.0e5, d1=5.0)
    t_s, depth, speed = stop_trajectory(300.0, **law, n_points=40)
    monkeypatch.setattr(_trajectory, "_invert_clock", lambda *args: None)
    panel_t, panel_depth, panel_speed = stop_trajectory(300.0, **law, n_points=40)
    np.testing.assert_array_equal(panel_t, t_s)
    np.testing.assert_allclose(panel_depth, depth, rtol=0, atol=1e-9 * depth[-1])
    np.testing.assert_allclose(panel_speed, speed, rtol=0, atol=1e-9 * 300.0)
