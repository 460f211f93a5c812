"""`sgbot gui` end to end in a real browser: headless Chromium (Debian's `chromium`) driven by Selenium
through Debian's `chromium-driver`.  The page is served by uvicorn on a free local port; the mouse
changes "fork left of plate" to "fork right of plate", a contradicting edge is refused beside it,
Imagine shows the fork imagined right of the plate, Rearrange runs the simulator, and the page is
saved as a screenshot.  The same table seen from files gets "Plan moves" instead: the moves listed,
the one no grasp fits (a stand-in planner refuses the knife) named, the plan's picture and its
``plan.json`` served.  Skipped only when Chromium or its driver is not installed.

The README's pictures are these flows on a scene of the v2 dataset (docs/images/gui.png: the
simulator; docs/images/gui_plan.png: the scene's stored views written as RGB, 16-bit depth, K.json
and T.json files and opened as ``sgbot gui --rgb ... --depth ... --intrinsics ... --extrinsics ...``
opens them, the geometric segmenter, the default grasp planner):

    PYTHONPATH=python .venv/bin/python tests/python/test_gui_browser.py --data /work/data/sgbot \\
        --scene scene_00045 --out docs/images/gui.png
    PYTHONPATH=python .venv/bin/python tests/python/test_gui_browser.py --data /work/data/sgbot \\
        --scene scene_00045 --files --out docs/images/gui_plan.png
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


def drive_plan(driver, url, *, timeout=120):
    """ "Plan moves" on a table from files; returns what the page showed."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions as seen
    from selenium.webdriver.support.ui import WebDriverWait

    wait = WebDriverWait(driver, timeout)
    css = lambda selector: wait.until(seen.presence_of_element_located((By.CSS_SELECTOR, selector)))  # noqa: E731
    driver.get(url)
    css("body[data-ready='1']")
    label = driver.find_element(By.ID, "rearrange").text
    driver.find_element(By.ID, "rearrange").click()
    css("#rearrange-status[data-state='done']")
    css("#plan-picture img")
    wait.until(
        lambda d: d.execute_script(
            "const i = document.querySelector('#plan-picture img'); return i.complete && i.naturalWidth > 0"
        )
    )
    link = driver.find_element(By.ID, "plan-download").get_attribute("href")
    document = driver.execute_async_script(
        "const done = arguments[arguments.length - 1]; fetch(arguments[0]).then(r => r.json()).then(done, e => done(String(e)))",
        link,
    )
    rows = driver.find_elements(By.CSS_SELECTOR, "#plan-moves tbody tr")
    return {
        "label": label,
        "title": driver.find_element(By.ID, "rearrange-title").text,
        "status": driver.find_element(By.ID, "rearrange-status").text,
        "rows": [[td.text for td in r.find_elements(By.TAG_NAME, "td")] for r in rows],
        "unplanned": [li.text for li in driver.find_elements(By.CSS_SELECTOR, "#unplanned li")],
        "plan": document,
        "log": driver.find_element(By.ID, "action-log").text,
    }


def files_table(scene):
    """A dataset scene's stored frames as a table from files (its masks and table top)."""
    from sgbot.gui.scene import frames_scene
    from sgbot.observe import GroundTruthSegmenter

    record = scene.record
    frames = [v.frame() for v in record.initial.views]
    return frames_scene(
        frames,
        GroundTruthSegmenter(record.classes),
        name=f"{scene.name} frames",
        table=scene.observation.table,
    )


