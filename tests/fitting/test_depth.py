"""Final depth and speed versus depth against the frozen 50-digit mpmath table.

The table is tests/fitting/data/force_law_reference.json, made by
tests/fitting/make_reference.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import fitting
from fitting import final_depth, speed_at_depth
from tests.fitting.make_reference import branch_point_cases, grid_cases, material_cases


SECTIONS = ("grid", "materials", "branch")


@pytest.fixture(scope="module")
def table(reference_table):
    """Reference rows ``((v0, m, k, d1, f0), depth, [(s, speed)])`` of the frozen table."""
    return [((p["v0"], p["m"], p["k"], p["d1"], p["f0"]), depth, speeds)
            for section in SECTIONS for p, depth, speeds in reference_table[section]]


def test_table_holds_the_generator_cases(table):
    """The data file was made from make_reference.py's current case lists (regenerate if not)."""
    cases = grid_cases() + material_cases() + branch_point_cases()
    assert [row[0] for row in table] == [tuple(float(x) for x in case) for case in cases]


def test_depth_matches_mpmath_everywhere(table):
    params = np.array([row[0] for row in table])
    expected = np.array([row[1] for row in table])
    got = final_depth(params[:, 0], m=params[:, 1], k=params[:, 2], d1=params[:, 3], f0=params[:, 4])
    special = ~np.isfinite(expected) | (expected == 0)
    np.testing.assert_array_equal(got[special], expected[special])
    rel = np.abs(got[~special] - expected[~special]) / expected[~special]
    assert rel.max() <= 1e-13


def test_speed_matches_mpmath_up_to_099_depth(table):
    worst = 0.0
    for (v0, m, k, d1, f0), _, speeds in table:
        for s, expected in speeds:
            got = speed_at_depth(s, v0, m=m, k=k, d1=d1, f0=f0)
            if expected == 0:
                assert got == 0
            else:
                worst = max(worst, abs(got - expected) / expected)
    assert worst <= 1e-12


def test_literal_lambertw_is_worse_somewhere(table):
    """The motivation: Eq. 3 with scipy's lambertw loses digits or gives NaN."""
    from scipy.special import lambertw

    bad = 0
    for (v0, m, k, d1, f0), expected, _ in table:
        if not (math.isfinite(expected) and expected > 0 and k > 0 and math.isfinite(d1)):
            continue
        G = 980.0 - f0 / m
        with np.errstate(all="ignore"):
            b = 2 * m * G / (k * d1)
            arg = (2 * m * v0**2 - 2 * m * G * d1 - k * d1**2) / (k * d1**2 * np.exp(1 + b))
            literal = d1 / 2 * (1 + b + lambertw(arg, 0).real)
        if not (abs(literal - expected) <= 1e-13 * expected):
            bad += 1
    assert bad > 10


@pytest.mark.parametrize(
    ("v0", "m", "k", "d1", "f0"),
    [(0.0, 70.0, 6e4, 8.0, 0.0), (250.0, 70.0, 6e4, 8.0, 0.0), (300.0, 4.4, 1.5e4, 0.5, 0.0),
     (100.0, 10.0, 2e4, math.inf, 0.0), (100.0, 10.0, 0.0, 3.0, 1.2e4), (5.0, 20.0, 1e9, 1e-3, 100.0)],
)
def test_against_solve_ivp(v0, m, k, d1, f0):
    """Integrate Eq. 1 in depth-time at rtol 1e-12; compare depth and speed."""
    kappa, c, grav = k / m, 1 / d1, 980.0 - f0 / m

    def rhs(_t, y):
        return (y[1], grav - c * y[1] ** 2 - kappa * y[0])

    def stop(_t, y):
        return y[1]

    stop.terminal, stop.direction = True, -1
    sol = solve_ivp(rhs, (0, 100.0), (0.0, v0), method="DOP853", rtol=1e-13, atol=1e-15,
                    events=stop, dense_output=True)
    expected = sol.y_events[0][0][0]
    assert final_depth(v0, m=m, k=k, d1=d1, f0=f0) == pytest.approx(expected, rel=1e-11)
    t = np.linspace(0, sol.t_events[0][0], 50)[1:-1]
    s, u = sol.sol(t)
    np.testing.assert_allclose(speed_at_depth(s, v0, m=m, k=k, d1=d1, f0=f0), u, rtol=1e-9, atol=1e-9 * v0)


