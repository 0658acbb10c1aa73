"""The application layer's shared vocabulary: settings, errors, the JSON rule (and its
non-finite flags), the fit vocabulary (units in the names),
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
from ._fitjson import FIT_NAMES, fit_json, fit_params, fit_summary, read_fit_json
from ._jsonsafe import NONFINITE_KEY, json_flagged, json_safe, restore_nonfinite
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
    "configure_settings", "FIT_NAMES", "NONFINITE_KEY", "fit_json", "fit_params", "fit_summary",
    "json_flagged", "read_fit_json", "restore_nonfinite",
]
