"""Helpers of the ``usdanim draw`` tests: a server on a free port over a copy of the built scene, an HTTP
client for its API, and a headless Chromium that draws strokes as real pointer drags."""

from __future__ import annotations

import json
import os
import shutil
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
ARTIFACTS = ROOT / "test-artifacts"


def copy_stage(built: Path, dst: Path) -> Path:
    """scene.usda and layers/ of a build, copied to ``dst`` (so that shots written there touch no other test)."""
    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy(built / "scene.usda", dst / "scene.usda")
    shutil.copytree(built / "layers", dst / "layers")
    return dst / "scene.usda"


class Client:
    """JSON calls to a running draw server: ``call`` returns (HTTP status, parsed body)."""

    def __init__(self, url: str) -> None:
        self.url = url

    def call(self, method: str, path: str, body: object = None, raw: bytes | None = None,
             url: str | None = None) -> tuple[int, dict]:  # fmt: skip
        data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
        req = urllib.request.Request((url or self.url) + path, data=data, method=method)
        req.add_header("Content-Type", "application/json")
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                payload = r.read()
                status = r.status
        except urllib.error.HTTPError as e:
            payload, status = e.read(), e.code
        try:
            return status, json.loads(payload)
        except (json.JSONDecodeError, UnicodeDecodeError):
            return status, {"raw": payload}


def chrome_driver(fast_input: bool = True):
    """Headless Chromium (Debian's chromium + chromedriver) with software WebGL2. ``fast_input``: frames are not
    held to the display's rate, so that a scripted drag of 100 pointer moves takes 2 s instead of 6 (tests); the
    benchmark leaves it off to time the page as a browser shows it."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    args = ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader", "--window-size=1600,1000", "--disable-background-networking",
            "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
    if fast_input:
        args += ["--disable-gpu-vsync", "--disable-frame-rate-limit"]
    for arg in args:
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)


def chrome():
    """``chrome_driver()``, or skip with the reason where the browser is not installed."""
    if not Path("/usr/bin/chromium").exists() or not Path("/usr/bin/chromedriver").exists():
        if os.environ.get("CI"):
            raise AssertionError("CI must run the browser tests: make test installs chromium and chromium-driver")
        pytest.skip("Debian's chromium and chromium-driver are not installed (make test installs them as root)")
    pytest.importorskip("selenium.webdriver")
    return chrome_driver()


def wait_for(driver, script: str, timeout: float = 30.0):
    """Poll ``return <script>`` in the page until it is truthy; its value."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = driver.execute_script(f"return {script}")
        if value:
            return value
        time.sleep(0.05)
    shown = driver.execute_script("return document.getElementById('status').textContent")
    raise AssertionError(f"page never had {script!r}; it says {shown!r}; console: {driver.get_log('browser')}")


def screenshot(driver, path: Path, tries: int = 3) -> None:
    """Save a screenshot of the page to ``path``: a look for a person, not what a test asserts. Software WebGL on
    a loaded 2-core machine can keep the renderer from answering chromedriver's screenshot within its 10 s; a
    second try after the page had a moment then answers (a fresh-clone CI run failed on the first)."""
    from selenium.common.exceptions import TimeoutException

    for attempt in range(tries):
        try:
            driver.save_screenshot(str(path))
            return
        except TimeoutException:
            if attempt == tries - 1:
                raise
            time.sleep(2.0)


def drag(driver, canvas, points: np.ndarray) -> None:
    """Press, drag through ``points`` (n, 2) image pixels of the canvas's view, release: real pointer events."""
    from selenium.webdriver.common.action_chains import ActionChains

    rect = driver.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.width, r.height];", canvas)
    w, h = driver.execute_script("return [arguments[0].width, arguments[0].height];", canvas)
    css = np.round(np.asarray(points, dtype=np.float64) * [rect[0] / w, rect[1] / h]).astype(int)
    actions = ActionChains(driver, duration=5)
    actions.move_to_element_with_offset(canvas, int(css[0, 0] - rect[0] / 2), int(css[0, 1] - rect[1] / 2))
    actions.click_and_hold()
    for a, b in zip(css[:-1], css[1:], strict=True):
        if np.any(b != a):
            actions.move_by_offset(int(b[0] - a[0]), int(b[1] - a[1]))
    actions.release()
    actions.perform()