def write_frames(record, folder):
    """A record's initial views as the files a user hands ``sgbot gui``: ``{rgb, depth, intrinsics,
    extrinsics}`` lists of paths (RGB PNG, depth in millimetres as a 16-bit PNG, K.json, T.json)."""
    import json

    import cv2
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    paths = {"rgb": [], "depth": [], "intrinsics": [], "extrinsics": []}
    for k, view in enumerate(record.initial.views):
        f = view.frame()
        names = {
            "rgb": f"rgb{k}.png",
            "depth": f"depth{k}.png",
            "intrinsics": f"K{k}.json",
            "extrinsics": f"T{k}.json",
        }
        cv2.imwrite(str(folder / names["rgb"]), f.rgb[:, :, ::-1])
        cv2.imwrite(str(folder / names["depth"]), np.round(f.depth * 1000).astype(np.uint16))
        K = f.K
        (folder / names["intrinsics"]).write_text(
            json.dumps({"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2]})
        )
        (folder / names["extrinsics"]).write_text(json.dumps({"T_world_camera": f.T_world_camera.tolist()}))
        for key, name in names.items():
            paths[key].append(str(folder / name))
    return paths


def file_app(data, scene_id, workdir):
    """The app of a dataset scene's views written to files and opened as ``sgbot gui`` opens files."""
    from sgbot.data import load_dataset
    from sgbot.gui.api import create_app
    from sgbot.gui.scene import file_scene
    from sgbot.gui.session import Session

    record = load_dataset(data, allow_incomplete=True).scene(scene_id)
    paths = write_frames(record, Path(workdir) / "frames")
    scene = file_scene(paths["rgb"], paths["depth"], paths["intrinsics"], paths["extrinsics"])
    return create_app(Session(scene, Path(workdir) / "work"))


def session_app(data, scene_id, workdir, *, files=False, grasp_planner=None):
    """The app of a dataset scene (or, ``files``: its frames as a table from files); the fork's and
    the plate's node ids."""
    from sgbot.gui.api import create_app
    from sgbot.gui.scene import dataset_scene
    from sgbot.gui.session import Session

    scene = dataset_scene(str(data), scene_id)
    ids = {cls: n for n, cls in sorted(scene.classes.items(), reverse=True)}
    if files:
        scene = files_table(scene)
    session = Session(scene, workdir, grasp_planner=grasp_planner)
    return create_app(session), ids.get("fork"), ids.get("plate")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny dataset of test_gui_api: scene_00001 is a plate, a fork and a knife."""
    from sgbot.data import generate_dataset
    from sgbot.data.generate import GenerationConfig

    data = tmp_path_factory.mktemp("gui_browser") / "data"
    config = GenerationConfig(
        scenes=2, test=1, seed=4, width=160, height=120, min_objects=3, max_objects=4, instances=2
    )
    generate_dataset(data, config, progress=False)
    return data


def severe(driver, expected=()):
    """The browser's errors, those with an ``expected`` text left out."""
    return [
        e
        for e in driver.get_log("browser")
        if e["level"] == "SEVERE" and not any(x in e["message"] for x in expected)
    ]


def test_edit_imagine_and_rearrange_in_headless_chromium(tiny, tmp_path):
    app, fork, plate = session_app(tiny, "scene_00001", tmp_path / "work")
    driver = browser()
    try:
        with Served(app) as url:
            shown = drive(driver, url, fork, plate)
            shot = tmp_path / "gui.png"
            assert driver.save_screenshot(str(shot))
        logs = severe(driver, ["status of 422"])  # the refused edit's 422 is the one failed request expected
    finally:
        driver.quit()
    assert "contradiction" in shown["refusal"], shown["refusal"]
    assert shown["imagined_holds"] and shown["imagined_x"][fork] > shown["imagined_x"][plate]
    assert shown["status"].startswith("complete"), shown["status"]
    assert shown["steps"] >= 1 and shown["final_holds"] and "fork" in shown["log"]
    assert shot.read_bytes()[:4] == b"\x89PNG" and shot.stat().st_size > 20_000
    assert not logs, logs  # no script error, no failed request


def top_down(points, cls, table, *, obstacles=(), place=None, seed=0, num_threads=1):
    """A stand-in grasp planner (as in test_gui_api): top-down at the cloud's centre; none for knives."""
    import numpy as np

    from sgbot.execute.grasp import Grasp

    if cls == "knife":
        return []
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [*points[:, :2].mean(axis=0), points[:, 2].max() - 0.01]
    pre = pose.copy()
    pre[2, 3] += 0.1
    return [Grasp(pose, pre, 0.03, 0.9, "top")]


def test_plan_moves_of_a_table_from_files_in_headless_chromium(tiny, tmp_path):
    app, fork, _ = session_app(tiny, "scene_00001", tmp_path / "work", files=True, grasp_planner=top_down)
    driver = browser(1400, 1100)
    try:
        with Served(app) as url:
            shown = drive_plan(driver, url)
        logs = severe(driver)
    finally:
        driver.quit()
    assert shown["label"] == "Plan moves" and shown["title"].startswith("Move plan"), shown
    assert shown["status"].startswith("not complete"), shown["status"]
    assert shown["rows"] and shown["rows"][0][:4] == ["1", f"fork ({fork})", "top", "3.0 cm"], shown["rows"]
    assert len(shown["unplanned"]) == 1 and "knife" in shown["unplanned"][0], shown["unplanned"]
    plan = shown["plan"]
    assert isinstance(plan, dict) and plan["schema"] == "sgbot.move_plan", plan
    assert [m["node"] for m in plan["moves"]] == [fork] and len(shown["rows"]) == len(plan["moves"])
    assert "no grasp fits" in shown["log"]
    assert (tmp_path / "work" / "plan.json").is_file() and (tmp_path / "work" / "plan.png").is_file()
    assert not logs, logs


def main(argv=None) -> int:
    """Make the README's screenshot (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True)
    p.add_argument("--scene", required=True)
    p.add_argument(
        "--files", action="store_true", help="the scene's frames as a table from files: Plan moves"
    )
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as work:
        if args.files:
            app = file_app(args.data, args.scene, work)
        else:
            app, fork, plate = session_app(args.data, args.scene, Path(work))
        driver = browser(1500, 1900 if args.files else 1560)
        try:
            with Served(app) as url:
                print(drive_plan(driver, url) if args.files else drive(driver, url, fork, plate))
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
