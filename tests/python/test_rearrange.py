"""`sgbot rearrange` on a dataset scene towards a user-edited goal graph (imagined from that graph, the
edited edge checked on the final table), and the end-to-end example script (its edited edge too)."""

from __future__ import annotations

import functools
import subprocess
import sys
from pathlib import Path

import pytest

from sgbot.cli import rearrange as rearrange_command
from sgbot.cli.main import main
from sgbot.graph import Edge, load_graph, satisfied, save_graph
from sgbot.graph.phrases import resolve_node

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from sgbot.data import generate_dataset, load_dataset
    from sgbot.data.generate import GenerationConfig

    root = tmp_path_factory.mktemp("rearrange") / "data"
    generate_dataset(
        root,
        GenerationConfig(
            scenes=2, test=1, seed=4, width=160, height=120, min_objects=3, max_objects=4, instances=2
        ),
        progress=False,
    )
    return load_dataset(root)


def test_rearrange_a_dataset_scene_towards_an_edited_graph(tiny, tmp_path, capsys, monkeypatch):
    """The fork moves to the other side of the plate: the imagination is given the edited graph
    (no --oracle, whose goal ignores it), every object is placed (exit 0) and the edited edge holds
    between the simulator's final boxes.  scene_00001 (plate, fork, knife); on scene_00000 the
    teapot does not reach its goal in 3 tries (4.4 cm off), so that scene exits 1."""
    scene = tiny.scene_ids()[1]
    record = tiny.scene(scene)
    start, edited = tmp_path / "goal.json", tmp_path / "edited.json"
    save_graph(record.goal_spec, start)
    assert main(["graph", "edit", str(start), "--set", "fork right of plate", "-o", str(edited)]) == 0
    graph = load_graph(edited)
    fork, plate = resolve_node(graph, "fork"), resolve_node(graph, "plate")
    edge = Edge(fork, "right", plate)
    assert edge in graph.edges and Edge(fork, "left", plate) not in graph.edges

    runs = []
    real = rearrange_command.rearrange_scene

    @functools.wraps(real)
    def keep(*args, **kwargs):  # the command's own result, for the final boxes
        runs.append(real(*args, **kwargs))
        return runs[-1]

    monkeypatch.setattr(rearrange_command, "rearrange_scene", keep)
    argv = ["rearrange", "--data", str(tiny.root), "--scene", scene, "--graph", str(edited)]
    rc = main([*argv, "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"{scene}:" in out and "0 failed; complete: True" in out
    (result,) = runs
    goal = result.run.goal
    assert goal.source == "sgbot" and edge in goal.graph.edges  # imagined from the edited graph
    report = satisfied(graph, result.final_boxes, table=result.table)
    (check,) = [c for c in report.checks if c.edge == edge]
    assert check.holds, f"{graph.describe_edge(edge)} does not hold on the final table"
    assert (tmp_path / "out" / "action_log.txt").read_text().strip()
    assert (tmp_path / "out" / "after.png").stat().st_size > 0


def test_rearrange_errors_name_the_problem(tiny, tmp_path, capsys):
    assert main(["rearrange", "--data", str(tiny.root), "--scene", "scene_99999", "--oracle"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sgbot rearrange: error: ") and "scene_99999" in err
    bad = tmp_path / "bad.json"
    bad.write_text('{"objects": {"0": "support_table", "42": "fork"}, "relationships": []}')
    argv = ["rearrange", "--data", str(tiny.root), "--scene", tiny.scene_ids()[0], "--graph", str(bad)]
    assert main([*argv, "--oracle"]) == 2
    assert "42" in capsys.readouterr().err


def _run_example(tmp_path, seed):
    return subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "rearrange.py"),
            "--seed",
            str(seed),
            "--set",
            "teaspoon left of cup",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_the_example_script_runs_end_to_end(tmp_path):
    proc = _run_example(tmp_path, 7)
    # exit 1 says "not complete or an edited edge broken": here the cup, placed against the teaspoon,
    # misses the place tolerance's 12 degrees three times (matching cups: issue 17) while the edit holds
    assert proc.returncode in (0, 1), proc.stdout[-2000:] + proc.stderr[-2000:]
    assert proc.returncode == 0 or "complete: False" in proc.stdout, proc.stdout[-2000:]
    assert "added 'teaspoon(id 2) left cup(id 1)'" in proc.stdout
    verdicts = [line for line in proc.stdout.splitlines() if line.startswith("edited edge")]
    assert verdicts == ["edited edge 'teaspoon(id 2) left cup(id 1)': holds on the final table"], verdicts
    assert (tmp_path / "goal_graph.png").exists()


@pytest.mark.xfail(
    strict=True,
    reason="known: the edited edge holds on the final table, but the run is not complete: the box "
    "misses the place tolerance three times and is given up (exit 1)",
)
def test_the_example_script_on_seed_3_keeps_the_edited_edge(tmp_path):
    proc = _run_example(tmp_path, 3)
    assert "edited edge 'teaspoon(id 2) left cup(id 1)': holds on the final table" in proc.stdout
    assert proc.returncode == 0


def test_the_example_script_refuses_an_edit_of_a_missing_class_in_one_line(tmp_path):
    proc = _run_example(tmp_path, 1)  # seed 1's table has no teaspoon
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error" in line]
    assert (
        len(errors) == 1 and errors[0].startswith("rearrange.py: error: ") and "has no teaspoon" in errors[0]
    )
