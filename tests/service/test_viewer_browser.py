"""The viewer in a real browser: Debian's headless Chromium, driven by selenium through Debian's
chromedriver, against the service run by uvicorn on 127.0.0.1 (a thread of this process).

Skipped, saying so, where chromium, chromium-driver or selenium is missing (.ci/run installs them).
``python -m tests.service.test_viewer_browser`` retakes the README's screenshot of the viewer.
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import tempfile
import threading
import time
from pathlib import Path

import httpx
import pytest
import uvicorn

from service.app import create_app
from service.settings import Settings
from tests.service.test_readme_examples import EXAMPLES

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None or CHROMEDRIVER is None,
    reason="the browser test needs Debian's chromium and chromedriver: apt-get install chromium chromium-driver",
)
# The flags that work in this sandbox and on CI (root, no GPU, no network beyond the loopback).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")
SCREENSHOT = Path(__file__).resolve().parents[2] / "service" / "static" / "viewer-panda.png"
DONE = ("plotted", "problem", "page-error", "error")  # body[data-state] once the page has finished
PANELS = ("positions", "velocities", "accelerations", "jerks", "torques")


class Server:
    """The app under uvicorn on 127.0.0.1 and a free port, in a thread, with one solver worker."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        app = create_app(Settings(workers=1, max_queue=4, solve_timeout_s=30.0))
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)
        self.thread.start()

    def wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(self.url + "/readyz", timeout=2.0).status_code == 200:
                    return
            time.sleep(0.05)
        raise AssertionError(f"the service at {self.url} was not ready after {timeout} s")

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(30)
        self.sock.close()


def chromium(width: int = 1400, height: int = 1200):
    webdriver = pytest.importorskip("selenium.webdriver", reason="the browser test needs selenium (the test extra)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tempfile.mkdtemp(prefix='topp-chromium-')}")
    options.add_argument(f"--window-size={width},{height}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # An explicit driver path: selenium would otherwise look for (and try to download) one.
    return webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))


@pytest.fixture(scope="module")
def page():
    server = Server()  # its worker warms up while the browser starts
    browser = None
    try:
        browser = chromium()
        server.wait_ready()
        yield browser, server.url
    finally:
        if browser is not None:
            browser.quit()
        server.stop()


def wait_done(browser, timeout: float = 60.0) -> str:
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(browser, timeout).until(lambda b: b.find_element("tag name", "body").get_attribute("data-state")
                                          in DONE)
    return browser.find_element("tag name", "body").get_attribute("data-state")


def console_errors(browser) -> list[str]:
    """What the browser logged at warning or above, except the 422 answers the test asked for."""
    return [entry["message"] for entry in browser.get_log("browser")
            if entry["level"] in ("WARNING", "SEVERE") and not (
                entry["source"] == "network" and "/v1/trajectories" in entry["message"] and "422" in entry["message"])]


def drawn_lines(browser, panel: str) -> int:
    """Line traces plotly drew in a panel: SVG paths with a non-empty outline."""
    paths = browser.find_elements("css selector", f"#plot-{panel} .scatterlayer .trace path.js-line")
    return sum(1 for p in paths if len(p.get_attribute("d") or "") > 10)


def test_readme_example_is_solved_and_plotted(page):
    browser, url = page
    browser.get(url + "/viewer?example=1")  # the Panda through three waypoints
    state = wait_done(browser)
    errors = browser.find_element("id", "page-errors")
    assert state == "plotted", f"{state}: {errors.text} {browser.find_element('id', 'status').text}"
    for panel in PANELS:
        # 7 joints, plus a dashed line at each limit that is in view
        assert drawn_lines(browser, panel) >= 7, panel
    worst = browser.find_elements("css selector", "#plot-accelerations .scatterlayer .trace path.point")
    assert len(worst) == 1  # check.worst.acceleration, marked
    assert drawn_lines(browser, "phase") == 2  # s_dot and s_dot_max
    assert "1.07591 s" in browser.find_element("id", "summary").text
    assert not errors.is_displayed()
    assert console_errors(browser) == []


def test_a_422_is_shown_next_to_the_field_it_names(page):
    from selenium.webdriver.support.ui import Select

    browser, url = page
    if not browser.current_url.startswith(url + "/viewer"):  # else the page of the test before serves
        browser.get(url + "/viewer")
    box = browser.find_element("id", "request")
    box.clear()
    box.send_keys('{"waypoints": [[0, 0], [1, 0.5]], "limits": {"velocity": [1, -1], "acceleration": 2}}')
    browser.find_element("id", "send").click()
    assert wait_done(browser) == "problem"
    note = browser.find_element("css selector", '.field-error[data-pointer="/limits/velocity/1"]')
    assert "greater than 0" in note.text
    line = note.find_element("xpath", "preceding-sibling::span[contains(@class, 'json-line')][1]")
    assert '"velocity": [1, -1]' in line.text  # right after the field's line

    errors = next(k + 1 for k, e in enumerate(EXAMPLES) if e.section == "Errors")  # README "Errors": infeasible
    Select(browser.find_element("id", "example")).select_by_value(str(errors))
    assert wait_done(browser) == "problem"
    note = browser.find_element("css selector", '.field-error[data-pointer="/limits/torque"]')
    assert "too small to hold the path" in note.text
    assert all(not p.is_displayed() for p in browser.find_elements("css selector", ".panel"))
    assert console_errors(browser) == []


def test_a_sparse_grids_phase_plane_is_the_motions_curve(page):
    """A linear path's closed form has at most three stages a run: the phase plane draws s_dot^2's
    quadratic within each stage (not lines between the 5 points) and the maximum velocity curve as
    its points."""
    browser, url = page
    if not browser.current_url.startswith(url + "/viewer"):
        browser.get(url + "/viewer")
    box = browser.find_element("id", "request")
    box.clear()
    box.send_keys('{"waypoints": [[0, 0], [0.5, 0.2], [1.0, 0.0]], "interpolation": "linear", '
                  '"limits": {"velocity": 1, "acceleration": 2}, "include_grid": true}')
    browser.find_element("id", "send").click()
    assert wait_done(browser) == "plotted"
    assert drawn_lines(browser, "phase") == 1  # s_dot; s_dot_max as points
    line = browser.find_element("css selector", "#plot-phase .scatterlayer .trace path.js-line").get_attribute("d")
    assert line.count("L") >= 40, line  # 4 stages read at 16 points each
    points = browser.find_elements("css selector", "#plot-phase .scatterlayer .trace path.point")
    assert len(points) == 5  # the grid's points: two triangles (the speed limit is not reached), the corner shared
    assert console_errors(browser) == []


def main() -> None:  # pragma: no cover - run by hand to retake the README's screenshot
    server = Server()
    browser = chromium(1400, 1000)
    try:
        server.wait_ready()
        browser.get(server.url + "/viewer?example=1")
        assert wait_done(browser) == "plotted"
        # the whole page: its content's height plus what the window has around the viewport
        height = browser.execute_script(
            "return Math.ceil(document.getElementById('results').getBoundingClientRect().bottom + window.scrollY)"
            " + 16 + (window.outerHeight - window.innerHeight)")
        browser.set_window_size(1400, height)
        time.sleep(1.0)  # the panels follow the new size
        browser.save_screenshot(str(SCREENSHOT))
        print(f"wrote {SCREENSHOT} ({SCREENSHOT.stat().st_size} bytes)")
    finally:
        browser.quit()
        server.stop()


if __name__ == "__main__":
    main()
