"""The closed loop (:func:`rearrange`): observe, match, decide, execute, observe again, until every
object is placed or no move is possible (the steps are described in :mod:`sgbot.execute`).

Every executed move becomes a :class:`~sgbot.execute.records.StepRecord`; the run, an
:class:`~sgbot.execute.records.ExecutionResult` with the action log.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sgbot.execute.checks import HullCache, check_inputs, completed_clouds, imagined_here
from sgbot.execute.config import ExecutionConfig, ParkingArea
from sgbot.execute.executors import DEFAULT_EXECUTOR, Executor, MoveOutcome, as_executor
from sgbot.execute.matching import in_place, match_objects, match_summary, mean_distance, repeated_turn
from sgbot.execute.outcomes import Bookkeeping, after_move
from sgbot.execute.policy import anchor_of, decide
from sgbot.execute.records import Decision, ExecutionResult, StepRecord, Verdict, initial_status
from sgbot.execute.sentences import Names
from sgbot.native.kdtree import KDTree
from sgbot.native.match import MatchResult
from sgbot.observe.observation import Observation
from sgbot.scene.boxes import instance_symmetry
from sgbot.scene.goal import GoalScene

__all__ = ["rearrange"]


class _Run:
    """The state of one :func:`rearrange` between its steps (set up from the first observation)."""

    def __init__(
        self,
        world: Any,
        goal: GoalScene,
        executor: Executor,
        config: ExecutionConfig,
        observation: Observation,
        totals: dict[str, float],
        image_camera: Any,
    ) -> None:
        self.world, self.goal, self.executor, self.config = world, goal, executor, config
        self.observation, self.totals, self.image_camera = observation, totals, image_camera
        self.status = initial_status(observation, goal, config.unknown)
        self.names = Names({**{n: g.cls for n, g in goal.objects.items()}, **observation.classes})
        self.log = [
            f"{self.names(n)} of the goal scene is not visible on the table; it is left out"
            for n in sorted(n for n in goal.objects if n not in observation.objects)
        ]
        anchor = anchor_of(goal, observation)
        if anchor is not None and anchor in self.status:
            self.status[anchor].anchor = True
        self.hulls = HullCache(observation.table)
        self.parking: ParkingArea = getattr(world, "parking", None) or ParkingArea.beside(observation.table)
        self.book = Bookkeeping()  # parking slots used, moves to check, objects waiting
        self.memory = {n: o.points for n, o in observation.objects.items()}  # last seen (or moved) clouds
        self.sampled: dict[int, np.ndarray] = {}  # thinned goal clouds
        self.trees: dict[int, KDTree] = {}  # KD-trees of goal clouds
        self.first_matches: dict[int, dict[str, Any]] = {}
        self.steps: list[StepRecord] = []
        self.reason = ""
        self.blocked: dict[int, tuple[int, ...]] = {}
        self.last_verdict_reason: dict[int, str] = {}
        self.moves = 0
        self.learned: dict[int, set[int]] = {}  # node -> objects the executor found in the way of its goal
        self.estimates: dict[int, np.ndarray] = {}  # node -> T_goal_current (last match, moved since)
        self.recheck: set[int] = set()  # nodes whose last move failed: they may lie on their side now

    # -- one pass of the loop
    def step(self) -> bool:
        """Observe-match-decide-execute once; ``False`` when the loop ends (``reason`` says why)."""
        clouds = self._refresh()
        t0 = time.perf_counter()
        todo = [
            n for n, s in self.status.items() if s.state == "pending" and s.role == "goal" and n in clouds
        ]
        matches = match_objects(
            self.observation,
            self.goal,
            self.config,
            nodes=todo,
            points={n: clouds[n] for n in todo if n not in self.observation.objects},
            priors={n: self.estimates[n] for n in todo if n in self.estimates},
            recheck=self.recheck,
        )
        self.estimates.update({n: np.asarray(m.T) for n, m in matches.items()})
        self.recheck -= set(matches)
        t_match = time.perf_counter() - t0
        self.totals["match"] += t_match
        t0 = time.perf_counter()
        self._check_placed(todo, clouds, matches)
        shapes = (
            completed_clouds(clouds, matches, self.status, self.goal, self.config, self.sampled)
            if self.config.complete_shapes
            else clouds
        )
        decision = decide(
            self.observation,
            self.goal,
            matches,
            self.status,
            self.config,
            parking=self.parking,
            used_slots=self.book.used_slots,
            waiting=self.book.waiting,
            hulls=self.hulls,
            clouds=shapes,
            learned=self.learned,
        )
        t_decide = time.perf_counter() - t0
        self.totals["decide"] += t_decide
        notes = self._new_reasons(decision.skipped)
        self.log.extend(notes)
        if self._stops(decision):
            return False
        self._carry_out(decision, clouds, matches, notes, t_match, t_decide)
        return True

    def _refresh(self) -> dict[int, np.ndarray]:
        """The current cloud of every object (what is seen now, what was last seen otherwise);
        placed objects that were pushed away (by a falling neighbour, by the robot) go back to
        pending."""
        for n, o in self.observation.objects.items():
            self.memory[n] = o.points
        self.hulls.current = {}
        clouds = {n: self.memory[n] for n in self.status if n in self.memory}
        for n, s in self.status.items():
            if (
                s.state == "placed"
                and s.role == "goal"
                and n in self.observation.objects
                and self.config.displaced_tolerance > 0
            ):
                d = mean_distance(self.observation.objects[n].points, self.goal.objects[n].points, self.trees)
                if d > s.fit + self.config.displaced_tolerance:
                    s.state = "pending"
                    self.log.append(f"{self.names(n)} was pushed away from its goal; it will be moved again")
        return clouds

    def _check_placed(
        self, todo: list[int], clouds: dict[int, np.ndarray], matches: dict[int, MatchResult]
    ) -> None:
        """Who is in place? Also: did the last goal move reach its goal (else retry or give up)."""
        config, names, log = self.config, self.names, self.log
        for n in todo:
            if n not in matches:
                continue
            if n not in self.first_matches:
                self.first_matches[n] = match_summary(matches[n])
            s = self.status[n]
            tol = config.anchor_tolerance if s.anchor else config.place_tolerance
            g = self.goal.objects[n]
            kind = instance_symmetry(g.cls, g.box[:3])
            last = self.book.pending_after.pop(n, None)
            just = self.steps[-1] if last == "move" and self.steps and self.steps[-1].node == n else None
            again = (
                just is not None and just.success and repeated_turn(just.T_delta, matches[n].T, kind, tol[1])
            )
            fit = {"symmetry": kind, "forgive_turn": again, "turn_margin": config.turn_fit_margin}
            ok, moved = in_place(clouds[n], g.points, matches[n].T, tol, config.fit_margin, **fit)
            if self.steps and last == "move" and self.steps[-1].node == n:
                self.steps[-1].placed = ok
            if ok:
                s.state = "placed"
                s.fit = mean_distance(clouds[n], self.goal.objects[n].points, self.trees)
                if last == "move":
                    pass  # the move's own sentence says it
                elif s.anchor:
                    log.append(
                        f"{names(n)} stays where it is (the anchor; its goal is {moved * 100:.1f} cm away)"
                    )
                else:
                    log.append(f"{names(n)} is already at its goal")
            elif last == "move":
                s.attempts += 1
                off = f"{names(n)} did not reach its goal ({moved * 100:.1f} cm off)"
                if s.attempts >= config.max_attempts:
                    s.state = "failed"
                    s.note = f"not at its goal after {s.attempts} move(s) ({moved * 100:.1f} cm off)"
                    log.append(f"{off}; giving up on it")
                else:
                    log.append(f"{off}; it will be retried")
        if self.steps and self.steps[-1].node in self.book.pending_after:
            self.book.pending_after.pop(self.steps[-1].node, None)

    def _new_reasons(self, skipped: list[Verdict]) -> list[str]:
        """The reasons of the skipped candidates that the log has not given yet."""
        notes = []
        for v in skipped:
            if v.reason and self.last_verdict_reason.get(v.node) != v.reason:
                notes.append(v.reason)
                self.last_verdict_reason[v.node] = v.reason
        return notes

    def _stops(self, decision: Decision) -> bool:
        """Whether the loop ends here: nothing left, nothing possible, or the move bound reached."""
        if decision.kind == "done":
            failed = any(s.state == "failed" for s in self.status.values())
            self.reason = (
                "every object is placed" if not failed else "no object is left to move (some failed)"
            )
            return True
        if decision.kind == "stuck":
            self.blocked = {
                v.node: tuple(dict.fromkeys(v.blocked_by + v.collides_with)) for v in decision.skipped
            }
            lines = [v.reason for v in decision.skipped if v.reason]
            self.reason = "no move is possible: " + "; ".join(lines) if lines else "no move is possible"
            return True
        if self.moves >= self.config.max_moves:
            self.blocked = {v.node: tuple(v.blocked_by + v.collides_with) for v in decision.skipped}
            self.reason = f"stopped after the maximum of {self.config.max_moves} moves"
            return True
        return False

    # -- executing a decision
    def _carry_out(
        self,
        decision: Decision,
        clouds: dict[int, np.ndarray],
        matches: dict[int, MatchResult],
        notes: list[str],
        t_match: float,
        t_decide: float,
    ) -> None:
        """Execute the decision, update the objects' states, observe again and record the step."""
        node = int(decision.node)  # type: ignore[arg-type]
        s = self.status[node]
        t0 = time.perf_counter()
        outcome = self.executor.move(
            self.world,
            node,
            decision.T_delta,
            kind=decision.kind,
            observation=self.observation.objects.get(node),
            points=clouds.get(node),
            shape=imagined_here(self.goal, matches, node),
        )
        t_exec = time.perf_counter() - t0
        self.totals["execute"] += t_exec
        self.moves += 1
        refused = bool(getattr(outcome, "blocked_by", ()))
        self._log_move(decision, node, outcome, refused)
        sentence = self.log[-1]
        # remembered cloud follows the commanded motion (used while the object is out of view)
        if node in self.memory and not refused:
            T = decision.T_delta
            self.memory[node] = self.memory[node] @ T[:3, :3].T + T[:3, 3]
        after_move(decision, s, outcome, refused, self.config, self.book)
        if decision.kind == "move" and not refused:
            self.last_verdict_reason.pop(node, None)
        if not refused and outcome.success and node in self.estimates:
            self.estimates[node] = self.estimates[node] @ np.linalg.inv(decision.T_delta)
        elif not refused:  # it went somewhere unexpected: no prior, and look for it lying down
            self.estimates.pop(node, None)
            self.recheck.add(node)
        expect = getattr(self.world, "expect_motion", None)  # a world that tracks ids by position
        if expect is not None and not refused:
            expect(node, decision.T_delta)
        t0 = time.perf_counter()
        self.observation = self.world.observe()
        t_obs = time.perf_counter() - t0
        if decision.kind != "temporary" and node not in self.observation.objects:
            self._unseen_after(decision, node, outcome, refused)
        self.totals["observe"] += t_obs
        # a temporarily parked object leaves its slot when it moves again
        if decision.kind == "move" and not refused and s.note.startswith("parked for now in slot"):
            self.book.used_slots.discard(int(s.note.rsplit(" ", 1)[-1]) - 1)
            s.note = ""
        image, t_img = None, 0.0
        if self.config.record_images and hasattr(self.world, "image"):
            t0 = time.perf_counter()
            image = self.world.image(self.image_camera)
            t_img = time.perf_counter() - t0
            self.totals["image"] += t_img
        m = matches.get(node)
        seconds = {"match": t_match, "decide": t_decide, "execute": t_exec, "observe": t_obs, "image": t_img}
        self.steps.append(
            StepRecord(
                index=len(self.steps),
                node=node,
                cls=s.cls,
                action=decision.kind,
                T_delta=np.asarray(decision.T_delta),
                target=outcome.target,
                final=outcome.final,
                match={} if m is None else match_summary(m),
                verdict=decision.verdict,
                skipped=list(decision.skipped),
                sentence=sentence,
                notes=notes,
                success=bool(outcome.success),
                error=(float(outcome.position_error), float(outcome.rotation_error)),
                placed=None,
                seconds=seconds,
                image=image,
                refused_by=tuple(int(b) for b in getattr(outcome, "blocked_by", ())),
            )
        )

    def _unseen_after(self, decision: Decision, node: int, outcome: MoveOutcome, refused: bool) -> None:
        """The moved object is not in the new observation. If the executor saw it arrive (a small object
        the segmenter misses at its new place), its remembered cloud, carried by the motion, stands in
        until it is seen again; else where it went is unknown and the commanded motion is not trusted."""
        trusted = outcome.success and not refused and node in self.memory
        if not trusted:
            self.memory.pop(node, None)
        if decision.kind == "move":
            said = "; the executor reports it at its target" if trusted else ""
            self.log.append(f"{self.names(node)} is not visible after the move{said}")

    def _log_move(self, decision: Decision, node: int, outcome: MoveOutcome, refused: bool) -> None:
        """The move's log line; a refusal is learned (the objects in the way block the node's goal
        until they move), a move frees the goals it blocked."""
        names = self.names
        if refused:
            self.learned.setdefault(node, set()).update(int(b) for b in outcome.blocked_by)
            self.log.append(
                f"{names(node)} cannot go to its goal yet: it would overlap "
                f"{names.join(sorted(outcome.blocked_by))}"
            )
            return
        note = f" ({outcome.message})" if outcome.message else ""  # how: the grasp used, a higher drop
        failure = (
            note if outcome.success else f" — the {self.executor.name} executor failed: {outcome.message}"
        )
        self.log.append(decision.sentence + failure)
        for a in list(self.learned):  # whatever blocked others here has moved now
            self.learned[a].discard(node)
            if not self.learned[a]:
                del self.learned[a]

    def result(self, t_start: float) -> ExecutionResult:
        complete = all(s.state in ("placed", "parked", "ignored") for s in self.status.values())
        self.log.append(("done: " if complete else "stopped: ") + self.reason)
        self.totals["total"] = time.perf_counter() - t_start
        return ExecutionResult(
            self.steps,
            self.status,
            complete,
            self.reason,
            self.blocked,
            self.log,
            self.first_matches,
            self.moves,
            self.totals,
            self.observation,
        )


