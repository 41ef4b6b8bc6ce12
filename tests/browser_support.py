"""A real headless browser for the player tests: Debian's Chromium driven by Playwright.

Chromium comes from the system (``apt-get install chromium``, /usr/bin/chromium): Playwright is
launched with ``executable_path``, never with a browser it downloads itself. WebGL without a
GPU runs on SwiftShader. Every session has a new empty profile (``--user-data-dir``).

What a page does is recorded: console errors (with the frame they came from) and every request
that is not ``file:``, ``blob:``, ``data:`` or ``about:`` (those are aborted, so a test never
reaches a network).
"""

from __future__ import annotations

import base64
import io
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from conftest import missing_tool, require_module

CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
]  # fmt: skip

LOCAL = ("file:", "blob:", "data:", "about:")


def chromium_path() -> str:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    missing_tool("program 'chromium' not on PATH; apt-get install chromium chromium-driver")
    raise AssertionError  # unreachable


@dataclass
class PageLog:
    """What the pages of a session did: console errors and requests leaving the machine."""

    errors: list[tuple[str, str]] = field(default_factory=list)  # (frame url, text)
    remote: list[tuple[str, str]] = field(default_factory=list)  # (frame url, request url)

    def clear(self) -> None:
        self.errors.clear()
        self.remote.clear()


class Browser:
    """One Chromium for a test module (``with Browser() as b: page = b.page()``)."""

    def __init__(self, width: int = 1000, height: int = 800, allow: tuple[str, ...] = ()) -> None:
        self.allow = LOCAL + tuple(allow)  # URL prefixes let through (a local Jupyter server)
        sync_api = require_module("playwright.sync_api", "pip install playwright (the test extra)")
        self._exe = chromium_path()
        self._pw = sync_api.sync_playwright().start()
        self._profile = tempfile.mkdtemp(prefix="smplmocap-chromium-")
        try:
            self.context = self._pw.chromium.launch_persistent_context(
                self._profile, executable_path=self._exe, args=CHROMIUM_ARGS, headless=True,
                viewport={"width": width, "height": height}, device_scale_factor=1,
            )  # fmt: skip
        except Exception:
            self._pw.stop()
            shutil.rmtree(self._profile, ignore_errors=True)
            raise
        self.log = PageLog()
        self.context.route("**/*", self._route)

    def _route(self, route: Any) -> None:
        req = route.request
        if req.url.startswith(self.allow):
            route.continue_()
            return
        frame = req.frame.url if req.frame else "?"
        self.log.remote.append((frame, req.url))
        route.abort()

    def page(self) -> Any:
        page = self.context.new_page()

        def on_console(msg: Any) -> None:
            if msg.type == "error":
                self.log.errors.append((str(msg.location.get("url", "")), msg.text))

        page.on("console", on_console)
        page.on("pageerror", lambda exc: self.log.errors.append((page.url, str(exc))))
        return page

    def close(self) -> None:
        try:
            self.context.close()
        finally:
            self._pw.stop()
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


STATE = "(document.getElementById('smplmocap-player') || {dataset: {}}).dataset.state"


def wait_ready(frame: Any, timeout: float = 60.0) -> None:
    """Wait until the player in ``frame`` (a page or an iframe's frame) has drawn, or failed."""
    frame.wait_for_function(f"['ready', 'error'].includes({STATE})", timeout=timeout * 1000)
    state = frame.evaluate(STATE)
    if state != "ready":
        hud = frame.evaluate("document.querySelector('.smp-hud').textContent")
        raise AssertionError(f"player failed: {hud}")


def player_frames(page: Any) -> list[Any]:
    """The frames of the page's players (iframes with srcdoc, in document order)."""
    return [h.content_frame() for h in page.query_selector_all("iframe.smplmocap-player")]


def snapshot(frame: Any) -> np.ndarray:
    """(H, W, 3) uint8: the player's canvas as drawn now (its own pixels, no HUD)."""
    from PIL import Image

    url = frame.evaluate("window.smplmocapPlayer.snapshot()")
    data = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def body_mask(img: np.ndarray, threshold: int = 12) -> np.ndarray:
    """(H, W) bool: the body's pixels, told by colour. The body is orange-brown (red well above
    blue), the background blue-grey and the floor and its grid grey (red at most a few levels
    above blue), the skeleton green."""
    rgb = img.astype(np.int16)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return ((r - b) > threshold) & (r >= g)


def skeleton_mask(img: np.ndarray) -> np.ndarray:
    """(H, W) bool: the skeleton overlay's green pixels."""
    rgb = img.astype(np.int16)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return (g - r > 60) & (g - b > 60)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return float(np.logical_and(a, b).sum() / union) if union else 1.0


def shots_dir() -> str | None:
    """Where to keep screenshots for a person to look at (``SMPLMOCAP_TEST_SHOTS``), or None."""
    d = os.environ.get("SMPLMOCAP_TEST_SHOTS")
    if d:
        os.makedirs(d, exist_ok=True)
    return d


def save_png(img: np.ndarray, name: str) -> None:
    d = shots_dir()
    if d:
        from PIL import Image

        Image.fromarray(img).save(os.path.join(d, name))


def wait_until(check: Any, timeout: float, step: float = 0.1) -> bool:
    """Poll ``check()`` until true or ``timeout`` seconds pass; returns the last result."""
    end = time.monotonic() + timeout
    while True:
        ok = bool(check())
        if ok or time.monotonic() > end:
            return ok
        time.sleep(step)
