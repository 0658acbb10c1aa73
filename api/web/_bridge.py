"""Every name the web interface takes from the rest of ``api``, in one place.

The web package imports other rooms of ``api`` only through this module, so a
reorganisation of ``api`` re-points these imports and nothing else. Tests of
the web interface import the app factory, settings and key functions from
here too.
"""

from __future__ import annotations

from api.campaign import PAPER_EXPONENTS, SCALING_LABELS, analyse_store
from api.core import (NotFound, Settings, fit_params, get_settings, json_flagged, json_safe,
                      read_fit_json, software_version)
from api.http import Config, Reader, Store, create_app
from api.jobs import list_jobs
from api.pipeline import impact_segment
from api.store import TRIAL_ID_PATTERN, TrialStore, create_key

__all__ = [
    "Config", "NotFound", "PAPER_EXPONENTS", "Reader", "SCALING_LABELS", "Settings",
    "Store", "TRIAL_ID_PATTERN", "TrialStore", "analyse_store", "create_app",
    "create_key", "get_settings", "impact_segment", "json_safe", "list_jobs", "software_version",
    "fit_params", "json_flagged", "read_fit_json",
]
