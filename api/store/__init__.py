"""The trial store: the SQLite index, one directory per trial, versioned tracks
and fits, crash recovery, API keys (hashed) and the queries other rooms share.

Owns ``<data>/index.sqlite`` and ``<data>/trials/``: nothing else writes
there. May import ``api.core``, ``acquisition`` (recordings) and ``fitting``;
knows nothing of HTTP, jobs or the command line.
"""

from ._keys import Principal, authenticate, count_keys, create_key, list_keys, revoke_key
from ._lock import acquire_server_lock, holds_server_lock, release_server_lock
from ._queries import joint_fit_path, select_trials
from ._recovery import ORPHAN_GRACE_S, recover_store
from ._spool import FrameSpool
from ._store import (ACTIVE_JOB_STATES, TRIAL_ID_PATTERN, TRIAL_ID_RE, CorruptTrial, TrialStore,
                     check_trial_id)

__all__ = [
    "ACTIVE_JOB_STATES", "CorruptTrial", "FrameSpool", "Principal", "TRIAL_ID_PATTERN", "TRIAL_ID_RE", "TrialStore",
    "authenticate", "check_trial_id", "count_keys", "create_key", "joint_fit_path",
    "list_keys", "revoke_key", "select_trials", "ORPHAN_GRACE_S", "acquire_server_lock",
    "holds_server_lock", "recover_store", "release_server_lock",
]
