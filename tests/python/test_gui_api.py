"""`sgbot gui`'s JSON API through Starlette's test client, on a tiny generated dataset scene (a plate, a
fork and a knife) and on the same table as file frames: every endpoint, edits checked by the
validator (a refusal leaves the graph as it was), undo and redo, imagining and rearranging in the
worker thread (a second start refused), the move plan of the table from files (a stand-in grasp
planner: top-down at the cloud's centre), bad requests answered 4xx with a message, body size, paths."""

from __future__ import annotations

import json
import os
import threading
import time

import cv2
import numpy as np
import pytest
from starlette.testclient import TestClient  # needs httpx2 (with plain httpx it warns, an error here)

from sgbot.execute.grasp import Grasp
from sgbot.execute.plan import MovePlan
from sgbot.graph import Edge, SceneGraph, commonsense_graph, load_graph, validate
from sgbot.gui.api import create_app
from sgbot.gui.scene import dataset_scene, frames_scene
from sgbot.gui.session import Session
from sgbot.gui.work import Workbench
from sgbot.observe import GroundTruthSegmenter

pytestmark = pytest.mark.usefixtures("one_torch_thread")

JSON = {"content-type": "application/json"}
PLATE, FORK, KNIFE = 1, 2, 3  # scene_00001 of the tiny dataset (seed 4)


def make_tiny_dataset(root):
    """Two small scenes (160 x 120 renders); scene_00001 is a plate, a fork and a knife."""
    from sgbot.data import generate_dataset
    from sgbot.data.generate import GenerationConfig

    config = GenerationConfig(
        scenes=2, test=1, seed=4, width=160, height=120, min_objects=3, max_objects=4, instances=2
    )
    generate_dataset(root, config, progress=False)
    return root


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_tiny_dataset(tmp_path_factory.mktemp("gui") / "data")


@pytest.fixture(scope="module")
def scene(tiny):
    table = dataset_scene(str(tiny), "scene_00001")
    assert table.classes == {PLATE: "plate", FORK: "fork", KNIFE: "knife"}
    return table


@pytest.fixture(scope="module")
def imaginer(scene):
    """The shipped imagination, loaded once for the module."""
    return Workbench(scene).bot.load_imaginer()


@pytest.fixture(scope="module")
def files(scene):
    """The dataset scene's stored frames as a table from files (its masks, its table top)."""
    record = scene.record
    frames = [v.frame() for v in record.initial.views]
    table = frames_scene(
        frames, GroundTruthSegmenter(record.classes), name="rgb.png", table=scene.observation.table
    )
    assert table.classes == scene.classes and not table.simulated
    return table


def top_down(points, cls, table, *, obstacles=(), place=None, seed=0, num_threads=1, refuse=("knife",)):
    """A stand-in grasp planner: one top-down grasp at the cloud's centre, none for ``refuse``."""
    if cls in refuse:
        return []
    c = points.mean(axis=0)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach (z) straight down
    pose[:3, 3] = [c[0], c[1], points[:, 2].max() - 0.01]
    pre = pose.copy()
    pre[2, 3] += 0.1
    return [Grasp(pose, pre, 0.03, 0.9, "top")]


@pytest.fixture
def session(scene, imaginer, tmp_path):
    return Session(scene, tmp_path / "work", bench=Workbench(scene, imaginer=imaginer))


@pytest.fixture
def client(session):
    return TestClient(create_app(session, max_body=4096))


def edge(s, r, o):
    return {"subject": s, "relation": r, "object": o}


def graph_of(view):
    return SceneGraph.from_dict(view["graph"])


def wait(client, name, timeout=120.0):
    """Poll GET /api/<name> until its job is not running; the last answer."""
    end = time.time() + timeout
    while True:
        data = client.get(f"/api/{name}").json()
        if data["job"]["state"] != "running" or time.time() > end:
            return data
        time.sleep(0.05)


