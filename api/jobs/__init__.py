"""Work that runs in the background: the job table and the workers that claim its jobs,
what each kind of job does, and reprocessing many trials (local processes or
a Dask cluster), resumable through a journal.

May import ``api.core``, ``api.store`` and ``api.pipeline``; knows nothing of
HTTP or argument parsing.
"""

from ._pool import BLAS_THREAD_VARIABLES, one_blas_thread, spawn_pool
from ._reprocess import (ReprocessReport, TrialOutcome, default_workers, journal_path,
                         read_journal, reprocess_trial, run_reprocess, settings_hash)
from ._runner import INTERRUPTED, JOB_ID_PATTERN, JobRunner, list_jobs, read_job

__all__ = [
    "BLAS_THREAD_VARIABLES", "INTERRUPTED", "JOB_ID_PATTERN", "JobRunner", "ReprocessReport", "TrialOutcome",
    "default_workers", "journal_path", "list_jobs", "one_blas_thread", "read_job", "read_journal",
    "reprocess_trial", "run_reprocess", "settings_hash", "spawn_pool",
]
