"""Headless Chromium for the browser tests: Debian's ``chromium`` driven by Playwright.

The browser tests skip when no Chromium is installed (``make browser`` installs it); in
CI that skip is a failure, like every skip (``tests/conftest.py``).
"""

from __future__ import annotations

import contextlib
import shutil

#: Flags for a root, offline, headless run (no sandbox, no background networking).
CHROMIUM_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync")


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


def require_browser():
    """Skip, naming what to install, when Chromium or Playwright is missing (in CI the
    skip fails: ``tests/conftest.py``)."""
    import pytest

    missing = []
    if chromium_path() is None:
        missing.append("Debian's chromium (make browser)")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        missing.append("playwright (make install)")
    if missing:
        pytest.skip("browser tests need " + " and ".join(missing))


@contextlib.contextmanager
def launch_chromium():
    """A Playwright Browser on the system Chromium."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=list(CHROMIUM_ARGS))
        try:
            yield browser
        finally:
            browser.close()
