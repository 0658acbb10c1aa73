"""Inputs within the schema that would make a solver run without end: bounded, and the
budget error is a 422 (fitting.SolverBudgetExceeded mapped in api/http/_handlers.py)."""

from __future__ import annotations

import fitting
from api.http._handlers import _domain_status


def test_the_issue_prediction_ends_with_422(client):
    body = {"mass_g": 1e-6, "k_g_s2": 1e-300, "d1_cm": 1e9, "v0_cm_s": 1e6, "g_cm_s2": 1e-300}
    response = client.post("/api/v1/predictions/parameters", json=body)
    assert response.status_code == 422
    assert "needed more than" in response.json()["detail"]
    assert client.get("/api/v1/health").status_code == 200


def test_budget_errors_are_422():
    assert (fitting.SolverBudgetExceeded, 422) in _domain_status()
