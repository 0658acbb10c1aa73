"""The application layer's shared vocabulary: settings, errors, the JSON rule,
the clock, atomic file writes, and the trial-metadata record with the
materials it is built from.

Owns nothing stateful. May import ``fitting`` (the catalogue and constants)
and nothing else of the project; every other room of ``api`` may import it.
"""

from ._atomic import (atomic_path, fsync_path, remove_stale_temporaries, temporary_name,
                      write_json_atomic)
from ._catalogue import Catalogue, catalogue_for, load_catalogue, parse_catalogue
from ._clock import utc_now
from ._errors import (Conflict, DataDirBusy, InsufficientStorage, InvalidInput, NotFound,
                      PayloadTooLarge, StoreError, TooManyJobs, UnsupportedMediaType,
                      public_message)
from ._jsonsafe import json_safe
from ._materials import (describe_medium, describe_projectile, fitting_medium, fitting_projectile,
                         medium_record, projectile_record, resolve_medium, resolve_projectile,
                         sample_meta)
from ._settings import Settings, configure_settings, get_settings
from ._trial_meta import CALIBRATION_KEYS, CameraCalibration, MediumMeta, ProjectileMeta, TrialMeta
from ._version import software_version

__all__ = [
    "CALIBRATION_KEYS", "Catalogue", "catalogue_for", "CameraCalibration", "load_catalogue", "parse_catalogue", "Conflict", "InvalidInput", "MediumMeta", "NotFound",
    "PayloadTooLarge", "ProjectileMeta", "Settings", "StoreError", "TrialMeta",
    "UnsupportedMediaType", "atomic_path", "describe_medium", "describe_projectile",
    "fitting_medium", "fitting_projectile", "fsync_path", "get_settings", "json_safe",
    "medium_record", "projectile_record", "remove_stale_temporaries", "resolve_medium",
    "resolve_projectile", "sample_meta", "software_version", "temporary_name", "utc_now",
    "write_json_atomic", "DataDirBusy", "InsufficientStorage", "TooManyJobs", "public_message",
    "configure_settings",
]
