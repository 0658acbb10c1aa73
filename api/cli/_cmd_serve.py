"""``impactlab serve``: run the HTTP service with uvicorn."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import uvicorn

from api.core import Settings
from api.http import create_app
from api.store import TrialStore

HELP = "Run the HTTP service (FastAPI + uvicorn) over a trial store."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1", help="Interface to bind (default 127.0.0.1).")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000).")
    parser.add_argument("--data-dir", type=Path, default=None,
                        help="Trial store directory (default IMPACTLAB_DATA_DIR or ./impactlab-data).")
    parser.add_argument("--open", action="store_true",
                        help="Accept writes WITHOUT an API key (logged loudly; trusted networks only).")
    parser.add_argument("--workers", type=int, default=None,
                        help="Job worker processes (default IMPACTLAB_JOB_WORKERS or 1).")
    parser.add_argument("--max-upload-bytes", type=int, default=None,
                        help="Largest accepted recording upload [bytes].")
    parser.add_argument("--log-level", default="info",
                        choices=["critical", "error", "warning", "info", "debug"])


def run(args: argparse.Namespace) -> int:


    values = Settings.from_env().model_dump()
    if args.data_dir is not None:
        values["data_dir"] = args.data_dir
    if args.open:
        values["open_mode"] = True
    if args.workers is not None:
        values["job_workers"] = args.workers
    if args.max_upload_bytes is not None:
        values["max_upload_bytes"] = args.max_upload_bytes
    settings = Settings.model_validate(values)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("impactlab.serve")
    TrialStore(settings.data_dir)
    if settings.open_mode:
        log.warning("=" * 72)
        log.warning("OPEN MODE: anyone who can reach %s:%d may WRITE without an API key",
                    args.host, args.port)
        log.warning("=" * 72)
    app = create_app(settings)
    log.info("serving %s on http://%s:%d (docs at /docs)", settings.data_dir, args.host, args.port)
    uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level)
    return 0
