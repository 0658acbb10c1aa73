"""fitting.time_budget (a per-thread deadline for the ODE) and stop_trajectory(ode_fallback=False)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import fitting

# schema-valid parameters for which the quadratures fail and the ODE needs seconds
EXTREME = dict(m=8.662122152478147e-05, k=2.0440986585429583e-175, d1=5069621.775075599,
               g=5.128515634712363e-181, f0=0.0)
EXTREME_V0 = 4002.3415698784456
STEEL = dict(m=66.9, k=1.0e5, d1=5.0)


def test_an_ode_past_the_budget_raises_naming_it():
    began = time.monotonic()
    with pytest.raises(fitting.SolverBudgetExceeded,
                       match=r"the force-law ODE ran past its time budget of 0\.2 s"):
        with fitting.time_budget(0.2):
            fitting.stop_trajectory(EXTREME_V0, **EXTREME, n_points=50)
    assert time.monotonic() - began < 5.0  # stopped near the deadline, not at 100,000 steps


def test_a_nested_budget_cannot_extend_the_outer_one_and_both_are_restored():
    with pytest.raises(fitting.SolverBudgetExceeded, match="time budget of 0.1 s"):
        with fitting.time_budget(0.1):
            with fitting.time_budget(60.0):
                fitting.stop_trajectory(EXTREME_V0, **EXTREME, n_points=50)
    with fitting.time_budget(60.0):
        with pytest.raises(fitting.SolverBudgetExceeded, match="time budget of 0.1 s"):
            with fitting.time_budget(0.1):
                fitting.stop_trajectory(EXTREME_V0, **EXTREME, n_points=50)
        # the outer budget is back: an ordinary answer is unaffected
        assert fitting.time_to_stop(300.0, **STEEL) > 0


def test_the_budget_is_the_setting_threads_own():
    answers = {}

    def other():
        answers["t"] = fitting.time_to_stop(300.0, **STEEL)

    with fitting.time_budget(1e-9):
        time.sleep(0.01)  # this thread's budget is spent; another thread has none
        worker = threading.Thread(target=other)
        worker.start()
        worker.join()
    assert answers["t"] == pytest.approx(fitting.time_to_stop(300.0, **STEEL), rel=1e-12)


@pytest.mark.parametrize("seconds", [0, -1.0, float("nan"), True, "5"])
def test_the_budget_must_be_a_positive_number(seconds):
    with pytest.raises(ValueError, match="`seconds` must be a positive number"):
        with fitting.time_budget(seconds):
            pass


@pytest.mark.parametrize("n_points", [2, 5, 100])
def test_without_the_ode_fallback_the_answer_is_the_same(n_points):
    for v0, law in ((300.0, STEEL), (EXTREME_V0, EXTREME)):
        try:
            quick = fitting.stop_trajectory(v0, **law, n_points=n_points, ode_fallback=False)
        except fitting.SolverBudgetExceeded as refusal:
            assert law is EXTREME and "ode_fallback=False" in str(refusal)
            continue
        ordinary = fitting.stop_trajectory(v0, **law, n_points=n_points)
        for a, b in zip(ordinary, quick):
            np.testing.assert_array_equal(a, b)


def test_without_the_ode_fallback_an_ode_answer_is_refused_quickly():
    began = time.monotonic()
    with pytest.raises(fitting.SolverBudgetExceeded,
                       match="quadratures do not converge for these parameters and "
                             "ode_fallback=False"):
        fitting.stop_trajectory(EXTREME_V0, **EXTREME, n_points=100, ode_fallback=False)
    assert time.monotonic() - began < 1.0  # the ODE takes seconds here
