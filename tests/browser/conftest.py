"""Headless Chromium for the browser checks (``make docs-check``).

The browser is the system's: Debian's ``chromium`` and ``chromium-driver`` (``apt-get install
chromium chromium-driver``), driven by Selenium (the optional ``browser`` extra). Nothing is
downloaded: the driver is given by path, so Selenium Manager never runs. ``$CRESTRL_CHROMIUM``
and ``$CRESTRL_CHROMEDRIVER`` name other binaries. Without Selenium or a browser the tests are
skipped, saying which is missing; under ``make docs-check`` (``CRESTRL_DOCS_CHECK=1``) they fail
instead. ``$CRESTRL_SCREENSHOTS`` names a folder to save a PNG of every page looked at.
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
)


def unavailable(reason: str) -> None:
    """Skip the test for ``reason``; fail it under ``make docs-check``, which promises to run it."""
    if os.environ.get("CRESTRL_DOCS_CHECK") == "1":
        pytest.fail(f"make docs-check: {reason}")
    pytest.skip(reason)


@pytest.fixture(name="unavailable", scope="session")
def _unavailable_fixture() -> Any:
    """:func:`unavailable`, for the test modules."""
    return unavailable


def _binary(env: str, *names: str) -> str | None:
    if os.environ.get(env):
        return os.environ[env]
    for name in names:
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """One headless Chromium: :meth:`open` a URL, then read its script errors and screenshots."""

    def __init__(self, driver: Any, shots: Path | None) -> None:
        self.driver = driver
        self.shots = shots

    def open(self, url: str, width: int = 1280, height: int = 900) -> list[str]:
        """Load ``url`` at ``width`` x ``height`` CSS pixels; returns the script errors logged
        while it loaded (severe console entries: uncaught exceptions, failed loads)."""
        self.driver.get_log("browser")  # drop what an earlier page left
        self.driver.set_window_size(width, height)
        self.driver.get(url)
        self.driver.execute_script("return document.readyState")
        return self.errors()

    def errors(self) -> list[str]:
        """Severe console entries since the last call."""
        return [e["message"] for e in self.driver.get_log("browser") if e["level"] == "SEVERE"]

    def run(self, script: str, *args: Any) -> Any:
        """``execute_script``: the page's answer to ``script``."""
        return self.driver.execute_script(script, *args)

    def screenshot(self, name: str, full: bool = False) -> Path | None:
        """A PNG of the window (``full``: of the whole page, up to 8,000 px tall) into
        ``$CRESTRL_SCREENSHOTS``, when set."""
        if self.shots is None:
            return None
        self.shots.mkdir(parents=True, exist_ok=True)
        size = self.driver.get_window_size()
        if full:
            height = self.run("return document.documentElement.scrollHeight")
            self.driver.set_window_size(size["width"], min(int(height) + 100, 8000))
        path = self.shots / f"{name}.png"
        self.driver.save_screenshot(str(path))
        self.driver.set_window_size(size["width"], size["height"])
        return path


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    """Headless Chromium through Selenium, or a skip naming what is missing."""
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        unavailable("Selenium is not installed (pip install -c constraints.txt -e '.[browser]')")
    chromium = _binary("CRESTRL_CHROMIUM", "chromium", "chromium-browser")
    driver_path = _binary("CRESTRL_CHROMEDRIVER", "chromedriver")
    if chromium is None or driver_path is None:
        missing = "chromium" if chromium is None else "chromedriver"
        unavailable(f"no {missing} found (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    profile = tempfile.mkdtemp(prefix="crestrl-chromium-")
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(executable_path=driver_path))
    shots = os.environ.get("CRESTRL_SCREENSHOTS")
    try:
        yield Browser(driver, Path(shots) if shots else None)
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


@pytest.fixture(scope="session")
def serve() -> Iterator[Any]:
    """``serve(folder) -> base URL``: the folder over HTTP on 127.0.0.1 (a random port), as a
    reader's browser gets a site; stopped at the end of the session."""
    servers: list[http.server.ThreadingHTTPServer] = []

    def start(folder: Path) -> str:
        handler = functools.partial(_QuietHandler, directory=str(folder))
        server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_address[1]}"

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:
        pass
