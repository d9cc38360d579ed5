# SPDX-License-Identifier: BSD-3-Clause
"""Every page in headless Chromium against a live server: it loads with no failed request and no request off the
machine (Chrome's performance log lists every request), its screenshot is not blank, and its charts draw."""

from __future__ import annotations

import io
import json
import shutil
import time
from pathlib import Path
from urllib.parse import urlparse

import httpx
import pytest
from matplotlib.image import imread

from ..conftest import LiveServer

pytestmark = pytest.mark.browser
CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
DATA = Path(__file__).resolve().parents[1] / "data" / "nhtsa-10146"
LOCAL = {"127.0.0.1", "localhost"}

if not (CHROMIUM and DRIVER):
    pytest.skip(
        "needs chromium and chromedriver (apt-get install -y chromium chromium-driver)", allow_module_level=True
    )

webdriver = pytest.importorskip("selenium.webdriver")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from service.kit.migrations import upgrade

    url = "sqlite:///" + str(tmp_path_factory.mktemp("browser") / "browser.db")
    upgrade(url)
    srv = LiveServer(url, CRASHLPM_WORKERS="2").start()
    try:
        yield srv.url
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def browser():
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--window-size=1280,1400",
    ):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def resources(server):
    """One of everything a page shows: two runs (one with crush elements), a pulse, a calibration, a study."""
    with httpx.Client(base_url=server, timeout=120) as c:
        paper = c.post("/v1/simulations?wait=true", json={"name": "paper"}).json()
        crash = c.post("/v1/simulations?wait=true", json={"preset": "barrier-four-mass"}).json()
        files = [("header", ("v10146.EV5", (DATA / "v10146.EV5").read_bytes(), "text/plain"))]
        files += [
            ("channels", (f"v10146.{ch}", (DATA / f"v10146.{ch}").read_bytes(), "text/plain")) for ch in ("093", "094")
        ]
        pulse = c.post("/v1/pulses", files=files).json()
        cal = c.post(
            "/v1/calibrations?wait=true",
            json={
                "name": "camry",
                "pulse_id": pulse["id"],
                "channels": ["093", "094"],
                "preset": "camry-2018-sdof",
                "target": "crush",
                "window": {"start": 0.0, "end": 0.1},
                "parameters": [
                    {"path": "model.elements.front_structure.stiffness", "lower": 1e5, "upper": 5e6, "initial": 3e5}
                ],
            },
        ).json()
        study = c.post(
            "/v1/studies?wait=true",
            json={
                "kind": "sensitivity",
                "preset": "paper-2026",
                "n": 64,
                "parameters": [
                    {"path": "impact.peak_force", "lower": 36000, "upper": 108000},
                    {"path": "vehicle.chassis.damping", "lower": 2500, "upper": 7500},
                ],
            },
        ).json()
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            cal = c.get(f"/v1/calibrations/{cal['id']}").json()
            study = c.get(f"/v1/studies/{study['id']}").json()
            if cal["done"] and study["done"]:
                break
            time.sleep(0.2)
        assert cal["state"] == "succeeded" and study["state"] == "succeeded", (cal, study)
    return {"paper": paper["id"], "crash": crash["id"], "pulse": pulse["id"], "cal": cal["id"], "study": study["id"]}


def requests_of(driver) -> tuple[list[str], list[str]]:
    """(every requested URL, every failed one) since the last read of the performance log."""
    urls, failed, ids = [], [], {}
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            ids[msg["params"]["requestId"]] = msg["params"]["request"]["url"]
            urls.append(msg["params"]["request"]["url"])
        elif msg["method"] == "Network.loadingFailed" and not msg["params"].get("canceled"):
            failed.append(ids.get(msg["params"]["requestId"], "?") + ": " + msg["params"].get("errorText", ""))
        elif msg["method"] == "Network.responseReceived" and msg["params"]["response"]["status"] >= 400:
            failed.append(f"{msg['params']['response']['url']}: {msg['params']['response']['status']}")
    return urls, failed


