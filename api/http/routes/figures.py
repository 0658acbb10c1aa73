"""The paper's Figs. 1-5 as PNG, drawn from the store's fitted trials."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query
from fastapi.responses import Response
from pydantic import BaseModel, Field

from api.campaign import analyse_store, figure_png
from api.core import NotFound
from api.http._deps import Reader, Store
from api.http._responses import errors
from api.store import select_trials

router = APIRouter(prefix="/api/v1", tags=["figures"])

FigureName = Literal["fig1", "fig2", "fig3", "fig4", "fig5"]

_TITLES = {
    "fig1": "Speed vs depth with joint (dashed) and per-trial (dotted) force-law fits.",
    "fig2": "d/Dp vs rho_p/rho_g; circles where k and d1 are constant, crosses otherwise.",
    "fig3": "d1/Dp' and k Dp'/(m g) vs rho_p in glass beads, with power-law fits.",
    "fig4": "(d1/Dp')(rho_g/rho_p) and (k Dp'/mg)(rho_p/rho_g)^1/2 vs mu, with power-law fits.",
    "fig5": "Penetration depth vs mu^-1 (rho_p/rho_g)^1/2 Dp'^2/3 H^1/3 with force-law curves.",
}


class FigureInfo(BaseModel):
    name: str = Field(description="Figure key (fig1 ... fig5).")
    title: str
    url: str = Field(description="Where the PNG is served.")


class FiguresPublic(BaseModel):
    data: list[FigureInfo]


@router.get("/figures", response_model=FiguresPublic, responses=errors(401))
def list_figures(principal: Reader) -> FiguresPublic:
    """The figures reproducing the paper's analysis, with their PNG URLs."""
    return FiguresPublic(data=[
        FigureInfo(name=name, title=title, url=f"/api/v1/figures/{name}")
        for name, title in _TITLES.items()
    ])


@router.get(
    "/figures/{name}",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "The figure as PNG."},
               **errors(401, 404, 422)},
)
def read_figure(
    name: FigureName,
    store: Store,
    principal: Reader,
    projectile: str | None = Query(None, max_length=100, description="Only this projectile slug."),
    medium: str | None = Query(None, max_length=100, description="Only this medium slug."),
) -> Response:
    """One of the paper's Figs. 1-5 (PNG) from the store's latest fits (404 if none)."""

    trial_ids = select_trials(store, projectile=projectile, medium=medium)
    analysis = analyse_store(store, trial_ids=trial_ids)
    if not analysis.trials:
        raise NotFound("the store has no fitted trials to draw")
    return Response(figure_png(analysis, name), media_type="image/png")