def is_png(response, shape=None):
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    image = cv2.imdecode(np.frombuffer(response.content, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    if shape is not None:
        assert image.shape[:2] == shape
    return image


def test_scene_page_and_observation(client, scene):
    info = client.get("/api/scene").json()
    assert info["kind"] == "dataset" and info["simulated"] and info["views"] == 2
    assert [(o["node"], o["cls"]) for o in info["objects"]] == [(1, "plate"), (2, "fork"), (3, "knife")]
    assert "right" in info["relations"] and "none" not in info["relations"]
    page = client.get("/")
    assert page.status_code == 200 and "/static/app.js" in page.text
    assert "script-src 'self'" in page.headers["content-security-policy"]
    assert client.get("/static/app.js").status_code == 200
    assert client.get("/api/scene").headers["cache-control"] == "no-store"
    is_png(client.get("/api/observation.png"), (120, 2 * 160 + 4))
    view = is_png(client.get("/api/observation/1.png"), (120, 160))
    rgb = np.asarray(scene.observation.frames[1].rgb)
    assert np.mean(view[:, :, ::-1] != rgb) > 0.01  # outlines and labels drawn over the view
    assert client.get("/api/observation/2.png").status_code == 404


def test_the_goal_starts_from_the_commonsense_graph_seen_from_the_viewer(client):
    view = client.get("/api/graph").json()
    want = commonsense_graph({0: "support_table", PLATE: "plate", FORK: "fork", KNIFE: "knife"})
    assert graph_of(view).same_structure(want)
    assert view["version"] == 0 and view["validation"]["ok"] and view["removed"] == []
    x = {n["id"]: n["x"] for n in view["nodes"]}
    assert x[FORK] < x[PLATE] < x[KNIFE]  # fork left of the plate, knife right of it
    keys = {e["key"]: e["support"] for e in view["edges"]}
    assert keys[f"{FORK}|left|{PLATE}"] is False and keys[f"{PLATE}|lying on|0"] is True


def test_change_an_edge_then_undo_and_redo(client):
    start = client.get("/api/graph").json()
    r = client.post(
        "/api/graph/edit", json={"op": "change", "edge": edge(FORK, "left", PLATE), "relation": "right"}
    )
    assert r.status_code == 200, r.text
    changed = r.json()
    g = graph_of(changed)
    assert g.has_edge(FORK, "right", PLATE) and not g.has_edge(FORK, "left", PLATE)
    assert changed["version"] == 1 and changed["undo"] == 1 and changed["redo"] == 0
    x = {n["id"]: n["x"] for n in changed["nodes"]}
    assert x[FORK] > x[PLATE]  # the diagram follows the edit
    undone = client.post("/api/graph/undo", headers=JSON).json()
    assert graph_of(undone).same_structure(graph_of(start)) and undone["redo"] == 1
    redone = client.post("/api/graph/redo", headers=JSON).json()
    assert graph_of(redone).same_structure(g)
    r = client.post("/api/graph/redo", headers=JSON)
    assert r.status_code == 409 and "nothing to redo" in r.json()["error"]
    reset = client.post("/api/graph/reset", headers=JSON).json()
    assert graph_of(reset).same_structure(graph_of(start)) and reset["undo"] == 2


@pytest.mark.parametrize(
    "body, bad",
    [
        # the same pair ordered both ways, once the fork is right of the plate
        ({"op": "add", "edge": edge(FORK, "left", PLATE)}, [(FORK, "right", PLATE), (FORK, "left", PLATE)]),
        # mutual: knife right plate and plate right knife
        (
            {"op": "add", "edge": edge(PLATE, "right", KNIFE)},
            [(KNIFE, "right", PLATE), (PLATE, "right", KNIFE)],
        ),
        # a support relation against an order relation of the same pair
        (
            {"op": "add", "edge": edge(FORK, "lying on", PLATE)},
            [(FORK, "right", PLATE), (FORK, "lying on", PLATE)],
        ),
    ],
)
def test_contradictory_edits_are_refused_with_the_validators_message(client, body, bad):
    client.post("/api/graph/edit", json={"op": "set", "phrase": "fork right of plate"}).raise_for_status()
    before = client.get("/api/graph").json()
    r = client.post("/api/graph/edit", json=body)
    assert r.status_code == 422, r.text
    # the oracle: the validator on the graph the edit would make
    g = graph_of(before)
    g.add_edge(*bad[-1])
    report = validate(g)
    assert not report.ok
    answer = r.json()
    assert report.errors[0].message in answer["error"] and answer["issues"]
    assert answer["edge"] == f"{bad[-1][0]}|{bad[-1][1]}|{bad[-1][2]}"
    after = client.get("/api/graph").json()
    assert after["graph"] == before["graph"] and after["version"] == before["version"]


@pytest.mark.parametrize(
    "body, status, words",
    [
        ("not json", 400, "not valid JSON"),
        ("[1, 2]", 400, "expected a JSON object"),
        ("", 400, "got nothing"),
        ('{"op": "explode"}', 400, "op: expected one of"),
        ('{"op": "add", "edge": [2, "left", 1], "colour": "red"}', 400, "unknown keys ['colour']"),
        ('{"op": "add", "edge": [2, "under", 1]}', 400, "unknown relation 'under'"),
        ('{"op": "add", "edge": ["2", "right", 1]}', 400, "expected an integer node id"),
        ('{"op": "add", "edge": [true, "right", 1]}', 400, "expected an integer node id"),
        ('{"op": "add", "edge": [2, "right"]}', 400, "expected {subject, relation, object}"),
        ('{"op": "add", "edge": [42, "right", 1]}', 404, "no node 42"),
        ('{"op": "remove", "edge": [3, "left", 1]}', 404, "is not in the goal graph"),
        ('{"op": "change", "edge": [2, "left", 1]}', 400, "needs 'relation'"),
        ('{"op": "change", "edge": [2, "left", 1], "relation": "left"}', 400, "already has relation"),
        ('{"op": "remove_node", "node": 0}', 400, "the table stays"),
        ('{"op": "remove_node", "node": 9}', 404, "no node 9"),
        ('{"op": "restore_node", "node": 9}', 404, "not an observed object"),
        ('{"op": "restore_node", "node": 2}', 409, "already in the goal graph"),
        ('{"op": "set", "phrase": "spoon left of teapot"}', 400, "phrase:"),
    ],
)
def test_malformed_and_unknown_edits_answer_4xx_and_change_nothing(client, body, status, words):
    before = client.get("/api/graph").json()
    r = client.post("/api/graph/edit", content=body.encode(), headers=JSON)
    assert r.status_code == status, r.text
    assert words in r.json()["error"]
    assert client.get("/api/graph").json()["graph"] == before["graph"]


def test_requests_must_be_json_and_small(client):
    assert client.post("/api/graph/edit", content=b'{"op": "x"}').status_code == 415  # no content type
    r = client.post("/api/graph/undo", headers={"content-type": "text/plain"})
    assert r.status_code == 415 and "application/json" in r.json()["error"]
    big = json.dumps({"op": "set", "phrase": "x" * 5000}).encode()
    r = client.post("/api/graph/edit", content=big, headers=JSON)
    assert r.status_code == 413 and "limit of 4096 bytes" in r.json()["error"]

    def chunks():  # no Content-Length: the limit holds while the body streams
        for _ in range(10):
            yield b" " * 1000

    r = client.post("/api/graph/edit", content=chunks(), headers=JSON)
    assert r.status_code == 413
    assert (
        client.get("/api/nothing").status_code == 404
        and "no such endpoint" in client.get("/api/x").json()["error"]
    )
    r = client.request("DELETE", "/api/graph")
    assert r.status_code in (404, 405) and "error" in r.json()


def test_take_a_node_off_the_table_and_put_it_back(client):
    start = graph_of(client.get("/api/graph").json())
    view = client.post("/api/graph/edit", json={"op": "remove_node", "node": FORK}).json()
    assert view["removed"] == [{"id": FORK, "cls": "fork"}]
    assert FORK not in graph_of(view) and all(FORK not in (e["subject"], e["object"]) for e in view["edges"])
    view = client.post("/api/graph/edit", json={"op": "restore_node", "node": FORK}).json()
    assert view["removed"] == [] and graph_of(view).same_structure(start)  # its edges came back too


def test_save_load_download_and_path_tricks(client, session, tmp_path):
    client.post("/api/graph/edit", json={"op": "set", "phrase": "fork right of plate"}).raise_for_status()
    saved = graph_of(client.get("/api/graph").json())
    r = client.post("/api/graph/save", json={"name": "goal.json"})
    assert r.status_code == 200 and r.json()["saved"] == ["goal.json", "goal.png"]
    assert load_graph(session.workdir / "goal.json").same_structure(saved)
    assert (session.workdir / "goal.png").read_bytes()[:4] == b"\x89PNG"
    assert [f["name"] for f in client.get("/api/files").json()["files"]] == ["goal.json"]
    assert SceneGraph.from_json(client.get("/api/graph.json").text).same_structure(saved)
    is_png(client.get("/api/graph.png"))
    client.post("/api/graph/reset", headers=JSON).raise_for_status()
    loaded = client.post("/api/graph/load", json={"name": "goal.json"}).json()
    assert graph_of(loaded).same_structure(saved)

    outside = tmp_path / "outside.json"
    outside.write_text("{}")
    os.symlink(outside, session.workdir / "link.json")
    before = sorted(p.name for p in tmp_path.iterdir())
    for name in [
        "../x.json",
        "/tmp/x.json",
        "a/b.json",
        "..json",
        "goal.txt",
        "",
        ".hidden.json",
        "x" * 90 + ".json",
        "goal.json\x00.png",
        "link.json",
        7,
        None,
    ]:
        for path in ("/api/graph/save", "/api/graph/load"):
            r = client.post(path, json={"name": name})
            assert r.status_code == 400, (path, name, r.text)
    assert sorted(p.name for p in tmp_path.iterdir()) == before and outside.read_text() == "{}"
    assert client.post("/api/graph/load", json={"name": "missing.json"}).status_code == 404
    assert client.post("/api/graph/save", json={"path": "goal.json"}).status_code == 400
    for path in ("/static/../api.py", "/static/%2e%2e/api.py", "/static/..%2fapi.py"):
        r = client.get(path)
        assert r.status_code == 404 or "create_app" not in r.text, path


def test_put_and_validate_graph_documents(client):
    doc = commonsense_graph({0: "support_table", PLATE: "plate", KNIFE: "knife"}).to_dict()
    view = client.put("/api/graph", json=doc).json()
    assert view["removed"] == [{"id": FORK, "cls": "fork"}]
    unseen = SceneGraph({0: "support_table", 7: "cup"}).to_dict()
    r = client.put("/api/graph", json=unseen)
    assert r.status_code == 422 and "not observed" in r.json()["error"]
    wrong = SceneGraph({0: "support_table", FORK: "cup"}).to_dict()
    assert "classes differ" in client.put("/api/graph", json=wrong).json()["error"]
    r = client.put("/api/graph", json={"objects": {"1": "spaceship"}, "relationships": []})
    assert r.status_code == 400 and "spaceship" in r.json()["error"]
    contradiction = SceneGraph(
        {PLATE: "plate", FORK: "fork"}, [(FORK, "left", PLATE), (FORK, "right", PLATE)]
    )
    report = client.post("/api/validate", json={"graph": contradiction.to_dict()}).json()
    assert not report["ok"] and report["issues"][0]["kind"] == "opposite" and not report["fits_table"]
    assert client.get("/api/graph").json()["removed"] == [{"id": FORK, "cls": "fork"}]  # unchanged
    current = client.post("/api/validate", headers=JSON).json()
    assert current["ok"] and current["fits_table"]
    assert client.post("/api/validate", json={"graf": {}}).status_code == 400


def test_imagine_honours_the_edited_edge(client):
    client.post(
        "/api/graph/edit", json={"op": "change", "edge": edge(FORK, "left", PLATE), "relation": "right"}
    ).raise_for_status()
    assert client.get("/api/imagine").json()["result"] is None
    r = client.post("/api/imagine", headers=JSON)
    assert r.status_code == 202 and r.json()["job"]["state"] == "running"
    data = wait(client, "imagine")
    assert data["job"]["state"] == "done", data["job"]
    result = data["result"]
    assert result["version"] == 1 and not result["stale"] and result["source"] == "sgbot"
    checks = {c["key"]: c["holds"] for c in result["checks"]}
    assert checks[f"{FORK}|right|{PLATE}"] is True
    boxes = {o["node"]: o["box"] for o in result["topdown"]["imagined"]}
    assert boxes[FORK][3] > boxes[PLATE][3]  # the imagined fork's centre is right of the plate's (+x)
    assert {o["node"] for o in result["topdown"]["observed"]} == {PLATE, FORK, KNIFE}
    client.post("/api/graph/undo", headers=JSON).raise_for_status()
    assert client.get("/api/imagine").json()["result"]["stale"] is True


def test_rearrange_runs_in_the_background_and_reports(client, session):
    client.post("/api/graph/edit", json={"op": "set", "phrase": "fork right of plate"}).raise_for_status()
    assert client.get("/api/rearrange").json()["result"] is None
    assert client.get("/api/rearrange/after.png").status_code == 404
    assert client.post("/api/rearrange", headers=JSON).status_code == 202
    data = wait(client, "rearrange")
    assert data["job"]["state"] == "done", data["job"]
    assert any(m.startswith("move 1: placing the") for m in data["job"]["messages"])
    result = data["result"]
    assert result["complete"] and result["moves"] == len(result["steps"]) > 0 and result["log"]
    assert {c["key"]: c["holds"] for c in result["checks"]}[f"{FORK}|right|{PLATE}"] is True
    boxes = session.bench.rearranged.boxes  # the simulator's final boxes: the fork is right of the plate
    assert boxes[FORK][3] > boxes[PLATE][3]
    for k, step in enumerate(result["steps"]):
        is_png(client.get(step["image"].split("?")[0]))
        assert step["index"] == k
    for name in ("before", "after", "view"):
        is_png(client.get(f"/api/rearrange/{name}.png"))
    assert client.get(f"/api/rearrange/step/{len(result['steps'])}.png").status_code == 404
    assert client.get("/api/rearrange/sideways.png").status_code == 404


class _SlowBench(Workbench):
    """A workbench whose rearrangement waits until the test lets it go."""

    def __init__(self, scene):
        super().__init__(scene, imaginer=_Failing())
        self.release = threading.Event()

    def rearrange(self, graph, version, report, **options):
        report("waiting for the test")
        assert self.release.wait(30)


class _Failing:
    def imagine(self, observation, graph):
        raise ValueError("the imagination is switched off in this test")


def test_a_second_start_while_one_runs_is_refused_politely(scene, tmp_path):
    bench = _SlowBench(scene)
    session = Session(scene, tmp_path, bench=bench)
    client = TestClient(create_app(session))
    assert client.post("/api/rearrange", headers=JSON).status_code == 202
    for name in ("rearrange", "imagine"):
        r = client.post(f"/api/{name}", headers=JSON)
        assert (
            r.status_code == 409
            and "busy rearranging" in r.json()["error"]
            and r.json()["running"] == "rearrange"
        )
    assert (
        client.post("/api/graph/edit", json={"op": "remove_node", "node": KNIFE}).status_code == 200
    )  # still responsive
    assert client.get("/api/rearrange").json()["job"]["message"] == "waiting for the test"
    bench.release.set()
    assert wait(client, "rearrange")["job"]["state"] == "done"
    assert client.post("/api/imagine", headers=JSON).status_code == 202
    failed = wait(client, "imagine")["job"]
    assert failed["state"] == "failed" and failed["error"] == "the imagination is switched off in this test"


def _files_client(files, imaginer, workdir, planner=top_down):
    session = Session(files, workdir, bench=Workbench(files, imaginer=imaginer, grasp_planner=planner))
    return session, TestClient(create_app(session))


def test_a_table_from_files_rearranges_by_its_move_plan(files, imaginer, tmp_path):
    session, client = _files_client(files, imaginer, tmp_path / "work")
    info = client.get("/api/scene").json()
    assert info["kind"] == "files" and info["rearrange"] == "plan"
    idle = client.get("/api/rearrange").json()
    assert idle["result"] is None and idle["mode"] == "plan" and idle["available"]
    for path in ("/api/rearrange/plan.json", "/api/rearrange/plan.png"):
        r = client.get(path)
        assert r.status_code == 404 and "no move plan" in r.json()["error"], path
    client.post("/api/graph/edit", json={"op": "set", "phrase": "fork right of plate"}).raise_for_status()
    assert client.post("/api/rearrange", headers=JSON).status_code == 202
    data = wait(client, "rearrange")
    assert data["job"]["state"] == "done", data["job"]
    messages = data["job"]["messages"]
    assert "imagining the goal scene" in messages  # imagined first: nothing was imagined yet
    assert "move 1: planning a grasp for the fork" in " ".join(messages)
    assert any(m.startswith("planned 1: fork (2), top grasp 3.0 cm wide") for m in messages)
    result = data["result"]
    assert result["kind"] == "plan" and result["frame"] == "table" and not result["stale"]
    # the stand-in refuses the knife: the fork is planned, the knife is reported with the reason
    assert [(m["order"], m["node"], m["cls"]) for m in result["plan"]] == [(1, FORK, "fork")]
    assert result["unplanned"] == [{"node": KNIFE, "cls": "knife", "reason": "no grasp fits"}]
    assert not result["complete"] and result["moves"] == 1
    assert any("knife" in line and "no grasp fits" in line for line in result["log"])
    # the oracle of the stand-in: the first grasp is at the fork's observed cloud centre (table frame)
    t = files.observation.table
    centre = files.observation.objects[FORK].points[:, :2].mean(axis=0) - [t.cx, t.cy]
    assert np.allclose(result["plan"][0]["from_cm"][:2], 100 * centre, atol=0.051)
    # once planned, the fork would be right of the plate (the edited edge)
    assert {c["key"]: c["holds"] for c in result["checks"]}[f"{FORK}|right|{PLATE}"] is True
    boxes = session.bench.planned.boxes
    assert boxes[FORK][3] > boxes[PLATE][3]

    r = client.get(result["download"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/json")
    assert 'filename="plan.json"' in r.headers["content-disposition"]
    assert r.content == (session.workdir / "plan.json").read_bytes()
    plan = MovePlan.from_json(json.loads(r.content))
    assert plan.to_json()["moves"] == json.loads(r.content)["moves"]  # the document round-trips
    for row, move in zip(result["plan"], plan.moves, strict=True):
        assert row["node"] == move.node and row["width_cm"] == round(100 * move.width, 1)
        assert np.allclose(row["from_cm"], 100 * move.grasp[:3, 3], atol=0.051)
        assert np.allclose(row["to_cm"], 100 * move.place[:3, 3], atol=0.051)
    assert plan.unplanned == result["unplanned"] and plan.log == result["log"]
    image = is_png(client.get(result["image"]))
    assert image.shape[0] > 300 and (session.workdir / "plan.png").is_file()
    assert client.get("/api/rearrange/before.png").status_code == 404  # the simulator's pictures: none
    # the plan's name is not a goal graph's: not listed, not saved over, not loaded
    assert [f["name"] for f in client.get("/api/files").json()["files"]] == []
    for path in ("/api/graph/save", "/api/graph/load"):
        r = client.post(path, json={"name": "plan.json"})
        assert r.status_code == 400 and "move plan" in r.json()["error"], path
    assert MovePlan.from_json(json.loads((session.workdir / "plan.json").read_text()))


def test_the_plan_download_serves_only_the_plan_file(files, imaginer, tmp_path, scene):
    session, client = _files_client(files, imaginer, tmp_path / "work")
    (tmp_path / "secret.json").write_text('{"secret": 1}')
    (session.workdir / "goal.json").write_text('{"goal": 1}')
    assert client.post("/api/rearrange", headers=JSON).status_code == 202
    assert wait(client, "rearrange")["job"]["state"] == "done"
    assert client.get("/api/rearrange/plan.json").status_code == 200
    for path in [
        "/api/rearrange/goal.json",
        "/api/rearrange/%2e%2e/secret.json",
        "/api/rearrange/..%2f..%2fsecret.json",
        "/api/rearrange/plan.json%00.png",
        "/api/rearrange/plan.json/..%2fgoal.json",
        "/api/rearrange/x/plan.json",
        "/api/rearrange/%2e%2e%2fgoal.png",
        "/api/rearrange/goal.png",
        "/api/rearrange/before.png",
    ]:
        r = client.get(path)
        assert 400 <= r.status_code < 500 and '"secret": 1' not in r.text and '"goal": 1' not in r.text, path
        assert r.json()["error"], path
    # a plan.json that leads out of the working folder is not followed
    (session.workdir / "plan.json").unlink()
    os.symlink(tmp_path / "secret.json", session.workdir / "plan.json")
    r = client.get("/api/rearrange/plan.json")
    assert r.status_code == 400 and "outside the working folder" in r.json()["error"]
    assert '"secret": 1' not in r.text
    (session.workdir / "plan.png").unlink()
    assert client.get("/api/rearrange/plan.png").status_code == 404
    # a dataset scene has no move plan to download
    dataset = TestClient(create_app(Session(scene, tmp_path / "other", bench=_SlowBench(scene))))
    assert dataset.get("/api/rearrange/plan.json").status_code == 404
    assert dataset.get("/api/rearrange/plan.png").status_code == 404


def test_a_second_plan_while_one_runs_is_refused(files, imaginer, tmp_path):
    release, planning = threading.Event(), threading.Event()

    def slow_planner(*args, **kwargs):
        planning.set()
        assert release.wait(30)
        return top_down(*args, **kwargs)

    session, client = _files_client(files, imaginer, tmp_path / "work", slow_planner)
    assert client.post("/api/rearrange", headers=JSON).status_code == 202
    assert planning.wait(60)  # the worker is inside the grasp planner
    for name in ("rearrange", "imagine"):
        r = client.post(f"/api/{name}", headers=JSON)
        assert r.status_code == 409 and "busy rearranging" in r.json()["error"], name
    running = client.get("/api/rearrange").json()
    assert running["job"]["state"] == "running" and "planning a grasp" in running["job"]["message"]
    assert client.get("/api/rearrange/plan.json").status_code == 404  # nothing written yet
    release.set()
    assert wait(client, "rearrange")["job"]["state"] == "done"
    assert client.post("/api/rearrange", headers=JSON).status_code == 202  # free again
    assert wait(client, "rearrange")["job"]["runs"] == 2


def test_only_the_bound_host_names_are_accepted(session):
    client = TestClient(
        create_app(session, allowed_hosts=["127.0.0.1", "localhost"]), base_url="http://127.0.0.1"
    )
    assert client.get("/api/scene").status_code == 200
    assert client.get("/api/scene", headers={"host": "evil.example"}).status_code == 400


def test_the_editor_refuses_a_graph_that_is_not_of_this_table(scene, tmp_path):
    with pytest.raises(ValueError, match="not observed"):
        Session(scene, tmp_path, graph=SceneGraph({0: "support_table", 9: "cup"}))
    g = commonsense_graph({0: "support_table", **scene.classes})
    g.add_edge(FORK, "right", PLATE)
    with pytest.raises(ValueError, match="refused by the validator"):
        Session(scene, tmp_path, graph=g)
    assert Edge(FORK, "left", PLATE) in g.edges


def test_support_edges_change_like_any_other(client):
    r = client.post(
        "/api/graph/edit",
        json={"op": "change", "edge": edge(PLATE, "lying on", 0), "relation": "standing on"},
    )
    assert r.status_code == 200, r.text
    assert graph_of(r.json()).has_edge(PLATE, "standing on", 0)
    r = client.post("/api/graph/edit", json={"op": "add", "edge": edge(0, "left", PLATE)})
    assert r.status_code == 422 and "table" in r.json()["error"]  # the table is no object to order


def test_an_obstacle_left_out_by_the_rules_can_be_kept_on_the_table():
    from sgbot.gui.commands import parse_edit
    from sgbot.gui.editor import GraphEditor

    editor = GraphEditor({1: "plate", 2: "fork", 4: "obstacle"})
    assert editor.removed() == [4]  # the commonsense rules take obstacles off the table
    editor.apply(parse_edit(editor.graph, {"op": "restore_node", "node": 4}))
    assert editor.removed() == [] and editor.graph.has_edge(4, "standing on", 0)  # the rules' support
    editor.undo()
    assert editor.removed() == [4] and editor.version == 2
