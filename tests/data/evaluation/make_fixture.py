"""Builds the stored per-scene results under ``results/`` (run from the repository root):

    PYTHONPATH=python .venv/bin/python tests/data/evaluation/make_fixture.py

Two methods on two hand-made scenes, with offsets chosen so the table can be checked by hand
(see tests/python/test_evaluation_report.py), one failed scene, and one fidelity record.

* s1 (sgbot): plate exact; fork 1 cm off in x (turned 90 deg: IoU 1/3); can turned 90 deg about z
  (R_f = pi/2, R_f_sym = 0, IoU 1) by a predicted move that also turned it (R_e = pi/2, t_e = 0).
* s2 (sgbot): bowl 4 cm off in y (IoU 0.6) by a move predicted 2 cm off in x (t_e = 0.02); knife
  30 cm off (IoU 0).
* s3 (sgbot): status "error", no objects measured.
* oracle-goal: s1 and s2 with every object exactly at its goal.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from sgbot.evaluation import ObjectOutcome, evaluate_scene, result_path, save_fidelity, save_scene_result
from sgbot.evaluation.fid import FidResult
from sgbot.evaluation.fidelity import chamfer_distance, scene_cloud
from sgbot.evaluation.records import FidelityRecord, SceneResult
from sgbot.graph import SceneGraph

HERE = Path(__file__).resolve().parent


def pose(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x, y, z]
    return T


def box_points(size) -> np.ndarray:
    """Corners and face centres of a canonical box (object frame)."""
    u = [[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]
    u += [[0.5, 0, 0], [-0.5, 0, 0], [0, 0.5, 0], [0, -0.5, 0], [0, 0, 0.5], [0, 0, -0.5]]
    return np.array(u) * np.asarray(size)


# (node, cls, size, initial, goal, final (sgbot), predicted move (sgbot))
def scenes():
    s1 = [
        (1, "plate", (0.24, 0.24, 0.02), pose(0, 0, 0.01), pose(0, 0, 0.01), pose(0, 0, 0.01), None),
        (
            2,
            "fork",
            (0.18, 0.02, 0.01),
            pose(0.3, 0.2, 0.005),
            pose(-0.2, 0, 0.005, math.pi / 2),
            pose(-0.19, 0, 0.005, math.pi / 2),
            None,
        ),
        (
            3,
            "can",
            (0.066, 0.066, 0.1),
            pose(0.2, -0.2, 0.05),
            pose(0, 0.25, 0.05),
            pose(0, 0.25, 0.05, math.pi / 2),
            "turned",
        ),
    ]
    s2 = [
        (
            1,
            "bowl",
            (0.16, 0.16, 0.06),
            pose(-0.2, 0.1, 0.03, 0.5),
            pose(0.1, 0, 0.03),
            pose(0.1, 0.04, 0.03),
            "shifted",
        ),
        (
            2,
            "knife",
            (0.2, 0.02, 0.01),
            pose(-0.3, -0.2, 0.005),
            pose(0.3, 0, 0.005, math.pi / 2),
            pose(0.3, 0.3, 0.005, math.pi / 2),
            None,
        ),
    ]
    g1 = SceneGraph(
        {1: "plate", 2: "fork", 3: "can"}, [(2, "left", 1), (3, "behind", 1), (1, "front", 3)], scene_id="s1"
    )
    g2 = SceneGraph({1: "bowl", 2: "knife"}, [(2, "right", 1), (2, "symmetrical to", 1)], scene_id="s2")
    return [("s1", s1, g1, 3, 10.0), ("s2", s2, g2, 2, 20.0)]


def predicted(init, goal, final, kind):
    true = goal @ np.linalg.inv(init)
    if kind == "turned":  # the move that lands the object where it ended up (turned 90 deg)
        return final @ np.linalg.inv(init)
    if kind == "shifted":
        T = true.copy()
        T[0, 3] += 0.02
        return T
    return true


def build(root: Path) -> list[Path]:
    written = []
    for sid, objs, graph, moves, seconds in scenes():
        for method in ("sgbot", "oracle-goal"):
            oracle = method == "oracle-goal"
            outcomes, finals, goals, pts = [], {}, {}, {}
            for node, cls, size, init, goal, final, kind in objs:
                f = goal if oracle else final
                T = goal @ np.linalg.inv(init) if oracle else predicted(init, goal, final, kind)
                outcomes.append(ObjectOutcome(node, cls, size, init, goal, f, T, moved=cls != "plate"))
                finals[node], goals[node], pts[node] = f, goal, box_points(size)
            cd = chamfer_distance(scene_cloud(pts, finals), scene_cloud(pts, goals))
            total = seconds / 2 if oracle else seconds
            r = evaluate_scene(
                sid,
                method,
                outcomes,
                goal_graph=graph,
                moves=2 if oracle else moves,
                timings={
                    "observe": 0.1 * total,
                    "imagine": 0.2 * total,
                    "execute": 0.7 * total,
                    "total": total,
                },
                chamfer=cd,
                seed=0,
                split="test",
            )
            written.append(save_scene_result(r, result_path(root, method, sid)))
    failed = SceneResult(
        scene_id="s3",
        method="sgbot",
        seed=0,
        split="test",
        status="error",
        error="RuntimeError: imagination produced no goal (fixture)",
    )
    written.append(save_scene_result(failed, result_path(root, "sgbot", "s3")))
    reason = "clean-fid is not importable (fixture)"
    rec = FidelityRecord(
        "sgbot",
        FidResult("FID", None, "unavailable", reason, None, (2, 2)),
        FidResult("FID-CLIP", None, "unavailable", reason, None, (2, 2)),
    )
    written.append(save_fidelity(rec, root / "sgbot" / "fidelity.json"))
    return written


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "results"
    for p in build(out):
        print(p)
