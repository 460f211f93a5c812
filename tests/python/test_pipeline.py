"""The SG-Bot loop end to end (sgbot.pipeline); the demo command is tested in test_demo.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sgbot.data.generate import GenerationConfig, generate_scene
from sgbot.execute import DEFAULT_EXECUTOR, ExecutionConfig, OracleExecutor, PickPlaceExecutor, SimWorld
from sgbot.imagine.hints import TRAIN_ALL_HINT
from sgbot.native.kdtree import KDTree
from sgbot.observe import GroundTruthSegmenter
from sgbot.pipeline import ImaginationUnavailable, OracleGoalSource, SGBot, goalscene_from_state


@pytest.fixture(scope="module")
def small():
    config = GenerationConfig(
        seed=0,
        scenes=4,
        test=0,
        width=160,
        height=120,
        min_objects=3,
        max_objects=5,
        instances=4,
        points=1024,
    )
    return generate_scene(config, 0)


def test_goalscene_from_state_is_the_true_goal(small):
    goal = goalscene_from_state(small, points=500)
    assert goal.source == "oracle-goal" and goal.graph is small.goal_spec
    assert set(goal.removed) == {n for n, on in small.goal.on_table.items() if not on}
    assert set(goal.objects) | set(goal.removed) == set(small.objects)
    for n, g in goal.objects.items():
        T = small.goal.poses[n]
        assert g.points.shape == (500, 3) and g.cls == small.objects[n].cls
        surface = small.objects[n].sample_surface(20000, 1) @ T[:3, :3].T + T[:3, 3]
        assert np.median(KDTree(surface).query(g.points)[0]) < 0.003
        assert np.allclose(g.box, small.goal.boxes[n])
    # a state with its models gives the same objects
    again = goalscene_from_state(small.goal, small.objects, points=500)
    assert set(again.objects) == set(goal.objects)
    with pytest.raises(ValueError, match="models"):
        goalscene_from_state(small.goal)


def test_full_loop_with_the_oracle_goal_places_every_object(small):
    # The library's cups tip over when dropped from the authors' 5 cm (measured: 7 of 8 cups), so
    # this test of the loop drops from 2 cm; the 5 cm default is tested on a box in test_execute.
    bot = SGBot(goal_source=OracleGoalSource(small), executor=OracleExecutor(lift=0.02), seed=0)
    with SimWorld.from_generated(small, noise=True) as world:
        run = bot.run(world)
        result = run.execution
        assert run.complete, result.log
        assert result.log[-1].startswith("done: ")
        assert set(result.placed) == set(run.goal.objects)
        assert set(result.parked) == set(run.goal.removed)
        for n in run.goal.objects:
            assert np.linalg.norm(world.pose(n)[:2, 3] - small.goal.poses[n][:2, 3]) < 0.03
        t = world.table
        for n in run.goal.removed:
            x, y = world.pose(n)[:2, 3]
            assert not (t.xmin <= x <= t.xmax and t.ymin <= y <= t.ymax)
    assert 1 <= result.moves <= bot.config.max_moves
    for step in result.steps:
        assert step.sentence and step.action in ("move", "park", "temporary")
        assert set(step.seconds) == {"match", "decide", "execute", "observe", "image"}
        assert step.target.shape == (4, 4) and step.verdict is not None
    as_json = json.dumps(result.to_dict())
    assert "steps" in json.loads(as_json)
    assert set(run.seconds) == {"observe", "imagine", "execute", "total"}


def test_sgbot_takes_its_defaults_from_the_execution_stage():
    bot = SGBot()
    assert bot.config == ExecutionConfig() and bot.executor.name == DEFAULT_EXECUTOR
    assert isinstance(SGBot(executor="pick_place").executor, PickPlaceExecutor)
    with pytest.raises(ValueError, match="executor: expected one of oracle, pick_place"):
        SGBot(executor="teleport")


def test_imagination_without_weights_says_what_to_do(small):
    bot = SGBot(
        weights="/nonexistent/sgbot-weights",
        segmenter=GroundTruthSegmenter({n: m.cls for n, m in small.objects.items()}),
    )
    obs = bot.observe(small.initial.frames)
    assert set(obs.objects) <= set(small.objects) and obs.objects
    with pytest.raises(ImaginationUnavailable, match="sgbot-weights") as info:
        bot.imagine(obs)
    assert TRAIN_ALL_HINT in str(info.value) and "--goal-source oracle" in str(info.value)
    with pytest.raises(ValueError, match="segmenter"):
        SGBot().observe(small.initial.frames)


def test_an_imaginer_plugs_in_through_the_goalscene_type(small):
    class Fixed:
        def __init__(self):
            self.calls = []

        def imagine(self, observation, graph=None):
            self.calls.append((sorted(observation.objects), graph))
            return goalscene_from_state(small)

    imaginer = Fixed()
    bot = SGBot(imaginer, segmenter=GroundTruthSegmenter({n: m.cls for n, m in small.objects.items()}))
    goal = bot.imagine(bot.observe(small.initial.frames), "a graph")
    assert goal.source == "oracle-goal" and imaginer.calls[0][1] == "a graph"
    with pytest.raises(ValueError, match="imaginer"):
        SGBot(object())


class _PerFrameIds:
    """The simulator's masks under fresh, shuffled ids in every frame: a segmenter that cannot keep
    identities (like a learned one), so only the tracker can."""

    stable_ids = False

    def __init__(self, classes):
        from sgbot.observe import GroundTruthSegmenter

        self.truth = GroundTruthSegmenter(classes)
        self.rng = np.random.default_rng(7)

    def segment(self, frame):
        masks = list(self.truth.segment(frame).values())
        ids = self.rng.permutation(len(masks)) + 100
        return {int(i): (m, c, 0.8) for i, (m, c) in zip(ids, masks)}


def test_the_loop_keeps_identities_with_a_per_frame_segmenter(small):
    bot = SGBot(goal_source=OracleGoalSource(small), executor=OracleExecutor(lift=0.02), seed=0)
    with SimWorld.from_generated(small, noise=True) as world:
        world.use_segmenter(_PerFrameIds(world.classes()))
        run = bot.run(world)
        # the first observation was named after the scene's objects; every later one was tracked
        assert set(run.observation.objects) <= set(small.objects)
        assert run.complete, run.execution.log
        assert set(run.execution.placed) == set(run.goal.objects)
        for n in run.goal.objects:  # the right object went to each goal
            assert np.linalg.norm(world.pose(n)[:2, 3] - small.goal.poses[n][:2, 3]) < 0.03
        tracked = world.observe()
        assert set(tracked.objects) <= set(small.objects)
        assert all(tracked.objects[n].cls == small.objects[n].cls for n in tracked.objects)
