"""`sgbot rearrange` on a dataset scene with a user-defined goal graph, and the end-to-end example script."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sgbot.cli.main import main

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


def test_rearrange_a_dataset_scene_towards_a_given_graph(tiny, tmp_path, capsys):
    scene = tiny.scene_ids()[0]
    record = tiny.scene(scene)
    graph_file = tmp_path / "goal.json"
    from sgbot.graph import save_graph

    save_graph(record.goal_spec, graph_file)
    rc = main(
        [
            "rearrange",
            "--data",
            str(tiny.root),
            "--scene",
            scene,
            "--graph",
            str(graph_file),
            "--oracle",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    out = capsys.readouterr().out
    assert f"{scene}:" in out and "placed" in out
    assert rc in (0, 1)  # 1: not every object placed (said in the summary line)
    assert (tmp_path / "out" / "action_log.txt").read_text().strip()
    assert (tmp_path / "out" / "after.png").stat().st_size > 0


def test_rearrange_errors_name_the_problem(tiny, tmp_path, capsys):
    assert main(["rearrange", "--data", str(tiny.root), "--scene", "scene_99999", "--oracle"]) == 2
    assert "scene_99999" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"objects": {"0": "support_table", "42": "fork"}, "relationships": []}')
    assert (
        main(
            [
                "rearrange",
                "--data",
                str(tiny.root),
                "--scene",
                tiny.scene_ids()[0],
                "--graph",
                str(bad),
                "--oracle",
            ]
        )
        == 2
    )
    assert "42" in capsys.readouterr().err


def test_the_example_script_runs_end_to_end(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "rearrange.py"),
            "--seed",
            "3",
            "--set",
            "teaspoon left of cup",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "added 'teaspoon(id 2) left cup(id 1)'" in proc.stdout
    assert "complete:" in proc.stdout and (tmp_path / "goal_graph.png").exists()
