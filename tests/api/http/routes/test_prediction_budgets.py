"""Inputs within the schema that would make a solver run without end: bounded, and the
budget error is a 422 (fitting.SolverBudgetExceeded mapped in api/http/_handlers.py)."""

from __future__ import annotations

import asyncio
import time

import numpy as np
import pytest

import fitting
from api.http._handlers import _domain_status
from api.pipeline import _predict
from fitting import _trajectory


HANG = {"mass_g": 1e-6, "k_g_s2": 1e-300, "d1_cm": 1e9, "v0_cm_s": 1e6, "g_cm_s2": 1e-300}
HANG_LAW = {"m": 1e-6, "k": 1e-300, "d1": 1e9, "g": 1e-300}


def test_the_issue_prediction_answers(client):
    """Stops after 8.67e145 s: the quadrature trajectory answers (the ODE ran out of budget)."""
    response = client.post("/api/v1/predictions/parameters", json={**HANG, "n_points": 6})
    assert response.status_code == 200
    body = response.json()
    assert body["stop_time_s"] == float(fitting.time_to_stop(1e6, **HANG_LAW))
    assert body["depth_cm"] == float(fitting.final_depth(1e6, **HANG_LAW))
    trajectory = body["trajectory"]
    assert trajectory["t_s"] == np.linspace(0.0, body["stop_time_s"], 6).tolist()
    # every sample is on Eq. 2: its speed is the exact speed at its depth
    np.testing.assert_allclose(
        trajectory["speed_cm_s"],
        fitting.speed_at_depth(np.array(trajectory["depth_cm"]), 1e6, **HANG_LAW), rtol=1e-12)
    assert np.all(np.diff(trajectory["depth_cm"]) > 0)
    assert client.get("/api/v1/health").status_code == 200


def test_the_ode_fallback_past_its_budget_is_422(client, monkeypatch):
    """Where the quadrature does not hold, the ODE answers, bounded: 422 past its budget."""
    monkeypatch.setattr(_trajectory, "_stop_clock", lambda *args: None)
    monkeypatch.setattr(_trajectory, "_theta_of_time", lambda *args: None)
    monkeypatch.setattr(_trajectory, "MAX_RHS_EVALUATIONS", 1000)
    _predict._motion.cache_clear()
    response = client.post("/api/v1/predictions/parameters", json={**HANG, "v0_cm_s": 9.5e5})
    assert response.status_code == 422
    assert "needed more than 1000 evaluations" in response.json()["detail"]
    assert client.get("/api/v1/health").status_code == 200


def test_budget_errors_are_422():
    assert (fitting.SolverBudgetExceeded, 422) in _domain_status()


# schema-valid parameters for which the quadratures fail and the ODE needs seconds
SLOW = {"mass_g": 8.662122152478147e-05, "k_g_s2": 2.0440986585429583e-175,
        "d1_cm": 5069621.775075599, "v0_cm_s": 4002.3415698784456,
        "g_cm_s2": 5.128515634712363e-181, "n_points": 100}


def test_a_prediction_past_its_time_budget_is_422_naming_it(settings):
    """Issue 12: every request handler has a time budget (compute_timeout_s)."""
    from tests.api.support import make_client

    _predict._motion.cache_clear()
    with make_client(settings.model_copy(update={"compute_timeout_s": 0.3})) as client:
        began = time.monotonic()
        response = client.post("/api/v1/predictions/parameters", json=SLOW)
        elapsed = time.monotonic() - began
        assert response.status_code == 422
        assert "ran past its time budget of 0.3" in response.json()["detail"]
        assert elapsed < 10.0  # the ODE alone takes seconds to tens of seconds here
        assert client.get("/api/v1/health").status_code == 200


def test_waiting_past_the_budget_for_a_prediction_thread_is_429():
    """With every prediction thread taken, a prediction that needs one waits at most its
    budget, then answers 429 with Retry-After (TooManyJobs)."""
    from api.core import TooManyJobs
    from api.http.routes import predictions

    async def scenario():
        limiter = predictions.PREDICTION_THREADS.limiter()  # this test's own event loop's
        limiter.total_tokens = 1
        await limiter.acquire_on_behalf_of("another request")
        with pytest.raises(TooManyJobs, match=r"busy for 0.2 s \(compute_timeout_s\)") as caught:
            await predictions._in_thread(lambda: "never run", 0.2)
        limiter.release_on_behalf_of("another request")
        assert caught.value.retry_after_s == 1
        assert await predictions._in_thread(lambda: "run", 0.2) == "run"  # free again

    asyncio.run(scenario())


def test_quick_predictions_are_the_ordinary_ones_or_refused():
    """``quick=True`` (computed inline by the server) answers what the full path answers, or
    raises NeedsSolver where that needs the ODE."""
    from api.pipeline import NeedsSolver, predict_from_parameters

    cases = [{"mass_g": 66.9, "k_g_s2": 1e5, "d1_cm": 5.0, "v0_cm_s": 300.0},
             {"mass_g": 66.9, "k_g_s2": 0.0, "d1_cm": None, "v0_cm_s": 300.0},  # never stops
             {**HANG, "n_points": 6}, SLOW]
    outcomes = []
    for case in cases:
        _predict._motion.cache_clear()
        try:
            quick = predict_from_parameters(**case, quick=True)
        except NeedsSolver:
            outcomes.append("needs the ODE")
            continue
        outcomes.append("quick")
        _predict._motion.cache_clear()
        assert quick == predict_from_parameters(**case)
    assert outcomes == ["quick", "needs the ODE", "quick", "needs the ODE"]
