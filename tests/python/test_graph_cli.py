"""The ``graph`` commands end to end (in-process through main(), and once as python -m)."""

import json
import os
import subprocess
import sys
from pathlib import Path

from sgbot.cli.main import build_parser, main
from sgbot.graph import Edge, load_graph

DATA = Path(__file__).resolve().parents[1] / "data" / "graph"
PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main(["graph", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_frame_adds_graph_with_funcs():
    parser = build_parser(["graph"])
    args = parser.parse_args(["graph", "check", "x.json"])
    assert callable(args.func) and args.file == "x.json"
    for cmd in (
        ["commonsense", "plate"],
        ["draw", "f", "--png", "o.png"],
        ["edit", "f", "--set", "a left of b"],
    ):
        assert callable(parser.parse_args(["graph", *cmd]).func)


def test_commonsense_prints_json_and_draws(capsys, tmp_path):
    png = tmp_path / "g.png"
    code, out, err = run(capsys, "commonsense", "plate", "fork", "knife", "obstacle", "--png", str(png))
    assert code == 0
    d = json.loads(out)
    assert d["objects"] == {"0": "plate", "1": "fork", "2": "knife"}
    assert [1, 0, 1, "left"] in d["relationships"] and [2, 0, 2, "right"] in d["relationships"]
    assert "obstacle (id 3)" in err
    assert png.read_bytes()[:8] == PNG


def test_commonsense_with_output(capsys, tmp_path):
    for flag in ("-o", "--out", "--output"):  # one flag, three spellings
        out_file = tmp_path / f"goal{flag}.json"
        code, out, _ = run(capsys, "commonsense", "bowl", "tablespoon", flag, str(out_file))
        assert code == 0 and out == ""
        assert Edge(1, "close by", 0) in load_graph(out_file).edges


def test_commonsense_errors(capsys, tmp_path):
    code, _, err = run(capsys, "commonsense", "plate", "spork")
    assert code == 2 and "unknown class 'spork'" in err
    bad = tmp_path / "rules.json"
    bad.write_text('{"extends": "default", "row": "flying"}')
    code, _, err = run(capsys, "commonsense", "plate", "--rules", str(bad))
    assert code == 2 and "flying" in err


def test_check(capsys):
    code, out, _ = run(capsys, "check", str(DATA / "goal_plate.json"))
    assert code == 0 and "5 nodes, 4 edges; ok" in out
    code, out, _ = run(capsys, "check", str(DATA / "contradictions.json"))
    assert code == 1 and "[opposite]" in out and "[mutual]" in out and "fork(id 1) left plate(id 0)" in out
    code, out, _ = run(capsys, "check", str(DATA / "broken.json"), "--json")
    rep = json.loads(out)
    assert (
        code == 1
        and not rep["ok"]
        and {i["kind"] for i in rep["issues"]} == {"unknown_class", "unknown_relation", "relation_mismatch"}
    )
    code, _, err = run(capsys, "check", "/nonexistent.json")
    assert code == 2 and "cannot read" in err


def test_edit_in_order_with_patch(capsys, tmp_path):
    out_file = tmp_path / "edited.json"
    code, _, err = run(
        capsys,
        "edit",
        str(DATA / "goal_plate.json"),
        "--set",
        "fork right of plate",
        "--remove",
        "knife right of plate",
        "--add",
        "knife left of plate",
        "--add-node",
        "bowl=9",
        "--set",
        "bowl behind plate",
        "-o",
        str(out_file),
    )
    assert code == 0, err
    g = load_graph(out_file)
    assert (
        Edge(1, "right", 0) in g.edges and Edge(2, "left", 0) in g.edges and Edge(9, "behind", 0) in g.edges
    )
    assert "removed 'fork(id 1) left plate(id 0)'" in err
    assert g.node(1).attributes["instance"] == "fork_007"  # attributes survive edits
    code, out, _ = run(
        capsys, "edit", str(DATA / "goal_plate.json"), "--patch", str(DATA / "patch_fixture.json")
    )
    assert code == 0 and json.loads(out)["objects"]["7"] == "bowl"


def test_invalid_edit_writes_nothing_unless_forced(capsys, tmp_path):
    out_file = tmp_path / "bad.json"
    code, _, err = run(
        capsys, "edit", str(DATA / "goal_plate.json"), "--add", "fork right of plate", "-o", str(out_file)
    )
    assert code == 1 and not out_file.exists() and "[opposite]" in err and "nothing was written" in err
    code, _, _ = run(
        capsys,
        "edit",
        str(DATA / "goal_plate.json"),
        "--add",
        "fork right of plate",
        "-o",
        str(out_file),
        "--force",
    )
    assert code == 1 and out_file.exists()


def test_edit_input_errors(capsys):
    code, _, err = run(capsys, "edit", str(DATA / "goal_plate.json"), "--set", "cup left of bowl")
    assert code == 2 and "edit #1" in err and "no bowl" in err
    code, _, err = run(capsys, "edit", str(DATA / "goal_plate.json"))
    assert code == 2 and "nothing to do" in err


def test_draw_and_solve(capsys, tmp_path):
    png = tmp_path / "d.png"
    code, _, _ = run(capsys, "draw", str(DATA / "goal_plate.json"), "--png", str(png), "--layout", "circle")
    assert code == 0 and png.read_bytes()[:8] == PNG
    sizes = tmp_path / "sizes.json"
    sizes.write_text(
        json.dumps(
            {
                "0": [0.26, 0.26, 0.02],
                "1": [0.03, 0.19, 0.015],
                "2": [0.025, 0.21, 0.012],
                "3": [0.03, 0.13, 0.015],
                "4": [0.09, 0.08, 0.1],
                "8": [0.1, 0.1, 0.1],
            }
        )
    )
    lay_png = tmp_path / "lay.png"
    code, out, err = run(
        capsys, "solve", str(DATA / "goal_plate.json"), "--sizes", str(sizes), "--png", str(lay_png)
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["unsatisfied"] == [] and d["off_table"] == [8] and len(d["boxes"]["0"]) == 7
    assert lay_png.read_bytes()[:8] == PNG
    code, _, err = run(capsys, "draw", str(DATA / "goal_plate.json"), "--png", str(tmp_path / "no" / "x.png"))
    assert code == 2 and "does not exist" in err


def test_python_dash_m(tmp_path):
    env = dict(os.environ)
    root = Path(__file__).resolve().parents[2]
    env["PYTHONPATH"] = str(root / "python") + os.pathsep + env.get("PYTHONPATH", "")
    r = subprocess.run(
        [sys.executable, "-m", "sgbot", "graph", "commonsense", "cup", "teaspoon"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["relationships"] == [[1, 0, 5, "close by"]]
    r = subprocess.run(
        [sys.executable, "-m", "sgbot", "graph", "--help"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert r.returncode == 0 and "graph" in r.stdout
