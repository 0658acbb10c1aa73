"""final_depth where a net constant force opposes the motion far above the spring.

With G = g - f0/m < 0 and b = 2 G / (d1 kappa) -> -inf, Eq. 3's Lambert-W start
``1 + b + W`` cancels to nothing and Newton used to run out of its 60 steps
(7 of 20,000 random schema-valid parameter sets raised SolverBudgetExceeded).
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest

import fitting

# (v0, law) that raised "the damped depth solver (Eq. 3) did not converge in 60 Newton steps"
OPPOSED = [
    (202.2149232125146, dict(m=400.7123294808639, k=2.450027823884488e-10,
                             d1=0.008121882023850361, g=4.5336694220714944e-45,
                             f0=163828.0324832736)),
    (77867.62964451153, dict(m=2388.1626214478765, k=3.1234725190372784e-20,
                             d1=0.24505275192927245, g=2.238513279735393e-221,
                             f0=0.0043987045904116725)),
    (13.792705033786095, dict(m=4.201532232719947, k=2.3792870482886604e-18,
                              d1=0.20608285654525096, g=7.937085668578748e-163,
                              f0=0.028677843206739252)),
]


def _root_50_digits(v0, m, k, d1, g, f0) -> float:
    """Eq. 3's root in the uncancelled form (a + B) e^-x = x + B, x = 2 d / d1, at 50 digits."""
    with mpmath.workdps(50):
        kappa, c = mpmath.mpf(k) / m, 1 / mpmath.mpf(d1)
        grav = mpmath.mpf(g) - mpmath.mpf(f0) / m
        a = 2 * mpmath.mpf(v0) ** 2 * c * c / kappa
        big = -(1 + 2 * grav * c / kappa)
        log_sum = mpmath.log(a + big)  # the root of ln(a + B) - x - ln(x + B), well scaled
        x = mpmath.findroot(lambda x: log_sum - x - mpmath.log(x + big),
                            mpmath.log(1 + a / big))
        return float(x / (2 * c))


@pytest.mark.parametrize("v0, law", OPPOSED)
def test_opposed_motion_stops_at_eq3s_root(v0, law):
    depth = float(fitting.final_depth(v0, **law))
    assert depth == pytest.approx(_root_50_digits(v0, **law), rel=1e-12)
    # and it is a stop: no speed left there, some just before
    assert float(fitting.speed_at_depth(depth, v0, **law)) == 0.0
    assert float(fitting.speed_at_depth(depth * (1 - 1e-6), v0, **law)) > 0.0


def test_opposed_motion_has_an_answer_over_random_extremes():
    """Over 200 seeded draws with b < -50 (spring from 1e-40 to 1 g/s^2, constant force up
    to 1e12 dyn), every final depth is Eq. 3's root."""
    rng = np.random.default_rng(12)
    checked = 0
    while checked < 200:
        m = 10 ** rng.uniform(-6, 7)
        k, d1 = 10 ** rng.uniform(-40, 0), 10 ** rng.uniform(-3, 3)
        g, f0 = 10 ** rng.uniform(-300, 3), 10 ** rng.uniform(-3, 12)
        v0 = 10 ** rng.uniform(-3, 6)
        grav = g - f0 / m
        if not 2 * grav / (d1 * k / m) < -50 or not math.isfinite(grav):
            continue
        depth = float(fitting.final_depth(v0, m=m, k=k, d1=d1, g=g, f0=f0))
        assert depth == pytest.approx(_root_50_digits(v0, m, k, d1, g, f0), rel=1e-10)
        checked += 1
