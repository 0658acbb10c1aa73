"""The operations on data: track a recording, locate the impact, fit the force
law, predict depths, acquire from a camera, ingest an upload. One
implementation of each, used by jobs, the command line and the HTTP routes.

May import ``api.core``, ``api.store`` and the scientific packages
(``acquisition``, ``velocimetry``, ``fitting``); knows nothing of HTTP, jobs
or argument parsing.
"""

from ._acquire import acquire_into_trial, camera_options, probe_camera
from ._fit import (fit_segment, fit_stored_trial, fit_stored_trials, judged_fit, recording_mass_g,
                   track_as_dict)
from ._ingest import (MEDIA_TYPES, check_decoded_bytes, check_frames, check_recording_meta, discard,
                      inspect_hdf5, media_type, parse_upload, receive_to_file)
from ._predict import NeedsSolver, predict_from_materials, predict_from_parameters
from ._segment import cut_segment, impact_segment, track_scale_error, z_from_surface
from ._track import judge_track, process_trial, recording_calibration, track_recording
from ._verdicts import STATUSES, Verdict, fit_verdict, track_verdict, worst_status

__all__ = [
    "MEDIA_TYPES", "STATUSES", "Verdict", "acquire_into_trial", "fit_verdict", "judge_track",
    "judged_fit", "track_verdict", "worst_status", "z_from_surface", "recording_calibration", "camera_options", "check_frames",
    "discard", "fit_segment", "fit_stored_trial", "fit_stored_trials", "cut_segment", "impact_segment", "track_scale_error",
    "media_type", "NeedsSolver", "parse_upload", "predict_from_materials", "predict_from_parameters",
    "probe_camera", "process_trial", "receive_to_file", "recording_mass_g", "track_as_dict",
    "track_recording", "check_decoded_bytes", "check_recording_meta", "inspect_hdf5",
]
