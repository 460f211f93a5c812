"""The benchmark loop (resumable, seeded, error records, worker processes) and the pipeline adapter."""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from sgbot.evaluation import ObjectOutcome, evaluate_scene
from sgbot.evaluation.results import load_results, load_scene_result, result_path
from sgbot.evaluation.runner import run_benchmark, scene_seed
from sgbot.evaluation.scoring import scene_result_from_run
from sgbot.graph import SceneGraph


def pose(x=0.0, y=0.0, z=0.0, yaw=0.0):
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [x, y, z]
    return T


def fake_evaluate(scene_id: str, seed: int, *, method: str = "fake", calls: list | None = None):
    """A scene 'evaluation' whose numbers depend only on the seed; 'bad' scenes raise."""
    if calls is not None:
        calls.append(scene_id)
    if scene_id.startswith("bad"):
        raise RuntimeError(f"no goal for {scene_id}")
    dx = float(np.random.default_rng(seed).uniform(0.0, 0.05))
    o = ObjectOutcome(
        1, "cup", (0.08, 0.08, 0.1), pose(), pose(0.1, 0, 0.05), pose(0.1 + dx, 0, 0.05), pose(0.1, 0, 0.05)
    )
    return evaluate_scene(scene_id, method, [o], moves=1)


def test_scene_seed_is_per_scene_and_stable():
    assert scene_seed(0, "s1") == scene_seed(0, "s1")
    assert len({scene_seed(0, s) for s in ("s1", "s2", "s3")}) == 3
    assert scene_seed(1, "s1") != scene_seed(0, "s1")
    with pytest.raises(ValueError, match="seed"):
        scene_seed(-1, "s1")


def test_run_writes_one_record_per_scene_and_resumes(tmp_path):
    calls: list[str] = []
    fn = functools.partial(fake_evaluate, calls=calls)
    s = run_benchmark(["a", "b", "bad1"], fn, tmp_path, method="fake", seed=3, progress=False)
    assert (s.written, s.skipped, s.errors) == (["a", "b", "bad1"], [], ["bad1"])
    bad = load_scene_result(result_path(tmp_path, "fake", "bad1"))
    assert bad.status == "error" and "RuntimeError: no goal for bad1" in bad.error and not bad.objects
    a = load_scene_result(result_path(tmp_path, "fake", "a"))
    assert a.seed == scene_seed(3, "a") and a.objects[0].t_f == pytest.approx(
        np.random.default_rng(scene_seed(3, "a")).uniform(0.0, 0.05)
    )
    # a finished run is a no-op; a missing record is made again; errors are retried when asked
    calls.clear()
    s = run_benchmark(["a", "b", "bad1"], fn, tmp_path, method="fake", seed=3, progress=False)
    assert s.written == [] and calls == []
    result_path(tmp_path, "fake", "b").unlink()
    s = run_benchmark(["a", "b", "bad1"], fn, tmp_path, method="fake", seed=3, progress=False)
    assert calls == ["b"] and s.skipped == ["a", "bad1"]
    calls.clear()
    run_benchmark(["a", "b", "bad1"], fn, tmp_path, method="fake", seed=3, progress=False, retry_errors=True)
    assert calls == ["bad1"]
    assert not list(tmp_path.rglob("*.tmp"))
    assert len(load_results(tmp_path).scenes) == 3


def test_numbers_do_not_depend_on_order_or_on_other_scenes(tmp_path):
    run_benchmark(["a", "b", "c"], fake_evaluate, tmp_path / "one", method="fake", seed=0, progress=False)
    run_benchmark(["c", "a"], fake_evaluate, tmp_path / "two", method="fake", seed=0, progress=False)
    for s in ("a", "c"):
        x = load_scene_result(result_path(tmp_path / "one", "fake", s)).to_dict()
        y = load_scene_result(result_path(tmp_path / "two", "fake", s)).to_dict()
        x["timings"], y["timings"] = {}, {}
        assert x == y


def test_a_record_with_the_wrong_name_is_an_error(tmp_path):
    fn = functools.partial(fake_evaluate, method="other")
    s = run_benchmark(["a"], fn, tmp_path, method="fake", progress=False)
    assert s.errors == ["a"]
    assert "expected ('fake', 'a')" in load_scene_result(result_path(tmp_path, "fake", "a")).error


def test_unreadable_record_is_evaluated_again(tmp_path):
    p = result_path(tmp_path, "fake", "a")
    p.parent.mkdir(parents=True)
    p.write_text("{broken")
    s = run_benchmark(["a"], fake_evaluate, tmp_path, method="fake", progress=False)
    assert s.written == ["a"] and load_scene_result(p).status == "ok"


