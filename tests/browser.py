"""Render a local HTML file in real headless Chromium, for tests.

Drives Debian's ``/usr/bin/chromium`` through ``/usr/bin/chromedriver`` with
selenium (packages ``chromium`` and ``chromium-driver``; selenium from PyPI).
Nothing is downloaded: the browser and driver paths are given explicitly, so
selenium's own driver manager is never used.

API
---
``CHROMIUM``, ``CHROMEDRIVER``
    Paths of the browser and the driver, or ``None`` when missing.
``require_chromium() -> tuple[str, str]``
    Both paths; when one is missing (or selenium is not installed) call
    ``pytest.skip`` -- or ``pytest.fail`` when the environment variable
    ``CI`` is ``"true"``.
``Browser(width=1366, height=900, timeout=60.0)``
    A headless session (context manager) with a fresh ``--user-data-dir``;
    ``Browser.render(path, *, wait_for=PLOTLY_READY, evaluate=None)`` opens
    the file, waits until ``wait_for`` (a JavaScript function body) is true,
    and returns a ``Rendered``: the page text, the console log, errors thrown
    in the page, values of ``evaluate`` scripts and a PNG screenshot of the
    whole page.
``render(path, **kw) -> Rendered``
    The same in a browser of its own.
``image_stats(png_bytes) -> dict``
    Size, number of distinct colours and share of non-white pixels of a PNG.
"""

from __future__ import annotations

import io
import os
import shutil
import tempfile
from dataclasses import dataclass, field

import pytest


def _find(name: str, default: str) -> str | None:
    if os.path.exists(default):
        return default
    return shutil.which(name)


CHROMIUM: str | None = _find("chromium", "/usr/bin/chromium")
CHROMEDRIVER: str | None = _find("chromedriver", "/usr/bin/chromedriver")

#: Chromium flags: headless, sandbox off (root in a container), no network chatter.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", "--no-default-browser-check", "--disable-extensions",
         "--hide-scrollbars", "--force-device-scale-factor=1",
         # WebGL (plotly's 3D view) on the CPU, since the GPU is disabled.
         "--enable-unsafe-swiftshader", "--use-angle=swiftshader")

#: True once every plotly figure of the page has been drawn.
PLOTLY_READY = ("return !!window.Plotly && document.querySelectorAll('.plotly-graph-div').length > 0 && "
                "Array.from(document.querySelectorAll('.plotly-graph-div'))"
                ".every(function (d) { return d._fullLayout && d.querySelector('.main-svg'); });")

# Collects errors thrown in the page (uncaught and unhandled rejections) before any script runs.
_ERROR_HOOK = """
window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push(String(e.message || e) + ' at ' + (e.filename || '') + ':' + (e.lineno || ''));
});
window.addEventListener('unhandledrejection', function (e) {
  window.__errors.push('unhandled rejection: ' + String(e.reason));
});
"""


def require_chromium() -> tuple[str, str]:
    """Paths of chromium and chromedriver; skip the test (fail on CI) when missing."""
    missing = []
    if CHROMIUM is None:
        missing.append("chromium (Debian package chromium)")
    if CHROMEDRIVER is None:
        missing.append("chromedriver (Debian package chromium-driver)")
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium (pip install selenium)")
    if missing:
        msg = "browser test needs " + ", ".join(missing)
        if os.environ.get("CI") == "true":
            pytest.fail(msg + " -- required on CI")
        pytest.skip(msg)
    return CHROMIUM, CHROMEDRIVER


@dataclass
class Rendered:
    """What the browser made of a page.

    Attributes
    ----------
    text : str
        The visible text of the body.
    console : list of dict
        Browser console entries (``level``, ``message``).
    errors : list of str
        Errors thrown in the page.
    screenshot : bytes
        PNG of the whole page.
    values : dict
        Results of the ``evaluate`` expressions given to :func:`render`.
    """

    text: str
    console: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    screenshot: bytes = b""
    values: dict = field(default_factory=dict)

    @property
    def severe(self) -> list:
        """Console entries of level SEVERE (JavaScript errors, failed loads)."""
        return [e for e in self.console if e.get("level") == "SEVERE"]


