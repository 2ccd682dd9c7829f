"""Headless Chromium screenshots of HTML pages (Meshcat recordings), for tests and figures.

Uses Debian's ``chromium`` with the flags that work on a machine without a display or network
(software GL through SwiftShader, no background networking, a fresh profile).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from oac_drake.errors import OacError

CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome")


#: headless, no sandbox (root), and none of the background connections a closed network refuses
_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic")


def _target(url_or_path) -> str:
    """A URL as given, or a file path as a file:// URI."""
    target = str(url_or_path)
    if not target.startswith(("http://", "https://", "file://")):
        target = Path(target).resolve().as_uri()
    return target


def find_chromium() -> str | None:
    for name in CHROMIUM_CANDIDATES:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(url_or_path: str | Path, out_png: str | Path, *, width: int = 1024,
               height: int = 768, virtual_time_ms: int = 5000, timeout_s: float = 90.0, retries: int = 2) -> Path:
    """Render a page headless and write a PNG screenshot; raises OacError if chromium is missing
    or fails."""
    exe = find_chromium()
    if exe is None:
        raise OacError("headless screenshots need Debian's chromium (apt-get install chromium)")
    target = _target(url_or_path)
    out = Path(out_png).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    for attempt in range(retries + 1):
        try:
            return _screenshot_once(exe, target, out, width, height, virtual_time_ms, timeout_s)
        except subprocess.TimeoutExpired:
            if attempt == retries:
                raise OacError(f"chromium did not finish a screenshot of {target} within "
                               f"{timeout_s:.0f} s ({retries + 1} attempts)") from None
    raise AssertionError("unreachable")


def _screenshot_once(exe, target, out, width, height, virtual_time_ms, timeout_s) -> Path:
    with tempfile.TemporaryDirectory(prefix="oac_chromium_") as profile:
        cmd = [exe, *_FLAGS, "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
               f"--user-data-dir={profile}",
               f"--window-size={width},{height}", f"--virtual-time-budget={virtual_time_ms}",
               f"--screenshot={out}", target]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if not out.is_file():
        raise OacError(f"chromium wrote no screenshot of {target} (exit {proc.returncode}): "
                       f"{proc.stderr.strip()[-400:]}")
    return out


def dump_dom(url_or_path: str | Path, *, virtual_time_ms: int = 3000,
             timeout_s: float = 90.0) -> str:
    """The DOM of a page after headless chromium loaded and ran it (``--dump-dom``): what a
    browser made of the page, for tests. Raises OacError if chromium is missing or fails."""
    exe = find_chromium()
    if exe is None:
        raise OacError("headless chromium is needed (apt-get install chromium)")
    target = _target(url_or_path)
    with tempfile.TemporaryDirectory(prefix="oac_chromium_") as profile:
        cmd = [exe, *_FLAGS, f"--user-data-dir={profile}",
               f"--virtual-time-budget={virtual_time_ms}", "--dump-dom", target]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if proc.returncode != 0 or "<html" not in proc.stdout.lower():
        raise OacError(f"chromium could not load {target} (exit {proc.returncode}): "
                       f"{proc.stderr.strip()[-400:]}")
    return proc.stdout