def test_worker_processes_give_the_same_records(tmp_path):
    run_benchmark(
        ["a", "b", "c"], fake_evaluate, tmp_path / "p", method="fake", seed=5, workers=2, progress=False
    )
    run_benchmark(["a", "b", "c"], fake_evaluate, tmp_path / "l", method="fake", seed=5, progress=False)
    for s in ("a", "b", "c"):
        x = load_scene_result(result_path(tmp_path / "p", "fake", s)).objects[0].to_dict()
        y = load_scene_result(result_path(tmp_path / "l", "fake", s)).objects[0].to_dict()
        assert x == y


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="twice"):
        run_benchmark(["a", "a"], fake_evaluate, tmp_path, method="fake", progress=False)
    with pytest.raises(ValueError, match="workers"):
        run_benchmark(["a"], fake_evaluate, tmp_path, method="fake", workers=0, progress=False)
    with pytest.raises(ValueError, match="scene_id"):
        run_benchmark(["../x"], fake_evaluate, tmp_path, method="fake", progress=False)


def test_ray_missing_is_a_clear_error(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray":
            raise ImportError("No module named 'ray'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(ValueError, match="needs Ray"):
        run_benchmark(["a"], fake_evaluate, tmp_path, method="fake", use_ray=True, progress=False)


# ----------------------------------------------------------------------------- the adapter


def test_scene_result_from_a_pipeline_run():
    """Duck-typed stand-ins of SceneRecord, RunResult and SimWorld (the real ones are exercised
    end to end outside the unit tests)."""
    size = {1: (0.066, 0.066, 0.1), 2: (0.18, 0.02, 0.01), 3: (0.05, 0.05, 0.05)}
    cls = {1: "can", 2: "fork", 3: "obstacle"}
    grid = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    objects = {n: SimpleNamespace(cls=cls[n], size=np.array(size[n]), points=grid * size[n]) for n in cls}
    init = {1: pose(0.2, -0.2, 0.05), 2: pose(0.3, 0.2, 0.005), 3: pose(0, 0, 0.025)}
    goal_poses = {1: pose(0, 0.25, 0.05), 2: pose(-0.2, 0, 0.005, math.pi / 2), 3: pose(0, 0, -1)}
    goal = SimpleNamespace(poses=goal_poses, boxes={}, on_table={1: True, 2: True, 3: False})
    record = SimpleNamespace(
        scene_id="s9",
        split="test",
        objects=objects,
        initial=SimpleNamespace(poses=init),
        goal=goal,
        goal_spec=SceneGraph({1: "can", 2: "fork"}, [(2, "left", 1)]),
    )
    finals = {1: pose(0, 0.25, 0.05, 1.0), 2: pose(-0.19, 0, 0.005, math.pi / 2), 3: pose(1.5, 0, 0)}
    world = SimpleNamespace(pose=lambda n: finals[n], table=None)
    execution = SimpleNamespace(
        matches={1: {"T": (finals[1] @ np.linalg.inv(init[1])).tolist()}, 2: {"T": None}},
        steps=[SimpleNamespace(node=1), SimpleNamespace(node=3)],
        moves=2,
        complete=True,
        reason="done",
        status={
            1: SimpleNamespace(state="placed"),
            2: SimpleNamespace(state="placed"),
            3: SimpleNamespace(state="parked"),
        },
    )
    run = SimpleNamespace(execution=execution, seconds={"observe": 0.5, "total": 2.0})
    r = scene_result_from_run(record, run, world, method="oracle-goal", seed=4)
    assert (r.scene_id, r.method, r.split, r.seed, r.moves, r.removed) == (
        "s9",
        "oracle-goal",
        "test",
        4,
        2,
        [3],
    )
    can, fork = r.objects
    assert can.moved and can.R_e == pytest.approx(1.0) and can.R_e_sym == pytest.approx(0.0, abs=1e-12)
    assert can.R_f == pytest.approx(1.0) and can.t_f == pytest.approx(0.0, abs=1e-12)
    # the fork never moved and was judged in place: its predicted move is the identity
    assert (
        not fork.moved and fork.t_e == pytest.approx(math.hypot(0.5, 0.2)) and fork.t_f == pytest.approx(0.01)
    )
    assert fork.R_e == pytest.approx(math.pi / 2)
    assert r.constraint_accuracy == 1.0
    assert r.extra == {"complete": True, "reason": "done", "removed_parked": [3]}
    assert r.timings == {"observe": 0.5, "total": 2.0}
    # the chamfer distance: the fork's 8 points 1 cm off, the can's turned corners
    assert 0.0 < r.chamfer < 0.05
