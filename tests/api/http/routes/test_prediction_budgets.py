"""Inputs within the schema that would make a solver run without end: bounded, and the
budget error is a 422 (fitting.SolverBudgetExceeded mapped in api/http/_handlers.py)."""

from __future__ import annotations

import numpy as np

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
