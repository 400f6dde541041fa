"""Headless Chromium for the tests and benchmarks that drive the live view: Debian's
``chromium`` package, driven by Playwright (browsers cannot be downloaded here)."""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile

import pytest

INSTALL = "apt-get install chromium (.ci/run does it)"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def chromium_path() -> str | None:
    return shutil.which("chromium") or (shutil.which("chromium-browser"))


def need_chromium() -> str:
    """The browser's path; a skip that says how to install it, or a failure where it must
    be there (MC_REQUIRE_BROWSER=1, as in CI)."""
    path = chromium_path()
    if path is None:
        message = f"needs Debian's chromium: {INSTALL}"
        if os.environ.get("MC_REQUIRE_BROWSER") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return path


@contextlib.contextmanager
def chromium():
    """A fresh headless Chromium with an empty profile, closed afterwards."""
    from playwright.sync_api import sync_playwright
    path = need_chromium()
    with tempfile.TemporaryDirectory(prefix="mc-chromium-") as profile, sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(profile, executable_path=path, headless=True, args=FLAGS,
                                                        viewport={"width": 1400, "height": 820})
        try:
            yield context
        finally:
            context.close()


UAVS_JS = """() => [...document.querySelectorAll('[data-uav]')].map(g => ({
  id: Number(g.dataset.uav), t_s: Number(g.dataset.tS), north_m: Number(g.dataset.northM),
  east_m: Number(g.dataset.eastM), alt_m: Number(g.dataset.altM), phase: g.dataset.phase,
  battery_pct: Number(g.dataset.batteryPct)}))"""


def uavs(page) -> dict[int, dict]:
    """Every UAV as the page shows it, by id."""
    return {u["id"]: u for u in page.evaluate(UAVS_JS) if u["phase"]}


def act(page, action: str) -> str:
    """Press an action's button, then the confirmation; the page's answer."""
    page.locator("#message").evaluate("m => { m.textContent = ''; m.setAttribute('data-message', ''); }")
    page.click(f'button[data-action="{action}"]')
    page.click("[data-confirm]")
    page.wait_for_function("() => document.querySelector('#message').textContent !== ''", timeout=15_000)
    return page.locator("#message").get_attribute("data-message") + ": " + page.locator("#message").inner_text()
