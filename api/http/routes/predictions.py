"""Predictions: final depth, v(depth) and trajectory, from parameters or from materials."""

from __future__ import annotations

import time
from functools import partial
from typing import Annotated

import anyio
import anyio.to_thread
from fastapi import APIRouter, Response
from pydantic import BaseModel, Field, model_validator

import fitting
from api.core import TooManyJobs, catalogue_for, medium_record, projectile_record
from api.http._deps import Config, Reader
from api.http._responses import READ, model_json
from api.http._threads import ThreadLimit
from api.http._schemas import MaterialRefs, StrictModel
from api.pipeline import NeedsSolver, predict_from_materials, predict_from_parameters

router = APIRouter(prefix="/api/v1/predictions", tags=["predictions"])

Depth = Annotated[float, Field(ge=0, le=1e9)]
_DEPTHS = Field(default_factory=list, max_length=10000,
                description="Depths at which to give v(depth) [cm].")


class ParametersPrediction(StrictModel):
    """Force-law parameters and impact speed (paper Eq. 1)."""

    mass_g: float = Field(ge=1e-6, le=1e7, description="Projectile mass m [g].")
    k_g_s2: float = Field(ge=0, le=1e12, description="Friction coefficient k [g/s^2].")
    d1_cm: float | None = Field(ge=1e-6, le=1e9, description="Inertial length d1 [cm]; null = inf.")
    v0_cm_s: float = Field(ge=0, le=1e6, description="Impact speed v0 [cm/s].")
    f0_dyn: float = Field(0.0, ge=0, le=1e12, description="Constant force f0 [dyn].")
    g_cm_s2: float = Field(fitting.G_CM_S2, gt=0, le=1e5, description="Gravity [cm/s^2].")
    n_points: int = Field(100, ge=2, le=5000, description="Trajectory samples.")
    depth_cm: list[Depth] = _DEPTHS


class MaterialsPrediction(MaterialRefs):
    """Projectile, medium and one drop height (paper Eqs. 9-12)."""

    free_fall_cm: float | None = Field(None, ge=0, le=1e5, description="Free-fall height h [cm].")
    total_drop_cm: float | None = Field(None, gt=0, le=1e5, description="Total drop H [cm].")
    g_cm_s2: float = Field(fitting.G_CM_S2, gt=0, le=1e5, description="Gravity [cm/s^2].")
    n_points: int = Field(100, ge=2, le=5000)
    depth_cm: list[Depth] = _DEPTHS

    @model_validator(mode="after")
    def _one_height(self):
        if (self.free_fall_cm is None) == (self.total_drop_cm is None):
            raise ValueError("give exactly one of `free_fall_cm` and `total_drop_cm`")
        return self


class Trajectory(BaseModel):
    t_s: list[float | None] = Field(description="Time since contact [s].")
    depth_cm: list[float | None] = Field(description="Depth below the surface [cm].")
    speed_cm_s: list[float | None] = Field(description="Downward speed [cm/s].")


class SpeedAtDepth(BaseModel):
    depth_cm: list[float | None]
    speed_cm_s: list[float | None]


class PredictionPublic(BaseModel):
    mass_g: float
    k_g_s2: float | None
    d1_cm: float | None = Field(description="Inertial length [cm]; null = inf.")
    v0_cm_s: float | None
    f0_dyn: float | None
    g_cm_s2: float
    depth_cm: float | None = Field(description="Final depth [cm]; null if it never stops.")
    stop_time_s: float | None = Field(description=(
        "Contact to rest [s]; null with nonfinite.stop_time_s = \"inf\" if it never stops."))
    trajectory: Trajectory
    speed_at_depth: SpeedAtDepth
    free_fall_cm: float | None = None
    total_drop_cm: float | None = None
    empirical_depth_cm: float | None = Field(None, description="Paper Eq. 12 [cm].")
    nonfinite: dict[str, str] | None = Field(None, exclude_if=lambda flags: flags is None, description=(
        "Members whose null stands for a number that is not finite: name -> \"inf\", \"-inf\" "
        "or \"nan\" (e.g. {\"d1_cm\": \"inf\", \"depth_cm\": \"inf\"}); absent when all are "
        "finite."))