def visit(driver, url: str, ready: str, timeout: float = 30.0):
    """Load ``url`` and wait until the JavaScript condition ``ready`` holds; then check its requests and pixels."""
    driver.get_log("performance")  # drop what came before
    driver.get(url)
    deadline = time.monotonic() + timeout
    while not driver.execute_script(f"return Boolean({ready});"):
        assert time.monotonic() < deadline, f"{url}: {ready} never held"
        time.sleep(0.1)
    time.sleep(0.3)  # late image loads
    urls, failed = requests_of(driver)
    off = [
        u for u in urls if urlparse(u).scheme in ("http", "https", "ws", "wss") and urlparse(u).hostname not in LOCAL
    ]
    assert not off, f"{url} asked for {off}"
    assert not failed, f"{url}: {failed}"
    errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, errors
    img = imread(io.BytesIO(driver.get_screenshot_as_png()))
    assert img[..., :3].std() > 0.05, f"{url}: blank screenshot"
    return urls


IMAGES_LOADED = "Array.from(document.images).every(i => i.complete && i.naturalWidth > 0)"
CHARTS_DRAWN = "document.querySelectorAll('.chart').length > 0 && " + (
    "Array.from(document.querySelectorAll('.chart')).every(c => c.dataset.drawn === '1' && c.querySelector('canvas'))"
)


def test_swagger_ui_lists_the_operations(browser, server):
    visit(browser, server + "/docs", "document.querySelectorAll('.opblock').length > 20")
    text = browser.find_element("css selector", "#swagger-ui").text
    assert "/v1/simulations" in text and "/v1/simulations/{sim_id}/plot" in text


def test_redoc_lists_the_operations(browser, server):
    visit(browser, server + "/redoc", "document.querySelectorAll('[data-section-id^=\"operation\"]').length > 20")


def test_landing_and_run_list(browser, server, resources):
    visit(browser, server + "/", IMAGES_LOADED)
    assert "paper-2026" in browser.page_source and resources["paper"] in browser.page_source
    visit(browser, server + "/simulations?state=succeeded", IMAGES_LOADED)
    assert resources["crash"] in browser.page_source


@pytest.mark.parametrize("which", ["paper", "crash"])
def test_a_simulation_page_shows_its_plots_and_charts(browser, server, resources, which):
    urls = visit(browser, f"{server}/simulations/{resources[which]}", f"{IMAGES_LOADED} && {CHARTS_DRAWN}")
    assert sum("/plot?" in u for u in urls) == 4
    assert len(browser.find_elements("css selector", ".chart canvas")) == 3
    assert "max_displacement" in browser.page_source


def test_pulse_calibration_compare_and_study_pages(browser, server, resources):
    visit(browser, f"{server}/pulses/{resources['pulse']}", f"{IMAGES_LOADED} && {CHARTS_DRAWN}")
    visit(browser, f"{server}/calibrations/{resources['cal']}?units=engineering", IMAGES_LOADED)
    assert "r_squared" in browser.page_source
    both = f"{resources['paper']},{resources['crash']}"
    visit(
        browser,
        f"{server}/compare?simulations={both}&channel=chassis.acceleration",
        f"{IMAGES_LOADED} && {CHARTS_DRAWN}",
    )
    urls = visit(browser, f"{server}/studies/{resources['study']}", f"{IMAGES_LOADED} && {CHARTS_DRAWN}")
    assert {"kind=tornado", "kind=sobol", "kind=scatter"} <= {q for u in urls for q in urlparse(u).query.split("&")}


def test_pages_read_with_javascript_off(server, resources):
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        opts.add_argument(arg)
    opts.add_experimental_option("prefs", {"profile.managed_default_content_settings.javascript": 2})
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        driver.get(f"{server}/simulations/{resources['paper']}")
        deadline = time.monotonic() + 20
        while True:
            imgs = driver.find_elements("css selector", "img.plot")
            loaded = [i for i in imgs if int(i.get_attribute("naturalWidth") or 0) > 0]
            if len(loaded) == 4 or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert len(loaded) == 4
        assert not driver.find_elements("css selector", ".chart canvas")  # no script ran
        assert "max_displacement" in driver.page_source
    finally:
        driver.quit()
