"""Shared pytest configuration.

Browser tests (``@pytest.mark.browser``) drive Debian's Chromium through pytest-playwright;
Playwright's own browser download is not used. They are skipped, with the reason, when
``/usr/bin/chromium`` is missing.
"""

from pathlib import Path

import pytest

#: The system Chromium (``apt-get install chromium``); never ``playwright install``.
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-background-networking"]


def pytest_configure(config):
    # pytest-playwright empties its --output folder (default test-results/) at the start of
    # every session, browser tests or not; keep its artifacts in a subfolder so that the
    # screenshots the UI tests save in test-results/ survive later runs.
    if getattr(config.option, "output", None) == "test-results":
        config.option.output = "test-results/playwright"


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    """Launch the system Chromium headless (overrides the pytest-playwright fixture)."""
    return {**browser_type_launch_args, "executable_path": str(CHROMIUM), "args": CHROMIUM_ARGS}


@pytest.fixture(scope="session")
def base_url(pytestconfig):
    """``--base-url`` / ini ``base_url`` (as pytest-playwright's own fallback fixture).

    Redefined here because pytest-playwright provides it as a method of a plugin object
    when pytest-base-url is not installed, which pytest >= 9.2 deprecates with a warning
    (an error under ``filterwarnings = error``).
    """
    return pytestconfig.getoption("--base-url", None) or pytestconfig.getini("base_url") or None


def pytest_collection_modifyitems(config, items):
    if CHROMIUM.exists():
        return
    skip = pytest.mark.skip(reason=f"{CHROMIUM} is missing: install Debian's chromium "
                                   "(apt-get install chromium) to run the browser tests")
    for item in items:
        if "browser" in item.keywords:
            item.add_marker(skip)
