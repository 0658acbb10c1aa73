"""Extreme-but-valid force-law inputs: no RuntimeWarning, sane answers, clear errors."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fitting import final_depth, impact_trajectory, speed_at_depth, time_to_stop
from tests.fitting.make_reference import EXTREMES, extreme_params

BASE = dict(m=60.0, k=5e5, d1=4.0)
STIFF = "`d1` must be >= 0.0001 x the depth scale"


@pytest.fixture(autouse=True)
def warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def test_trajectory_all_times_after_stop():
    depth, speed = impact_trajectory(np.array([5.0, 10.0]), 150.0, **BASE)
    np.testing.assert_array_equal(depth, final_depth(150.0, **BASE))
    np.testing.assert_array_equal(speed, 0.0)
    assert impact_trajectory(7.0, 150.0, **BASE) == (final_depth(150.0, **BASE), 0.0)


def test_subnormal_d1_is_rejected_by_name():
    for call in (lambda: final_depth(150.0, m=60.0, k=5e5, d1=5e-324),
                 lambda: impact_trajectory(np.array([0.0, 0.1]), 150.0, m=60.0, k=5e5, d1=5e-324)):
        with pytest.raises(ValueError, match=r"`d1` must be >= 5.563e-309 \(1/d1 finite\), got 5e-324"):
            call()


def test_stiff_trajectory_is_refused_with_the_rule():
    # quasi-static creep at sqrt(G d1): final depth m G/k, reached after ~1e147 s
    assert final_depth(150.0, m=60.0, k=5e5, d1=1e-300) == pytest.approx(60.0 * 980.0 / 5e5, rel=1e-14)
    with pytest.raises(ValueError, match=STIFF + r".*got 1e-300"):
        impact_trajectory(np.array([0.0, 0.1]), 150.0, m=60.0, k=5e5, d1=1e-300)
    with pytest.raises(ValueError, match=STIFF):
        time_to_stop(150.0, m=60.0, k=5e5, d1=1e-300)


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [("m", -1.0, "`m` must be > 0"), ("m", np.nan, "`m` must not contain NaN"),
     ("k", 1e300, "`k` / `m` must be finite"), ("f0", 1e300, "`f0` / `m` must be finite"),
     ("d1", np.nan, "`d1` must not contain NaN")],
)
def test_invalid_input_raises_not_warns(name, value, match):
    kwargs = dict(BASE, m=1e-300 if name in ("k", "f0") else BASE["m"])
    kwargs[name] = value
    for func in (final_depth, time_to_stop, lambda v0, **kw: speed_at_depth(0.1, v0, **kw)):
        with pytest.raises(ValueError, match=match):
            func(150.0, **kwargs)


@pytest.mark.parametrize("index", range(len(EXTREMES)), ids=[str(e) for e in EXTREMES])
def test_extremes_are_warning_free_and_right(index, reference_table):
    extra = EXTREMES[index]
    params = {**BASE, "v0": 150.0, **extra}
    v0 = params.pop("v0")
    depth = final_depth(v0, **params)
    # the table's row (at d1 = 1e300 evaluated as inf: the harmonic limit is exact there;
    # None where the 50-digit Lambert W itself is inaccurate)
    reference, expected, _ = reference_table["extremes"][index]
    assert reference == extreme_params(extra)
    if expected is not None:
        assert depth == expected or depth == pytest.approx(expected, rel=1e-12)
    speeds = speed_at_depth(np.array([0.0, 0.5 * depth, depth]) if math.isfinite(depth) else
                            np.array([0.0, 1.0]), v0, **params)
    assert speeds[0] == pytest.approx(v0, rel=1e-15) and np.all(np.isfinite(speeds)) and np.all(speeds >= 0)
    if v0 > 1e10:  # correct too, but the 1/(c t) decay over 140 decades of time takes a minute
        return
    try:
        t_stop = time_to_stop(v0, **params)
        t = np.array([0.0, 1e-3, 1.0]) if not math.isfinite(t_stop) else np.array([0.0, 0.5, 2.0]) * t_stop
        d_t, u_t = impact_trajectory(t, v0, **params)
    except ValueError as exc:
        assert STIFF in str(exc)
        return
    assert np.all(np.isfinite(d_t)) and np.all(np.diff(d_t) >= 0) and np.all(u_t >= 0)
    if math.isfinite(t_stop):
        assert d_t[-1] == depth and u_t[-1] == 0.0


def _log_floats(lo, hi):
    return st.floats(lo, hi).map(lambda e: 10.0**e)


@settings(max_examples=80)
@given(
    v0=st.one_of(st.just(0.0), _log_floats(-300, 150)), m=_log_floats(-300, 300),
    k=st.one_of(st.just(0.0), _log_floats(-300, 300)), d1=st.one_of(st.just(math.inf), _log_floats(-300, 300)),
    g=st.one_of(_log_floats(-300, 4), _log_floats(-300, 4).map(lambda x: -x)), f0_frac=st.floats(0.0, 2.0),
)
def test_depth_sweep_warning_free_and_sane(v0, m, k, d1, g, f0_frac):
    f0 = f0_frac * m * abs(g)
    kwargs = dict(m=m, k=k, d1=d1, g=g, f0=f0)
    if not math.isfinite(k / m):
        with pytest.raises(ValueError, match="`k` / `m` must be finite"):
            final_depth(v0, **kwargs)
        return
    depth = final_depth(v0, **kwargs)
    assert depth >= 0 and not math.isnan(depth)
    assert final_depth(1.5 * v0 + 1e-300, **kwargs) >= depth * (1 - 1e-12)
    kappa, grav = k / m, g - f0 / m
    never_stops = kappa == 0 and grav >= 0 and not (v0 == 0 and grav == 0)
    if never_stops:
        assert depth == math.inf
    else:
        # the harmonic depth (no inertial drag) bounds the depth from above
        root = math.hypot(grav, math.sqrt(kappa) * v0)
        if kappa > 0 and grav > 0:
            upper = (grav + root) / kappa
        elif v0 == 0:
            upper = 0.0
        else:  # (G + root)/kappa = v0^2/(root - G), cancellation-free for G <= 0
            upper = v0 / (root - grav) * v0 if kappa > 0 else v0 / (-2 * grav) * v0
        assert depth <= upper * (1 + 1e-12), (v0, m, k, d1, g, f0)
        if math.isfinite(upper):
            assert math.isfinite(depth)
    probe = np.array([0.0, 0.5, 0.99]) * depth if math.isfinite(depth) else np.array([0.0, 1.0])
    speeds = speed_at_depth(probe, v0, **kwargs)
    assert np.all(np.isfinite(speeds)) and np.all(speeds >= 0)
    assert speeds[0] == pytest.approx(v0, rel=1e-15)


@settings(max_examples=30)
@given(
    v0=st.one_of(st.just(0.0), _log_floats(-2, 5)), m=_log_floats(-2, 4),
    k=st.one_of(st.just(0.0), _log_floats(-2, 9)), d1=st.one_of(st.just(math.inf), _log_floats(-3, 6)),
    f0_frac=st.floats(0.0, 2.0),
)
def test_trajectory_sweep(v0, m, k, d1, f0_frac):
    kwargs = dict(m=m, k=k, d1=d1, f0=f0_frac * m * 980.0)
    depth = final_depth(v0, **kwargs)
    try:
        t_stop = time_to_stop(v0, **kwargs)
        t = np.linspace(0.0, 1.0, 9) * (2 * t_stop if math.isfinite(t_stop) and t_stop > 0 else 0.1)
        d_t, u_t = impact_trajectory(np.append(t, 3 * t[-1] + 1.0), v0, **kwargs)
    except ValueError as exc:
        assert STIFF in str(exc)
        return
    assert np.all(np.isfinite(d_t)) and np.all(np.isfinite(u_t))
    assert np.all(np.diff(d_t) >= 0) and np.all(u_t >= 0)
    assert d_t[0] == 0.0 and u_t[0] == v0
    if math.isfinite(depth):
        assert d_t[-1] == depth and u_t[-1] == 0.0
        assert np.all(d_t <= depth)


@pytest.mark.parametrize("kappa", [1e-300, 1e-310, 5e-324])
@pytest.mark.parametrize("v0", [0.0, 1e-200, 100.0, 1e200])
@pytest.mark.parametrize("g", [980.0, -980.0])
def test_a_subnormal_spring_without_drag_gives_the_harmonic_depth(kappa, v0, g):
    """k/m down to the smallest float, d1 = inf: (G + sqrt(G^2 + kappa v0^2)) / kappa, inf
    beyond the float range (the solver once failed there: 0 x inf in its branch choice)."""
    import mpmath

    with mpmath.workdps(50):
        kk, vv, gg = mpmath.mpf(kappa), mpmath.mpf(v0), mpmath.mpf(g)
        root = mpmath.sqrt(gg**2 + kk * vv**2)
        exact = (gg + root) / kk if gg > 0 else vv**2 / (root - gg)  # no cancellation for G < 0
    expected = float(exact) if exact < mpmath.mpf(1.7976931348623157e308) else math.inf
    depth = final_depth(v0, m=1.0, k=kappa, d1=math.inf, g=g)
    assert depth == pytest.approx(expected, rel=1e-13, abs=0.0) or depth == expected


@pytest.mark.parametrize("kappa", [1e-300, 1e-310, 5e-324])
@pytest.mark.parametrize("v0", [1e-200, 100.0, 1e200])
@pytest.mark.parametrize("d1", [1e-3, 10.0, 1e300])
def test_a_subnormal_spring_with_drag_is_bounded_by_the_harmonic_depth(kappa, v0, d1):
    """With drag the depth is at most the harmonic one and at least the braking-only one's
    lower bound: finite where that bound is, warning-free (autouse fixture)."""
    for g in (980.0, -980.0):
        depth = final_depth(v0, m=1.0, k=kappa, d1=d1, g=g)
        harmonic = final_depth(v0, m=1.0, k=kappa, d1=math.inf, g=g)
        assert 0.0 <= depth <= harmonic * (1 + 1e-12)
        if g < 0:  # gravity against the motion: drag and g alone stop it, the spring only helps
            braking = final_depth(v0, m=1.0, k=0.0, d1=d1, g=g)
            assert math.isfinite(depth) and depth <= braking * (1 + 1e-12)
        else:  # quasi-static end: the spring balances gravity at G/kappa
            assert depth >= 980.0 / kappa * (1 - 1e-12)


@pytest.mark.parametrize("v0", [1e100, 1e200, 1e300])
@pytest.mark.parametrize("d1", [1e-3, 10.0])
@pytest.mark.parametrize("fraction", [0.5, 0.9, 0.99, 0.999])
def test_a_huge_speed_far_into_its_drag_decay_keeps_its_speed(v0, d1, fraction):
    """k = 0, G < 0: v^2 = (v0^2 + |G| d1) e^(-2z/d1) - |G| d1 exactly; the speed there is
    ordinary even when e^(-2z/d1) underflows (it once came out 0 past ~0.9 of the depth)."""
    import mpmath

    depth = final_depth(v0, m=1.0, k=0.0, d1=d1, g=-980.0)
    z = fraction * depth
    with mpmath.workdps(60):
        brake = mpmath.mpf(980.0) * mpmath.mpf(d1)
        exact = mpmath.sqrt((mpmath.mpf(v0) ** 2 + brake) * mpmath.exp(-2 * mpmath.mpf(z) / mpmath.mpf(d1)) - brake)
    assert float(speed_at_depth(z, v0, m=1.0, k=0.0, d1=d1, g=-980.0)) == pytest.approx(float(exact), rel=1e-9)