class Browser:
    """A headless Chromium session that can render several pages (context manager).

    Parameters
    ----------
    width, height : int
        Window size in CSS pixels; screenshots cover the whole page height.
    timeout : float
        Seconds to wait for a page load or for ``wait_for``.
    """

    def __init__(self, width: int = 1366, height: int = 900, timeout: float = 60.0):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        chromium, driver_path = require_chromium()
        self.width, self.height, self.timeout = width, height, timeout
        self._profile = tempfile.mkdtemp(prefix="laserpose-chromium-")
        opts = webdriver.ChromeOptions()
        opts.binary_location = chromium
        for f in FLAGS:
            opts.add_argument(f)
        opts.add_argument(f"--user-data-dir={self._profile}")
        opts.add_argument(f"--window-size={width},{height}")
        opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        try:
            self.driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=opts)
        except BaseException:
            shutil.rmtree(self._profile, ignore_errors=True)
            raise
        self.driver.set_page_load_timeout(timeout)
        self.driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": _ERROR_HOOK})

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Quit the browser and remove its profile."""
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self._profile, ignore_errors=True)

    def render(self, path: str, *, wait_for: str = PLOTLY_READY, evaluate: dict | None = None) -> Rendered:
        """Open ``path`` and collect what a person would see.

        Parameters
        ----------
        path : str
            A local HTML file.
        wait_for : str
            JavaScript function body returning true once the page is ready.
        evaluate : dict, optional
            ``{name: JavaScript function body}`` run after the page is ready.

        Returns
        -------
        Rendered
            The console entries are those logged while this page was open.
        """
        from selenium.webdriver.support.ui import WebDriverWait

        d = self.driver
        d.get_log("browser")  # drop entries of an earlier page
        d.set_window_size(self.width, self.height)
        d.get("file://" + os.path.abspath(path))
        WebDriverWait(d, self.timeout).until(lambda x: x.execute_script(wait_for))
        full = int(d.execute_script("return document.documentElement.scrollHeight;"))
        d.set_window_size(self.width, max(self.height, min(full, 16000)))
        d.execute_script("window.dispatchEvent(new Event('resize'));")
        WebDriverWait(d, self.timeout).until(lambda x: x.execute_script(wait_for))
        d.execute_script("return new Promise(function (r) { setTimeout(r, 500); });")
        values = {k: d.execute_script(js) for k, js in (evaluate or {}).items()}
        shot = d.get_screenshot_as_png()
        text = d.execute_script("return document.body.innerText;")
        errors = d.execute_script("return window.__errors || [];")
        console = d.get_log("browser")
        return Rendered(text=text, console=console, errors=errors, screenshot=shot, values=values)


def render(path: str, *, width: int = 1366, height: int = 900, wait_for: str = PLOTLY_READY,
           timeout: float = 60.0, evaluate: dict | None = None) -> Rendered:
    """Open ``path`` in a fresh headless Chromium and collect what a person would see.

    Parameters
    ----------
    path : str
        A local HTML file.
    width, height : int
        Window size in CSS pixels; the screenshot covers the whole page height.
    wait_for : str
        JavaScript function body returning true once the page is ready.
    timeout : float
        Seconds to wait for the page and for ``wait_for``.
    evaluate : dict, optional
        ``{name: JavaScript function body}`` run after the page is ready.

    Returns
    -------
    Rendered
    """
    with Browser(width, height, timeout) as b:
        return b.render(path, wait_for=wait_for, evaluate=evaluate)


def image_stats(png: bytes | str) -> dict:
    """Simple measures of a PNG to tell a drawn picture from a blank one.

    Parameters
    ----------
    png : bytes or str
        PNG data, or the path of a PNG file.

    Returns
    -------
    dict
        ``width``, ``height``, ``colors`` (distinct RGB colours, counted on a
        sample of at most about 1e6 pixels) and ``ink`` (share of pixels that
        are not near-white).
    """
    import numpy as np
    from matplotlib import image as mpimg

    data = png if isinstance(png, bytes) else open(png, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    img = mpimg.imread(io.BytesIO(data), format="png")
    if img.dtype != np.uint8:
        img = np.round(img * 255).astype(np.uint8)
    if img.ndim == 2:
        img = np.stack([img] * 3, axis=-1)
    rgb = img[..., :3]
    h, w = rgb.shape[:2]
    step = max(1, int((h * w / 1e6) ** 0.5))
    sample = rgb[::step, ::step].reshape(-1, 3).astype(np.int64)
    colors = len(np.unique(sample[:, 0] << 16 | sample[:, 1] << 8 | sample[:, 2]))
    ink = float(np.mean(np.any(sample < 235, axis=1)))
    return {"width": w, "height": h, "colors": colors, "ink": ink}
