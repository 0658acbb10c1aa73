"""Fixtures of the browser tests: a live server on a fresh store, Debian's chromium.

The app is ``create_app(settings)`` plus ``install_web`` and
``install_offline_docs``, served by uvicorn on 127.0.0.1 (a free port) in a
background thread; jobs run in a thread pool. Chromium is the system's
(/usr/bin/chromium, installed by .ci/run), driven by Playwright.
Screenshots go to ``$IMPACTLAB_SCREENSHOTS`` (default
``tests-output/screenshots`` at the repository root).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn

from api.web import install_offline_docs, install_web
from api.web._bridge import Settings, TrialStore, create_app, create_key

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_frames"
CHROMIUM = os.environ.get("IMPACTLAB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
WIDTHS = {"desktop": 1280, "phone": 390}


@dataclass
class LiveServer:
    """A running app: its base URL, data directory and a write key."""

    url: str
    data_dir: Path
    write_key: str

    def api(self, key: str | None = "write") -> httpx.Client:
        """An HTTP client of the server (with the write key unless ``key`` is None)."""
        headers = {"Authorization": f"Bearer {self.write_key}"} if key else {}
        return httpx.Client(base_url=self.url, headers=headers, timeout=60.0)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def serving(data_dir: Path, max_upload_bytes: int = 64 * 1024 * 1024, **settings):
    """The web interface on the store at ``data_dir`` (one new write key), served by
    uvicorn in a background thread until the block ends; ``settings`` are more
    :class:`Settings` fields."""
    write_key = create_key(TrialStore(data_dir), "write", "web tests")[1]
    app = create_app(Settings(data_dir=data_dir, job_executor="thread", job_workers=1,
                              max_upload_bytes=max_upload_bytes, **settings))
    install_web(app)
    install_offline_docs(app)
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning",
                                           lifespan="on"))
    thread = threading.Thread(target=server.run, name="web-test-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + 30.0
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("the test server did not start")
        time.sleep(0.05)
    try:
        yield LiveServer(f"http://127.0.0.1:{port}", data_dir, write_key)
    finally:
        server.should_exit = True
        thread.join(timeout=30.0)


@pytest.fixture
def live_server(tmp_path):
    """The web interface on a fresh store with one write key; stopped afterwards."""
    with serving(tmp_path / "data") as server:
        yield server


@contextmanager
def chromium():
    """Debian's chromium, headless, through Playwright, until the block ends."""
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).is_file():
        raise FileNotFoundError(f"{CHROMIUM} is missing: apt-get install -y chromium "
                                "(.ci/run does)")
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                             headless=True)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium (a missing /usr/bin/chromium fails the tests, never skips them)."""
    with chromium() as launched:
        yield launched


@pytest.fixture
def page(browser):
    """A fresh browser context (empty session storage) at 1280 px.

    ``page.console_errors`` collects script errors, ``page.failed_responses``
    the (status, path) of every answer >= 400.
    """
    context = browser.new_context(viewport={"width": WIDTHS["desktop"], "height": 900})
    context.set_default_timeout(30_000)
    tab = context.new_page()
    tab.console_errors = []
    tab.on("console", lambda msg: (tab.console_errors.append(msg.text)
                                   if msg.type == "error" else None))
    tab.on("pageerror", lambda error: tab.console_errors.append(str(error)))
    tab.failed_responses = []
    tab.on("response", lambda response: tab.failed_responses.append(
        (response.status, response.url.split("/", 3)[-1])) if response.status >= 400 else None)
    yield tab
    context.close()


@pytest.fixture(scope="session")
def screenshot_dir() -> Path:
    """Where the screenshots of each page go (created)."""
    folder = Path(os.environ.get("IMPACTLAB_SCREENSHOTS", ROOT / "tests-output" / "screenshots"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def screenshots(page, folder: Path, name: str) -> list[Path]:
    """Full-page screenshots of the current page at 1280 and 390 px wide."""
    paths = []
    original = page.viewport_size
    for width in WIDTHS.values():
        page.set_viewport_size({"width": width, "height": 900})
        page.wait_for_timeout(300)  # plots follow the resize
        path = folder / f"{name}-{width}.png"
        page.screenshot(path=str(path), full_page=True)
        paths.append(path)
    page.set_viewport_size(original)
    return paths


def wait_job(client, job: dict, timeout_s: float = 300.0) -> dict:
    """Poll a job until it ends; its final status (AssertionError unless it succeeded)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        status = client.get(f"/api/v1/jobs/{job['job_id']}").json()
        if status["status"] in ("succeeded", "failed"):
            assert status["status"] == "succeeded", status
            return status
        time.sleep(0.1)
    raise AssertionError(f"job {job['job_id']} did not end within {timeout_s} s")


def use_key(page, key: str) -> None:
    """Enter the API key in the page's key form (kept for the session)."""
    page.fill("#api-key", key)
    page.click("#key-use")
    page.wait_for_function("sessionStorage.getItem('impactlab.apiKey') !== null")