PREDICTION_THREADS = ThreadLimit(2)
"""Predictions that need the ODE computed at once (threads; the others wait their turn)."""


INLINE_MAX_POINTS = 1000
"""Longest trajectory computed in the event loop (~3 ms; up to 5000 points take ~15 ms,
which a worker thread computes instead)."""


async def _predict(function, settings, points: int, *args, **kwargs) -> Response:
    """A prediction's JSON: inline when quick, else in a thread within the time budget.

    Nearly every prediction is closed forms plus fixed-size quadratures
    (``quick=True``: ~1 ms for 100 points, less than a thread hand-off and
    its GIL traffic cost), so up to ``INLINE_MAX_POINTS`` points it is
    computed in the event loop. One that needs the
    ODE (:class:`NeedsSolver`) goes to at most ``PREDICTION_THREADS``
    threads: it waits at most ``compute_timeout_s`` for one (then 429 with
    Retry-After) and computes under ``fitting.time_budget`` of what is
    left of that (then 422 naming the budget), so no request holds a thread
    longer and none hangs.
    """
    answer = None
    if points <= INLINE_MAX_POINTS:
        try:
            answer = function(*args, **kwargs, quick=True)
        except NeedsSolver:
            pass
    if answer is None:
        answer = await _in_thread(function, settings.compute_timeout_s, *args, **kwargs)
    return model_json(PredictionPublic, answer)


async def _in_thread(function, budget_s: float, *args, **kwargs):
    limiter = PREDICTION_THREADS.limiter()
    deadline, acquired = time.monotonic() + budget_s, False
    with anyio.move_on_after(budget_s):
        await limiter.acquire()
        acquired = True
    if not acquired:
        raise TooManyJobs(f"every prediction thread stayed busy for {budget_s:g} s "
                          "(compute_timeout_s); retry later", retry_after_s=max(1, round(budget_s)))
    try:
        return await anyio.to_thread.run_sync(
            partial(_within, deadline, budget_s, function, *args, **kwargs))
    finally:
        limiter.release()


def _within(deadline: float, budget_s: float, function, *args, **kwargs):
    """``function`` under the time left of the request's budget (in the worker thread)."""
    past = fitting.SolverBudgetExceeded(f"the prediction ran past its time budget of "
                                        f"{budget_s:g} s (compute_timeout_s): ask for less "
                                        "extreme parameters")
    left = deadline - time.monotonic()
    if left <= 0:
        raise past
    try:
        with fitting.time_budget(left):
            return function(*args, **kwargs)
    except fitting.SolverBudgetExceeded:
        if time.monotonic() >= deadline:
            raise past from None
        raise  # an iteration budget, named by the solver


@router.post("/parameters", response_model=PredictionPublic, responses=READ)
async def predict_parameters(body: ParametersPrediction, principal: Reader,
                             settings: Config) -> Response:
    """Final depth, stop time, v(depth) and trajectory from m, k, d1, v0 (and f0)."""
    return await _predict(predict_from_parameters, settings, body.n_points, **body.model_dump())


@router.post("/materials", response_model=PredictionPublic, responses=READ)
async def predict_materials(body: MaterialsPrediction, principal: Reader,
                            settings: Config) -> Response:
    """The same from projectile, medium and drop height through the scaling laws."""
    return await _predict(_from_materials, settings, body.n_points, body, settings.catalogue)


def _from_materials(body: MaterialsPrediction, catalogue_path, *, quick: bool = False) -> dict:
    catalogue = catalogue_for(catalogue_path)  # (reads the lab's file when it changed)
    projectile = projectile_record(body.projectile, catalogue).to_fitting()
    medium = medium_record(body.medium, catalogue).to_fitting()
    return predict_from_materials(
        projectile, medium, free_fall_cm=body.free_fall_cm, total_drop_cm=body.total_drop_cm,
        g_cm_s2=body.g_cm_s2, n_points=body.n_points, depth_cm=body.depth_cm, quick=quick)