def test_defining_equation_holds():
    """Eq. 3 solves v^2(d) = 0 of Eq. 2 (substituted back, to 1e-10 relative)."""
    v0 = np.array([0.0, 30.0, 200.0, 400.0])
    m, k, d1 = 70.0, 6e4, 8.0
    d = final_depth(v0, m=m, k=k, d1=d1)
    G, x = 980.0, 2 * d / d1
    w = v0**2 * np.exp(-x) - k * d1 * d / m + (G * d1 + k * d1**2 / (2 * m)) * (1 - np.exp(-x))
    scale = v0**2 + G * d1 + k * d1**2 / m
    assert np.all(np.abs(w) <= 1e-12 * scale)
    assert np.all(d > 0)


def test_harmonic_limit_and_no_spring_limits():
    m, k, G = 10.0, 2e4, 980.0
    expected = (G + math.sqrt(G**2 + k * 100.0**2 / m)) * m / k
    assert final_depth(100.0, m=m, k=k, d1=math.inf) == pytest.approx(expected, rel=1e-15)
    assert final_depth(100.0, m=m, k=k, d1=1e12) == pytest.approx(expected, rel=1e-10)
    assert final_depth(100.0, m=m, k=0.0, d1=5.0) == math.inf
    assert final_depth(100.0, m=m, k=0.0, d1=5.0, f0=m * G) == math.inf
    assert final_depth(100.0, m=m, k=0.0, d1=math.inf, f0=2 * m * G) == pytest.approx(100.0**2 / (2 * G))
    assert final_depth(0.0, m=m, k=k, d1=5.0, f0=m * G) == 0.0
    assert final_depth(0.0, m=m, k=k, d1=5.0, f0=2 * m * G) == 0.0


def test_broadcasting_and_scalar_return():
    out = final_depth(np.array([[0.0], [100.0]]), m=10.0, k=np.array([1e4, 2e4, 3e4]), d1=5.0)
    assert out.shape == (2, 3)
    assert np.all(np.diff(out, axis=1) < 0)
    assert isinstance(final_depth(1.0, m=1.0, k=1e4, d1=1.0), float)
    speeds = speed_at_depth(np.linspace(0, 10, 7), 100.0, m=10.0, k=2e4, d1=5.0)
    assert speeds.shape == (7,) and speeds[-1] == 0.0


@settings(max_examples=40)
@given(
    v0=st.floats(0, 1e3), dv=st.floats(1e-3, 1e3), m=st.floats(0.1, 1e3),
    k=st.floats(1.0, 1e7), d1=st.floats(1e-2, 1e4),
)
def test_depth_grows_with_impact_speed(v0, dv, m, k, d1):
    # strictly larger in exact arithmetic; equal only when below float resolution
    assert final_depth(v0 + dv, m=m, k=k, d1=d1) >= final_depth(v0, m=m, k=k, d1=d1)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(v0=-1.0, m=1.0, k=1.0, d1=1.0), "`v0` must be >= 0"),
        (dict(v0=1.0, m=-1.0, k=1.0, d1=1.0), "`m` must be > 0"),
        (dict(v0=1.0, m=1.0, k=-1.0, d1=1.0), "`k` must be >= 0"),
        (dict(v0=1.0, m=1.0, k=1.0, d1=0.0), "`d1` must be > 0"),
        (dict(v0=np.nan, m=1.0, k=1.0, d1=1.0), "`v0` must not contain NaN"),
        (dict(v0=1.0, m=1.0, k=1.0, d1=1.0, g=np.inf), "`g` must be finite"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        final_depth(kwargs.pop("v0"), **kwargs)


def test_bad_depth_and_shapes():
    with pytest.raises(ValueError, match="`depth` must be >= 0"):
        speed_at_depth(-1.0, 10.0, m=1.0, k=1.0, d1=1.0)
    with pytest.raises(ValueError, match="broadcast"):
        final_depth(np.ones(3), m=np.ones(2), k=1.0, d1=1.0)
    with pytest.raises(TypeError, match="`v0` must be a real number"):
        final_depth("fast", m=1.0, k=1.0, d1=1.0)
    assert fitting.NoRealDepth.__mro__[1] is ValueError
