"""The HTML pages (Jinja2): trials, one trial, campaign, predictions.

Pages are rendered on the server with what needs no store access (the
materials catalogue, ids, the upload limit); the store's data is fetched by
the page's script from the public JSON API with the key the user gave for
this browser session, so reads that need a key work the same way as writes.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path as FilePath
from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import HTMLResponse
from fastapi.templating import Jinja2Templates

import fitting

from ._bridge import Config, Settings, software_version

HERE = FilePath(__file__).resolve().parent


@lru_cache
def templates() -> Jinja2Templates:
    """The page templates (made on first use)."""
    return Jinja2Templates(directory=str(HERE / "templates"))

router = APIRouter(include_in_schema=False, default_response_class=HTMLResponse)

AppSettings = Config


def _context(request: Request, settings: Settings, page: str, title: str, **extra) -> dict:
    projectiles = [{"slug": slug, "name": item.name}
                   for slug, item in sorted(fitting.PROJECTILES.items())]
    media = [{"slug": slug, "name": item.name} for slug, item in sorted(fitting.MEDIA.items())]
    return {"request": request, "page": page, "title": title, "projectiles": projectiles,
            "media": media, "version": software_version(),
            "max_upload_bytes": settings.max_upload_bytes,
            "require_key_for_reads": settings.require_key_for_reads,
            "open_mode": settings.open_mode, **extra}


def _render(name: str, context: dict) -> HTMLResponse:
    response = templates().TemplateResponse(context["request"], name, context)
    response.headers["Cache-Control"] = "no-store"
    return response


@router.get("/")
def home_page(request: Request, settings: AppSettings) -> HTMLResponse:
    """The trials table (the home page)."""
    return _render("trials.html", _context(request, settings, "trials", "Trials"))


@router.get("/trials")
def trials_page(request: Request, settings: AppSettings) -> HTMLResponse:
    """The trials table."""
    return _render("trials.html", _context(request, settings, "trials", "Trials"))


@router.get("/trials/{trial_id}")
def trial_page(request: Request, settings: AppSettings,
               trial_id: Annotated[str, Path(max_length=100)]) -> HTMLResponse:
    """One trial: metadata, provenance, frames, kymograph, plots, fit, actions.

    Any id gets the page; an unknown or malformed one is reported there with
    the API's own 404 or 422 detail.
    """
    return _render("trial.html", _context(request, settings, "trial", f"Trial {trial_id}",
                                          trial_id=trial_id))


@router.get("/campaign")
def campaign_page(request: Request, settings: AppSettings) -> HTMLResponse:
    """Joint fits, consistency, scaling exponents and the paper's figures."""
    return _render("campaign.html", _context(request, settings, "campaign", "Campaign"))


@router.get("/predict")
def predict_page(request: Request, settings: AppSettings) -> HTMLResponse:
    """Predictions: final depth, stop time and v(z) from materials or parameters."""
    return _render("predict.html", _context(request, settings, "predict", "Predictions"))
