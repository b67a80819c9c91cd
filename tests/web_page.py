"""The browser side of the web picker's test: serve ``synva edit MESH --web`` in a child process,
start headless Chromium, and drive the page (read its state, click a pixel, press buttons).

Test code, not library code: ``tests/test_web.py`` and ``tools/web_picker_screenshot.py`` use it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synva_lite.errors import SynVAError, SynVAInputError


def serve_in_subprocess(mesh, out, *, port: int | None = None, timeout: float = 90.0):
    """Start ``synva edit MESH --web`` in a child process and wait until it listens.

    Parameters
    ----------
    mesh : str or Path
        The vessel surface file.
    out : str or Path
        The export folder.
    port : int, optional
        Default: a free port of 127.0.0.1.
    timeout : float
        Seconds to wait for the server.

    Returns
    -------
    proc : subprocess.Popen
        Terminate it when done (its output is captured in ``proc.stdout``).
    url : str

    Raises
    ------
    SynVAError
        When the server exits early (with its output) or does not listen in time.
    """
    import os
    import socket
    import subprocess
    import sys
    import time

    if port is None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "VTK_DEFAULT_OPENGL_WINDOW": "vtkEGLRenderWindow",
           "PYVISTA_OFF_SCREEN": "true"}
    proc = subprocess.Popen([sys.executable, "-m", "synva_lite.cli", "edit", str(mesh), "--web", "--port", str(port),
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise SynVAError(f"the picker server exited early: {proc.stdout.read()}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc, f"http://127.0.0.1:{port}/"
        time.sleep(0.3)
    proc.terminate()
    raise SynVAError(f"the picker server did not listen on port {port} within {timeout} s")


def headless_chromium(*, window_size=(1200, 900)):
    """A selenium driver of headless Chromium (Debian's ``chromium`` and ``chromium-driver`` packages).

    Parameters
    ----------
    window_size : (int, int)
        The browser window in CSS pixels (device scale factor 1).

    Returns
    -------
    selenium.webdriver.Chrome

    Raises
    ------
    SynVAInputError
        When selenium, the browser or its driver is missing, naming what to install.
    """
    import shutil

    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError as exc:
        raise SynVAInputError("selenium is not installed: pip install selenium") from exc
    binary = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    driver = shutil.which("chromedriver")
    if binary is None or driver is None:
        raise SynVAInputError("no headless browser: install Chromium and its driver (Debian: apt-get install "
                              "chromium chromium-driver)")
    opts = Options()
    opts.binary_location = binary
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={int(window_size[0])},{int(window_size[1])}", "--force-device-scale-factor=1"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(driver), options=opts)


class PickerPage:
    """Drive a served picker page in a browser: read its state, click a pixel of the view, press buttons.

    Parameters
    ----------
    url : str
        The page (``http://127.0.0.1:PORT/``).
    driver : selenium WebDriver or None
        None starts :func:`headless_chromium`; :meth:`close` quits it.
    timeout : float
        Seconds to wait for the page, a pick or a button's effect.
    """

    def __init__(self, url: str, driver=None, *, timeout: float = 60.0):
        from selenium.webdriver.common.by import By

        self._by, self.timeout = By, float(timeout)
        self._own = driver is None
        self.driver = headless_chromium() if driver is None else driver
        self.driver.get(url)
        self._wait_image(None)

    def _image(self):
        return self.driver.execute_script(
            "const i = document.querySelector('#view img');"
            "return i && i.complete && i.naturalWidth > 0 ? i.src : null;")

    def _wait_image(self, before):
        """Wait until the view shows a picture other than ``before`` (None: any picture)."""
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(self.driver, self.timeout).until(lambda d: (self._image() or before) != before)

    def state(self) -> dict:
        """The page's machine-readable state.

        Returns
        -------
        dict
            ``actions`` (a counter of handled events), ``last_pick`` (display pixel, window size,
            camera and picked point of the last click), ``ostium``, ``exported``, ``valid``,
            ``aneurysm_vertices``, ``error``.
        """
        import json

        txt = self.driver.execute_script("return document.getElementById('state').textContent")
        return json.loads(txt)

    def text(self, element_id: str) -> str:
        """The text of one element of the page.

        Parameters
        ----------
        element_id : str
            ``status``, ``error`` or ``exported``.

        Returns
        -------
        str
        """
        return self.driver.execute_script(f"return document.getElementById('{element_id}').textContent").strip()

    def view_rect(self):
        """Where the view is on the page.

        Returns
        -------
        (left, top, width, height) : floats, CSS pixels
        """
        return tuple(self.driver.execute_script(
            "const b = document.getElementById('view').getBoundingClientRect(); return [b.left, b.top, b.width, b.height];"))

    def click_view(self, x: int, y: int) -> dict:
        """Click the view and wait for the server to handle the click.

        Parameters
        ----------
        x, y : int
            CSS pixels from the view's top-left corner.

        Returns
        -------
        dict
            The new ``last_pick`` (its ``point`` is None for a click beside the vessel).
        """
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.support.ui import WebDriverWait

        el = self.driver.find_element(self._by.ID, "view")
        _, _, w, h = self.view_rect()
        n, img = self.state()["actions"], self._image()
        # selenium offsets count from the element's centre, in whole pixels
        ActionChains(self.driver).move_to_element_with_offset(el, int(x - w // 2), int(y - h // 2)).click().perform()
        WebDriverWait(self.driver, self.timeout).until(lambda d: self.state()["actions"] > n)
        if self.state()["last_pick"]["point"] is not None:
            self._wait_image(img)
        return self.state()["last_pick"]

    def press(self, button_id: str, until=None) -> dict:
        """Press a toolbar button (generate, export, clear, reset) and wait for the server to handle it.

        Then, unless the page reports an error, wait until ``until(state)`` holds and a new picture arrives.

        Parameters
        ----------
        button_id : {"generate", "export", "clear", "reset"}
        until : callable, optional
            A condition on :meth:`state`.

        Returns
        -------
        dict
            The state afterwards.
        """
        from selenium.webdriver.support.ui import WebDriverWait

        img, n = self._image(), self.state()["actions"]
        self.driver.find_element(self._by.ID, button_id).click()
        WebDriverWait(self.driver, self.timeout).until(lambda d: self.state()["actions"] > n)
        st = self.state()
        if until is not None and not st["error"]:
            WebDriverWait(self.driver, self.timeout).until(lambda d: until(self.state()))
        if not st["error"] and button_id not in ("export", "reset"):
            self._wait_image(img)
        return self.state()

    def screenshot(self, path=None):
        """A screenshot of the page.

        Parameters
        ----------
        path : str or Path, optional

        Returns
        -------
        str or (h, w, 3) uint8
            The path of the PNG written, or the image when no path is given.
        """
        png = self.driver.get_screenshot_as_png()
        if path is not None:
            Path(path).write_bytes(png)
            return str(path)
        import io

        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def close(self):
        """Quit the browser when this page started it."""
        if self._own:
            self.driver.quit()
