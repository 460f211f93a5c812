"""What the server knows between requests: one observed table, its goal graph, the work on it.

:class:`Session` is the API without HTTP: every method takes the decoded JSON of a request (or
nothing) and returns the JSON of the answer, or raises a :class:`~sgbot.gui.errors.GuiError` with
the status and message the answer carries.  The table (:class:`~sgbot.gui.scene.TableScene`), the
goal graph (:class:`~sgbot.gui.editor.GraphEditor`), the pipeline (:class:`~sgbot.gui.work.Workbench`)
and the worker thread (:class:`~sgbot.gui.jobs.Worker`) live here; one lock keeps requests from
seeing half an edit.  Files are read and written only in ``workdir`` (:mod:`sgbot.gui.paths`): the
saved goal graphs and, for a table from files, the move plan (``plan.json``, ``plan.png``).
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.base.files import atomic_write_bytes, atomic_write_text
from sgbot.graph import GraphError, SceneGraph, validate
from sgbot.graph.draw import RELATION_COLOURS
from sgbot.gui.commands import parse_edit
from sgbot.gui.editor import GraphEditor
from sgbot.gui.errors import BadRequest, GuiError, NotFound
from sgbot.gui.jobs import Worker
from sgbot.gui.paths import PLAN_JSON, PLAN_PNG, ensure_folder, graph_file, saved_graphs, working_file
from sgbot.gui.pictures import diagram_positions, graph_png, png, topdown, view_of_overlay
from sgbot.gui.scene import TableScene
from sgbot.gui.work import Workbench
from sgbot.observe.export import overlay_image

__all__ = ["Session", "graph_of_document", "PICTURES"]

#: The pictures of a finished rearrangement (``/api/rearrange/<name>.png``): of the simulator's, and
#: of a move plan's (a table from files).
PICTURES = ("before", "after", "view")
PLAN_PICTURES = ("plan",)


def graph_of_document(doc: Any, where: str) -> SceneGraph:
    """A :class:`SceneGraph` from a decoded JSON document; :class:`BadRequest` listing its problems."""
    if not isinstance(doc, Mapping):
        raise BadRequest(f"{where}: expected a scene-graph JSON object, got {type(doc).__name__}")
    try:
        return SceneGraph.from_dict(doc, where=where)
    except GraphError as exc:
        issues = [{"kind": i.kind, "message": i.message} for i in exc.issues]
        raise BadRequest(f"{where}: " + "; ".join(i.message for i in exc.issues), issues=issues) from None


class Session:
    """The server's state (module docstring).

    Args:
        scene: the observed table.
        workdir: the working folder (created): saved graphs and their drawings.
        graph: the starting goal graph (default: the commonsense graph of the observed classes).
        bench: the pipeline (default: ``Workbench(scene, **options)``).
        options: keyword arguments of :class:`~sgbot.gui.work.Workbench` (weights, seed, executor,
            grasp_planner).
    """

    def __init__(
        self,
        scene: TableScene,
        workdir: str | Path,
        *,
        graph: SceneGraph | None = None,
        bench: Workbench | None = None,
        **options: Any,
    ) -> None:
        self.scene = scene
        self.workdir = ensure_folder(workdir)
        self.editor = GraphEditor(scene.classes, graph)
        self.bench = bench if bench is not None else Workbench(scene, **options)
        self.worker = Worker()
        self.lock = threading.RLock()
        self._positions: tuple[int, dict[int, tuple[float, float]]] = (-1, {})
        self._observation_png: bytes | None = None
        self._overlay_image: Any = None

    # ------------------------------------------------------------------ the table
    def scene_info(self) -> dict[str, Any]:
        """The table: name, kind, what Rearrange does (``simulate``: in the simulator, ``plan``: the move
        plan of a table from files), objects (node, class, box, confidence), the vocabulary."""
        obs = self.scene.observation
        t = obs.table
        return {
            "name": self.scene.name,
            "kind": self.scene.kind,
            "segmenter": self.scene.segmenter,
            "simulated": self.scene.simulated,
            "rearrange": "simulate" if self.scene.simulated else "plan",
            "table": {"length": t.length, "width": t.width, "height": t.height, "cx": t.cx, "cy": t.cy},
            "objects": [
                {
                    "node": int(n),
                    "cls": o.cls,
                    "box": [round(float(x), 5) for x in o.box],
                    "confidence": round(float(o.confidence), 3),
                }
                for n, o in sorted(obs.objects.items())
            ],
            "relations": [r for r in vocab.RELATIONS if vocab.relation_id(r) != vocab.NONE_RELATION],
            "support_relations": sorted(vocab.SUPPORT_RELATIONS),
            "class_colours": dict(vocab.CLASS_COLOURS),
            "relation_colours": dict(RELATION_COLOURS),
            "views": len(obs.frames),
            "workdir": str(self.workdir),
        }

    def observation_png(self) -> bytes:
        """The observed views side by side with outlines, ids and classes (made once)."""
        if self._observation_png is None:
            self._observation_png = png(self._overlay())
        return self._observation_png

    def _overlay(self) -> Any:
        if self._overlay_image is None:
            self._overlay_image = overlay_image(self.scene.observation)
        return self._overlay_image

    def view_png(self, view: int) -> bytes:
        """One observed view with outlines, ids and classes."""
        frames = self.scene.observation.frames
        if not 0 <= view < len(frames):
            raise NotFound(f"view: expected 0..{len(frames) - 1}, got {view}")
        return png(view_of_overlay(self._overlay(), [np.asarray(f.rgb).shape[:2] for f in frames], view))

    # ------------------------------------------------------------------ the goal graph
    def graph_view(self, log: list[str] | None = None) -> dict[str, Any]:
        """The goal graph as the page draws it (:meth:`GraphEditor.view`)."""
        with self.lock:
            version = self.editor.version
            if self._positions[0] != version:
                xy = {n: o.box[3:5] for n, o in self.scene.observation.objects.items()}
                self._positions = (version, diagram_positions(self.editor.graph, xy))
            view = self.editor.view(self._positions[1])
            if log is not None:
                view["log"] = log
            return view

    def edit(self, body: Any) -> dict[str, Any]:
        """One edit (:func:`sgbot.gui.commands.parse_edit`); refused edits leave the graph as it was."""
        with self.lock:
            log = self.editor.apply(parse_edit(self.editor.graph, body))
            return self.graph_view(log)

    def undo(self) -> dict[str, Any]:
        with self.lock:
            return self.graph_view(self.editor.undo())

    def redo(self) -> dict[str, Any]:
        with self.lock:
            return self.graph_view(self.editor.redo())

    def reset(self) -> dict[str, Any]:
        """Back to the commonsense graph (undoable)."""
        with self.lock:
            return self.graph_view(self.editor.reset())

    def put_graph(self, doc: Any, where: str = "graph") -> dict[str, Any]:
        """Make a posted graph document the goal (checked like any edit; undoable)."""
        graph = graph_of_document(doc, where)
        with self.lock:
            return self.graph_view(self.editor.replace(graph, f"loaded {where}"))

    def validate(self, body: Any) -> dict[str, Any]:
        """The validator's report of ``body["graph"]`` (a document; nothing changes) or, without it,
        of the current goal graph; plus whether it fits the observed table."""
        if body is None or body == {}:
            graph = self.editor.graph
        elif isinstance(body, Mapping) and set(body) == {"graph"}:
            graph = graph_of_document(body["graph"], "graph")
        else:
            raise BadRequest('body: expected nothing, {} or {"graph": <scene-graph document>}')
        report = validate(graph).to_dict()
        try:
            self.editor.checked(graph, "graph")
            report["fits_table"], report["why"] = True, ""
        except GuiError as exc:
            report["fits_table"], report["why"] = False, exc.message
        return report

    def graph_json(self) -> str:
        """The goal graph in the project's JSON format."""
        with self.lock:
            return self.editor.graph.to_json() + "\n"

    def graph_png(self) -> bytes:
        """The goal graph's drawing."""
        graph = self.editor.graph
        return graph_png(graph, f"goal graph of {self.scene.name}")

    # ------------------------------------------------------------------ files
    @staticmethod
    def _name(body: Any) -> Any:
        if not isinstance(body, Mapping) or set(body) != {"name"}:
            raise BadRequest('body: expected {"name": "FILE.json"}')
        return body["name"]

    def files(self) -> dict[str, Any]:
        """The saved goal graphs in the working folder."""
        return {"workdir": str(self.workdir), "files": saved_graphs(self.workdir)}

    def save(self, body: Any) -> dict[str, Any]:
        """Write the goal graph as ``name`` (JSON) and its drawing beside it (``.png``)."""
        path = graph_file(self.workdir, self._name(body))
        with self.lock:
            text, graph = self.editor.graph.to_json() + "\n", self.editor.graph
        atomic_write_text(path, text, make_parents=False)
        picture = path.with_suffix(".png")
        atomic_write_bytes(picture, graph_png(graph, f"goal graph of {self.scene.name}"), make_parents=False)
        return {"saved": [path.name, picture.name], **self.files()}

    def load(self, body: Any) -> dict[str, Any]:
        """Make the saved graph ``name`` the goal (checked; undoable)."""
        path = graph_file(self.workdir, self._name(body), exists=True)
        try:
            graph = SceneGraph.from_json(path.read_text(encoding="utf-8"), where=path.name)
        except GraphError as exc:
            raise BadRequest(f"{path.name}: " + "; ".join(i.message for i in exc.issues)) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise BadRequest(f"{path.name}: cannot be read ({exc})") from None
        with self.lock:
            return self.graph_view(self.editor.replace(graph, f"loaded {path.name}"))

    # ------------------------------------------------------------------ long work
    def start(self, name: str) -> dict[str, Any]:
        """Start ``imagine`` or ``rearrange`` on the current goal graph (a snapshot of it); a table
        from files writes its move plan into the working folder."""
        with self.lock:
            graph, version = self.editor.graph, self.editor.version
        if name == "imagine":
            return {"job": self.worker.start(name, lambda report: self.bench.imagine(graph, version, report))}
        folder = self.workdir
        return {
            "job": self.worker.start(
                name, lambda report: self.bench.rearrange(graph, version, report, folder=folder)
            )
        }

    def imagine_view(self) -> dict[str, Any]:
        """The imagine job and its last result: the top-down scene and the edges that hold."""
        job = self.worker.snapshot("imagine")
        done = self.bench.imagined
        if done is None:
            return {"job": job, "result": None}
        goal = done.goal
        return {
            "job": job,
            "result": {
                "version": done.version,
                "stale": done.version != self.editor.version,
                "source": goal.source,
                "checks": done.checks,
                "topdown": topdown(self.scene.observation, goal),
                "removed": [int(n) for n in goal.removed],
                "unresolved": list(goal.meta.get("unresolved", []) or []),
                "seconds": round(done.seconds, 3),
            },
        }

    def rearrange_view(self) -> dict[str, Any]:
        """The rearrange job and its last result: steps, log, pictures, the edges on the final table;
        for a table from files the move plan (:meth:`sgbot.gui.planning.Planned.view`)."""
        job = self.worker.snapshot("rearrange")
        available = {"available": True, "mode": "simulate" if self.scene.simulated else "plan"}
        if not self.scene.simulated:
            planned = self.bench.planned
            result = None if planned is None else planned.view(job["runs"], self.editor.version)
            return {"job": job, "result": result, **available}
        done = self.bench.rearranged
        if done is None:
            return {"job": job, "result": None, **available}
        ex = done.execution
        steps = [
            {
                "index": s.index,
                "sentence": s.sentence,
                "action": s.action,
                "node": s.node,
                "cls": s.cls,
                "placed": s.placed,
                "image": f"/api/rearrange/step/{s.index}.png?run={job['runs']}"
                if s.image is not None
                else None,
            }
            for s in ex.steps
        ]
        result = {
            "version": done.version,
            "stale": done.version != self.editor.version,
            "complete": ex.complete,
            "reason": ex.reason,
            "moves": ex.moves,
            "log": list(ex.log),
            "steps": steps,
            "placed": ex.placed,
            "parked": ex.parked,
            "failed": {str(k): v for k, v in ex.failed.items()},
            "checks": done.checks,
            "images": {k: f"/api/rearrange/{k}.png?run={job['runs']}" for k in PICTURES},
            "seconds": round(done.seconds, 3),
        }
        return {"job": job, "result": result, **available}

    def step_png(self, index: int) -> bytes:
        """The top-down picture after move ``index`` of the last rearrangement."""
        done = self.bench.rearranged
        steps = done.execution.steps if done is not None else []
        if not 0 <= index < len(steps) or steps[index].image is None:
            raise NotFound(
                f"step: no picture of step {index} (the last rearrangement has {len(steps)} steps)"
            )
        return png(steps[index].image)

    def plan_file(self, name: str) -> Path:
        """The move plan's file ``name`` (``plan.json`` or ``plan.png``) in the working folder, as the
        last plan wrote it; :class:`NotFound` before a plan or for any other name."""
        if name not in (PLAN_JSON, PLAN_PNG):
            raise NotFound(f"plan: expected {PLAN_JSON} or {PLAN_PNG}, got {name!r}")
        planned = None if self.scene.simulated else self.bench.planned
        if planned is None or name not in planned.files:
            raise NotFound("plan: no move plan has been made yet (press Rearrange on a table from files)")
        return working_file(self.workdir, name, Path(name).suffix, exists=True)

    def plan_json(self) -> bytes:
        """The last move plan's ``plan.json`` (its bytes as written)."""
        return self.plan_file(PLAN_JSON).read_bytes()

    def picture_png(self, name: str) -> bytes:
        """``before``, ``after`` (top-down) or ``view`` (the viewer's camera) of the last rearrangement;
        ``plan`` (``plan.png``) of the last move plan of a table from files."""
        if not self.scene.simulated:
            if name not in PLAN_PICTURES:
                raise NotFound(f"picture: expected one of {', '.join(PLAN_PICTURES)}, got {name!r}")
            return self.plan_file(PLAN_PNG).read_bytes()
        done = self.bench.rearranged
        if name not in PICTURES:
            raise NotFound(f"picture: expected one of {', '.join(PICTURES)}, got {name!r}")
        if done is None:
            raise NotFound("picture: nothing has been rearranged yet")
        return png(getattr(done, name))
