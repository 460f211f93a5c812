"""The demo (``sgbot demo``, sgbot.cli.demo): the report it writes and its error exit."""

from __future__ import annotations

import json

from sgbot.cli import demo
from sgbot.cli.main import main


def test_demo_writes_its_report(tmp_path):
    out = tmp_path / "report"
    result = demo.run_demo(
        out, seed=1, goal_source="oracle", width=160, height=120, min_objects=3, max_objects=4, verbose=False
    )
    for name in (
        "before.png",
        "after.png",
        "imagined.png",
        "goal_graph.png",
        "steps.png",
        "action_log.txt",
        "metrics.json",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["goal_source"] == "oracle" and metrics["executor"] == "oracle"
    assert metrics["moves"] == len(metrics["execution"]["steps"])
    assert set(metrics["objects"]) == {str(n) for n in metrics["scene"]["classes"]}
    last = (out / "action_log.txt").read_text().strip().splitlines()[-1]
    assert last.split(". ", 1)[1].startswith(("done", "stopped"))
    assert "report:" in result.summary
    assert (
        main(
            [
                "demo",
                "--out",
                str(tmp_path / "bad"),
                "--executor",
                "oracle",
                "--goal-source",
                "imagination",
                "--weights",
                str(tmp_path / "none"),
                "--size",
                "160",
                "120",
                "--objects",
                "3",
                "3",
                "--quiet",
            ]
        )
        == 2
    )
    assert not (tmp_path / "bad").exists()  # nothing written on failure