def rearrange(
    world: Any,
    goal: GoalScene,
    *,
    executor: str | Executor = DEFAULT_EXECUTOR,
    config: ExecutionConfig | None = None,
    observation: Observation | None = None,
    image_camera: Any = None,
) -> ExecutionResult:
    """Run the closed loop (:mod:`sgbot.execute`) until every object is placed or no move is possible.

    Args:
        world: what to observe and act on: a :class:`~sgbot.execute.world.World` (``observe()``,
            ``pose``, ``set_pose``, ``table``, ``scene``; optionally ``parking`` and ``image()``),
            e.g. a :class:`~sgbot.execute.world.SimWorld`.
        goal: the goal scene (imagined, or the true goal).
        executor: an :class:`~sgbot.execute.executors.Executor` or its name (one of
            :data:`~sgbot.execute.executors.EXECUTORS`).
        config: the loop's settings (``None``: :class:`ExecutionConfig`'s defaults).
        observation: the first observation (default: ``world.observe()``).
        image_camera: camera of the per-step images (default: top-down).

    Returns:
        An :class:`ExecutionResult` (per-step records, the action log, what is placed, what blocks what).

    Raises:
        ValueError: an empty table, an observed object with no goal (``config.unknown="error"``),
            a goal that is not on the table.
    """
    ex = as_executor(executor)
    config = config if config is not None else ExecutionConfig()
    t_start = time.perf_counter()
    totals = {"observe": 0.0, "match": 0.0, "decide": 0.0, "execute": 0.0, "image": 0.0}
    if observation is None:
        t0 = time.perf_counter()
        observation = world.observe()
        totals["observe"] += time.perf_counter() - t0
    elif getattr(world, "last_observation", False) is None:  # the grasping executors' obstacles
        world.last_observation = observation
    check_inputs(observation, goal, config)
    run = _Run(world, goal, ex, config, observation, totals, image_camera)
    while run.step():
        pass
    return run.result(t_start)
