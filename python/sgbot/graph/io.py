"""Scene-graph files: one graph per JSON file, or the authors' ``relationships_{split}.json`` with many.

The document layout is :mod:`sgbot.graph.document`'s (the 3DSSG-style object of the authors'
dataset); :func:`load_graphs` / :func:`save_graphs` read and write the ``{"scans": [graph, ...]}``
file.  Reading names the file and, for a bad document, every problem in it
(:class:`~sgbot.graph.elements.GraphError`); writing is atomic (never half a file).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from sgbot.base.files import atomic_write_text
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import GraphError, Issue

__all__ = [
    "graph_to_dict",
    "graph_from_dict",
    "dumps",
    "loads",
    "read_text",
    "load_graph",
    "save_graph",
    "load_graphs",
    "save_graphs",
]


def graph_to_dict(graph: SceneGraph) -> dict[str, Any]:
    """The JSON object of one graph (:meth:`SceneGraph.to_dict`)."""
    return graph.to_dict()


def graph_from_dict(data: Mapping[str, Any], *, where: str = "graph") -> SceneGraph:
    """Parse one graph object; ``GraphError`` lists every problem found (with its location)."""
    return SceneGraph.from_dict(data, where=where)


def dumps(graph: SceneGraph, *, indent: int | None = 2) -> str:
    """JSON text of one graph (no NaN; relationship rows on one line each)."""
    return graph.to_json(indent=indent)


def loads(text: str, *, where: str = "graph") -> SceneGraph:
    """Parse JSON text of one graph.  A ``{"scans": [...]}`` document with exactly one scene is
    accepted too."""
    return SceneGraph.from_json(text, where=where)


def read_text(path: str | os.PathLike[str], argument: str) -> str:
    """The UTF-8 text of a file; ``ValueError`` ``"{argument}: cannot read ..."`` when it cannot be read."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{argument}: cannot read {str(p)!r}: {exc.strerror or exc}") from None


def load_graph(path: str | os.PathLike[str]) -> SceneGraph:
    """Read one graph from a JSON file (``-`` reads standard input)."""
    if str(path) == "-":
        return loads(sys.stdin.read(), where="<stdin>")
    return loads(read_text(path, "path"), where=str(Path(path)))


def save_graph(graph: SceneGraph, path: str | os.PathLike[str], *, indent: int | None = 2) -> Path:
    """Write one graph as JSON, atomically (the folder must exist)."""
    return atomic_write_text(path, dumps(graph, indent=indent), make_parents=False)


def load_graphs(path: str | os.PathLike[str]) -> list[SceneGraph]:
    """Read the authors' ``relationships_{split}.json`` (``{"scans": [graph, ...]}``), a JSON list
    of graphs, or a single graph (returned as a one-element list)."""
    p = Path(path)
    text = read_text(p, "path")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise GraphError([Issue("bad_json", f"{p}: not valid JSON: {exc}")]) from None
    if isinstance(data, Mapping) and "scans" in data:
        scans = data["scans"]
        where = f"{p}.scans"
    elif isinstance(data, list):
        scans, where = data, str(p)
    else:
        return [graph_from_dict(data, where=str(p))]
    if not isinstance(scans, list):
        raise GraphError([Issue("bad_document", f"{where}: expected a list of graphs")])
    return [graph_from_dict(s, where=f"{where}[{i}]") for i, s in enumerate(scans)]


def save_graphs(
    graphs: Iterable[SceneGraph], path: str | os.PathLike[str], *, indent: int | None = None
) -> Path:
    """Write ``{"scans": [graph, ...]}`` (the authors' relationships file layout), atomically."""
    doc = {"scans": [graph_to_dict(g) for g in graphs]}
    return atomic_write_text(path, json.dumps(doc, indent=indent, allow_nan=False) + "\n")
