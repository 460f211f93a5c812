"""`sgbot gui` end to end in a real browser: headless Chromium (Debian's `chromium`) driven by Selenium
through Debian's `chromium-driver`.  The page is served by uvicorn on a free local port; the mouse
changes "fork left of plate" to "fork right of plate", a contradicting edge is refused beside it,
Imagine shows the fork imagined right of the plate, Rearrange runs the simulator, and the page is
saved as a screenshot.  Skipped only when Chromium or its driver is not installed.

The README's picture (docs/images/gui.png) is this flow on a scene of the v2 dataset:

    PYTHONPATH=python .venv/bin/python tests/python/test_gui_browser.py --data /work/data/sgbot \\
        --scene scene_00045 --out docs/images/gui.png
"""

from __future__ import annotations

import argparse
import shutil
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")

pytestmark = [
    pytest.mark.skipif(
        CHROMIUM is None or DRIVER is None,
        reason="headless Chromium is not installed (apt-get install chromium chromium-driver)",
    ),
    pytest.mark.usefixtures("one_torch_thread"),
]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Served:
    """uvicorn serving an app on 127.0.0.1 in a background thread (``with`` stops it)."""

    def __init__(self, app):
        import uvicorn

        self.port = free_port()
        self.server = uvicorn.Server(
            uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning")
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    def __enter__(self):
        self.thread.start()
        end = time.time() + 30
        while not self.server.started:
            assert time.time() < end and self.thread.is_alive(), "uvicorn did not start"
            time.sleep(0.05)
        return f"http://127.0.0.1:{self.port}/"

    def __exit__(self, *exc):
        self.server.should_exit = True
        self.thread.join(10)


def browser(width=1600, height=1250):
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={width},{height}",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(DRIVER), options=options)


def drive(driver, url, fork, plate, *, timeout=120):
    """The user's flow on the page (module docstring); returns what the page showed."""
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as seen
    from selenium.webdriver.support.ui import Select, WebDriverWait

    wait = WebDriverWait(driver, timeout)
    css = lambda selector: wait.until(seen.presence_of_element_located((By.CSS_SELECTOR, selector)))  # noqa: E731
    mouse = lambda element: ActionChains(driver).move_to_element(element).click().perform()  # noqa: E731
    driver.get(url)
    css("body[data-ready='1']")
    mouse(css(f".edge-label[data-edge='{fork}|left|{plate}']"))  # the mouse on the edge's label
    wait.until(seen.visibility_of_element_located((By.ID, "editor")))
    Select(driver.find_element(By.ID, "edge-relation")).select_by_value("right")
    mouse(driver.find_element(By.ID, "edge-change"))
    css(f".edge-label[data-edge='{fork}|right|{plate}']")
    # a contradicting new edge (fork left of plate again): refused, its message beside it, nothing changed
    mouse(css(f".node[data-node='{fork}']"))
    mouse(css(f".node[data-node='{plate}']"))
    Select(css("#edge-relation")).select_by_value("left")
    mouse(driver.find_element(By.ID, "edge-add"))
    refusal = css("#graph .refusal").text
    assert not driver.find_elements(By.CSS_SELECTOR, f".edge-label[data-edge='{fork}|left|{plate}']")
    mouse(driver.find_element(By.ID, "edge-cancel"))
    mouse(driver.find_element(By.ID, "imagine"))
    css("#imagine-status[data-state='done']")
    imagined = driver.find_element(By.CSS_SELECTOR, f"#checks li[data-key='{fork}|right|{plate}']")
    x = {
        n: float(css(f"#topdown polygon.imagined[data-node='{n}']").get_attribute("data-cx"))
        for n in (fork, plate)
    }
    mouse(driver.find_element(By.ID, "rearrange"))
    css("#rearrange-status[data-state='done']")
    wait.until(
        lambda d: d.execute_script(
            "return [...document.querySelectorAll('#pictures img, #steps img')].every(i => i.complete && i.naturalWidth > 0)"
        )
    )
    final = driver.find_element(By.CSS_SELECTOR, f"#final-checks li[data-key='{fork}|right|{plate}']")
    return {
        "refusal": refusal,
        "imagined_holds": "holds" in imagined.get_attribute("class"),
        "imagined_x": x,
        "status": driver.find_element(By.ID, "rearrange-status").text,
        "steps": len(driver.find_elements(By.CSS_SELECTOR, "#steps figure")),
        "final_holds": "holds" in final.get_attribute("class"),
        "log": driver.find_element(By.ID, "action-log").text,
    }


def session_app(data, scene_id, workdir):
    from sgbot.gui.api import create_app
    from sgbot.gui.scene import dataset_scene
    from sgbot.gui.session import Session

    scene = dataset_scene(str(data), scene_id)
    ids = {cls: n for n, cls in sorted(scene.classes.items(), reverse=True)}
    return create_app(Session(scene, workdir)), ids["fork"], ids["plate"]


def test_edit_imagine_and_rearrange_in_headless_chromium(tmp_path):
    from sgbot.data import generate_dataset
    from sgbot.data.generate import GenerationConfig

    data = tmp_path / "data"  # the tiny dataset of test_gui_api: scene_00001 is a plate, a fork and a knife
    config = GenerationConfig(
        scenes=2, test=1, seed=4, width=160, height=120, min_objects=3, max_objects=4, instances=2
    )
    generate_dataset(data, config, progress=False)
    app, fork, plate = session_app(data, "scene_00001", tmp_path / "work")
    driver = browser()
    try:
        with Served(app) as url:
            shown = drive(driver, url, fork, plate)
            shot = tmp_path / "gui.png"
            assert driver.save_screenshot(str(shot))
        # the refused edit's 422 is the one failed request the flow expects
        logs = [
            e
            for e in driver.get_log("browser")
            if e["level"] == "SEVERE" and "status of 422" not in e["message"]
        ]
    finally:
        driver.quit()
    assert "contradiction" in shown["refusal"], shown["refusal"]
    assert shown["imagined_holds"] and shown["imagined_x"][fork] > shown["imagined_x"][plate]
    assert shown["status"].startswith("complete"), shown["status"]
    assert shown["steps"] >= 1 and shown["final_holds"] and "fork" in shown["log"]
    assert shot.read_bytes()[:4] == b"\x89PNG" and shot.stat().st_size > 20_000
    assert not logs, logs  # no script error, no failed request


def main(argv=None) -> int:
    """Make the README's screenshot (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--scene", required=True)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as work:
        app, fork, plate = session_app(args.data, args.scene, Path(work))
        driver = browser(1500, 1560)
        try:
            with Served(app) as url:
                print(drive(driver, url, fork, plate))
                driver.execute_script("window.scrollTo(0, 0)")
                driver.save_screenshot(args.out)
        finally:
            driver.quit()
    from PIL import Image  # matplotlib's dependency: 256 colours keep the README's picture small

    Image.open(args.out).convert("RGB").quantize(256, dither=Image.Dither.NONE).save(args.out, optimize=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
