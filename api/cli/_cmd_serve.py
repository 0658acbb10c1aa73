"""``impactlab serve``: run the HTTP service with uvicorn.

One server per data directory: the directory's lock (``server.lock``) is
taken before the port is bound, and a second server is refused with the
first one's pid. Slow clients cannot hold sockets: request headers must be
complete within ``--header-timeout`` seconds (also before each further
request on a kept-alive connection), idle connections close after
``--keep-alive`` seconds, body chunks must arrive within the settings'
``body_timeout_s`` (the request guards), and a header block is at most
64 KiB (answered 431 and closed past that).
"""

from __future__ import annotations

import argparse
import json
import logging
import socket
import sys
from pathlib import Path

import uvicorn
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from api.core import Settings
from api.core import DataDirBusy, configure_settings
from api.web import create_site
from api.store import TrialStore
from api.store import acquire_server_lock, release_server_lock

MAX_HEADER_BYTES = 64 * 1024
REFUSED_LINGER_S = 1.0
"""How long a connection whose request was refused is read (and dropped) before closing."""
_WILDCARD_HOSTS = ("0.0.0.0", "::", "")


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools (llhttp) protocol with a deadline and a size bound for each
    request's headers.

    httptools parses in C (h11, pure Python, cost ~0.3 ms of server CPU per
    request: bench_api.py); unlike h11 it has no incomplete-event limit, so
    the bytes received while a request's headers are incomplete are counted
    here: past ``max_header_bytes`` the connection is answered 431 and closed.
    """

    header_timeout_s = 10.0
    max_header_bytes = MAX_HEADER_BYTES

    def connection_made(self, transport) -> None:  # noqa: D102 (uvicorn's interface)
        super().connection_made(transport)
        self._await_headers()

    def _await_headers(self) -> None:
        """A request's headers are awaited: count their bytes and start their deadline."""
        self._refused = False
        self._awaiting_headers = True
        self._header_bytes = 0
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s, self._header_timeout)

    def _cancel_header_timer(self) -> None:
        timer = getattr(self, "_header_timer", None)
        if timer is not None:
            timer.cancel()
        self._header_timer = None

    def _header_timeout(self) -> None:
        self._header_timer = None
        if not self.transport.is_closing():
            self.logger.info("closing a connection whose request headers took over %g s",
                             self.header_timeout_s)
            self.transport.close()

    def data_received(self, data: bytes) -> None:  # noqa: D102
        if self._refused:
            return  # the rest of a refused request, read and dropped until the close
        awaiting = self._awaiting_headers
        super().data_received(data)
        if awaiting and self._awaiting_headers and not self.transport.is_closing():
            self._header_bytes += len(data)
            if self._header_bytes > self.max_header_bytes:
                self._refuse_headers()

    def _refuse_headers(self) -> None:
        """Answer 431 (after the answer in flight, for a pipelined request), end our side,
        and drop what still comes for a moment before closing (closing with unread bytes
        would reset the connection and lose the answer)."""
        self.logger.info("refusing a request whose headers exceed %d bytes", self.max_header_bytes)
        self._refused = True
        self._cancel_header_timer()
        if self.cycle is not None and not self.cycle.response_complete:
            return  # on_response_complete answers, in order
        self._send_refusal()

    def _send_refusal(self) -> None:
        self.transport.write(_HEADERS_TOO_LARGE)
        if self.transport.can_write_eof():
            self.transport.write_eof()
        self.loop.call_later(REFUSED_LINGER_S, self.transport.close)

    def on_message_begin(self) -> None:  # noqa: D102
        self._awaiting_headers = True  # also a pipelined request's, parsed while one is served
        super().on_message_begin()

    def on_headers_complete(self) -> None:  # noqa: D102
        self._awaiting_headers = False
        self._header_bytes = 0
        self._cancel_header_timer()
        super().on_headers_complete()

    def on_response_complete(self) -> None:  # noqa: D102
        if self._refused:  # a pipelined request was refused while this answer was made
            self.pipeline.clear()
            super().on_response_complete()
            if not self.transport.is_closing():
                self._send_refusal()
            return
        super().on_response_complete()
        if not self.transport.is_closing():
            self._await_headers()  # the next request on a kept-alive connection

    def connection_lost(self, exc) -> None:  # noqa: D102
        self._cancel_header_timer()
        super().connection_lost(exc)


def _status_answer(status: str, detail: str) -> bytes:
    """A whole HTTP/1.1 answer with a JSON ``detail`` that closes the connection."""
    body = json.dumps({"detail": detail}).encode()
    return (f"HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: "
            f"{len(body)}\r\nconnection: close\r\n\r\n").encode() + body


_HEADERS_TOO_LARGE = _status_answer(
    "431 Request Header Fields Too Large",
    f"the request headers exceed {MAX_HEADER_BYTES} bytes (refused)")


def _trusted_hosts(settings: Settings, host: str, extra: list[str]) -> tuple[str, ...]:
    """The settings' trusted hosts plus the bound interface (or this machine's names)."""
    hosts = list(settings.trusted_hosts) + list(extra)
    if host in _WILDCARD_HOSTS:
        hosts += [socket.gethostname(), socket.getfqdn()]
    else:
        hosts.append(host)
    return tuple(dict.fromkeys(h.lower() for h in hosts if h))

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
    parser.add_argument("--trusted-host", action="append", default=[], metavar="NAME",
                        help=("Also accept this Host header (repeatable; the bound --host and "
                              "IMPACTLAB_TRUSTED_HOSTS are accepted already)."))
    parser.add_argument("--header-timeout", type=float, default=10.0, metavar="S",
                        help="Seconds a client has to send a request's headers (default 10).")
    parser.add_argument("--keep-alive", type=float, default=5.0, metavar="S",
                        help="Seconds an idle kept-alive connection stays open (default 5).")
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
    settings = settings.model_copy(
        update={"trusted_hosts": _trusted_hosts(settings, args.host, args.trusted_host)})
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("impactlab.serve")
    try:
        acquire_server_lock(settings.data_dir)
    except DataDirBusy as busy:
        print(f"impactlab serve: {busy}", file=sys.stderr)
        return 1
    TrialStore(settings.data_dir)
    if settings.open_mode:
        log.warning("=" * 72)
        log.warning("OPEN MODE: anyone who can reach %s:%d may WRITE without an API key",
                    args.host, args.port)
        log.warning("=" * 72)
    configure_settings(settings)  # no dependency_overrides: the fast path of FastAPI
    app = create_site()
    log.info("serving %s on http://%s:%d (docs at /docs)", settings.data_dir, args.host, args.port)
    protocol = type("ServeProtocol", (GuardedHttpToolsProtocol,),
                    {"header_timeout_s": float(args.header_timeout)})
    try:
        uvicorn.run(app, host=args.host, port=args.port, log_level=args.log_level,
                    http=protocol, timeout_keep_alive=args.keep_alive,
                    timeout_graceful_shutdown=10)
    finally:
        release_server_lock(settings.data_dir)
    return 0
