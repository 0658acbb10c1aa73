"""The paper's Figs. 1-5 as PNG, SVG or PDF, drawn from the store's usable fits (cached)."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Query
from fastapi.responses import Response
from pydantic import BaseModel, Field

from api.campaign import FORMATS, cached_figure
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
    url: str = Field(description="Where the PNG is served (add ?format=svg or pdf for vectors).")


class FiguresPublic(BaseModel):
    data: list[FigureInfo]


@router.get("/figures", response_model=FiguresPublic, responses=errors(401))
def list_figures(principal: Reader) -> FiguresPublic:
    """The figures reproducing the paper's analysis, with their URLs."""
    return FiguresPublic(data=[
        FigureInfo(name=name, title=title, url=f"/api/v1/figures/{name}")
        for name, title in _TITLES.items()
    ])


@router.get(
    "/figures/{name}",
    response_class=Response,
    responses={200: {"content": {media: {} for media in FORMATS.values()},
                     "description": "The figure as PNG, SVG or PDF."},
               **errors(401, 404, 422)},
)
def read_figure(
    name: FigureName,
    store: Store,
    principal: Reader,
    projectile: str | None = Query(None, max_length=100, description="Only this projectile slug."),
    medium: str | None = Query(None, max_length=100, description="Only this medium slug."),
    format: Literal["png", "svg", "pdf"] = Query("png", description=(
        "png (150 dpi raster), svg or pdf (vector, for publication).")),
) -> Response:
    """One of the paper's Figs. 1-5 from the store's usable fits (404 if none).

    A trial's fit is used when it is of the trial's latest track, made under
    its current metadata and not ``failed`` (the fits the campaign's joint
    fits use); the caption says how many trials were left out and why and
    how many are synthetic. The bytes are cached until a fit, track,
    metadata edit or deletion changes what the figure shows.
    """
    trial_ids = select_trials(store, projectile=projectile, medium=medium)
    content = cached_figure(store, name, fmt=format, trial_ids=trial_ids,
                            query={"projectile": projectile, "medium": medium})
    return Response(content, media_type=FORMATS[format])
