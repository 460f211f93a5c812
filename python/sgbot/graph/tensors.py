"""The Graph-to-3D tensor layout of a scene graph: integer arrays from a graph's parts and back, checked.

:class:`~sgbot.graph.core.GraphTensors` holds the arrays; this module computes and checks them.
Shapes: ``node_ids`` and ``classes`` ``(N,)`` int64, ``triples`` ``(E, 3)`` int64 rows ``[subject
index, relation id, object index]`` (indices into the nodes); the implicit ``_scene_`` root, when
present, has id :data:`ROOT_ID` and its ``_in_scene_`` edges (relation 0, object -> root).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.elements import Edge, Node

__all__ = ["ROOT_ID", "graph_arrays", "check_arrays", "graph_elements"]

#: Node id given to the implicit ``_scene_`` root in :class:`~sgbot.graph.core.GraphTensors`.
ROOT_ID: int = -1


def graph_arrays(
    node_ids: Sequence[int], node_classes: Sequence[str], edges: Iterable[Edge], *, add_root: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(node_ids, classes, triples, root index)`` of nodes (ids and class names in node order) and
    edges; with ``add_root`` the root comes last, with one ``_in_scene_`` edge per object after the
    graph's edges (root index -1 without)."""
    ids = list(node_ids)
    index = {nid: i for i, nid in enumerate(ids)}
    classes = [vocab.class_id(c) for c in node_classes]
    triples = [[index[e.subject], e.relation, index[e.object]] for e in edges]
    root = -1
    if add_root:
        root = len(ids)
        triples += [[i, vocab.IN_SCENE, root] for i in range(len(ids))]
        ids = ids + [ROOT_ID]
        classes.append(vocab.SCENE_CLASS_ID)
    return (
        np.asarray(ids, dtype=np.int64),
        np.asarray(classes, dtype=np.int64),
        np.asarray(triples, dtype=np.int64).reshape(-1, 3),
        root,
    )


def check_arrays(
    classes: Any, triples: Any, node_ids: Any | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """``(node_ids, classes, triples, root index)`` from array-likes (numpy or torch tensors), checking
    shapes and ranges (``ValueError`` naming the array).

    ``classes`` is ``(N,)``; ``triples`` is ``(E, 3)`` ``[s, rel, o]`` with indices into the nodes;
    ``node_ids`` defaults to ``0..N-1`` for objects and -1 for a ``_scene_`` node.
    """
    c = np.asarray(_to_numpy(classes))
    if c.ndim != 1 or (c.size and not np.issubdtype(c.dtype, np.integer)):
        raise ValueError(f"classes: expected an (N,) integer array, got shape {c.shape} {c.dtype}")
    c = c.astype(np.int64)
    if c.size and (c.min() < 0 or c.max() >= vocab.NUM_CLASSES):
        raise ValueError(f"classes: ids must lie in [0, {vocab.NUM_CLASSES - 1}], got {c.tolist()}")
    t = np.asarray(_to_numpy(triples))
    if t.size == 0:
        t = np.zeros((0, 3), dtype=np.int64)
    if t.ndim != 2 or t.shape[1] != 3 or not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"triples: expected an (E, 3) integer array, got shape {t.shape} {t.dtype}")
    t = t.astype(np.int64)
    n = c.shape[0]
    bad = np.nonzero((t[:, [0, 2]] < 0).any(1) | (t[:, [0, 2]] >= n).any(1))[0]
    if bad.size:
        raise ValueError(f"triples: rows {bad.tolist()} index nodes outside [0, {n - 1}]")
    badr = np.nonzero((t[:, 1] < 0) | (t[:, 1] >= vocab.NUM_RELATIONS))[0]
    if badr.size:
        raise ValueError(
            f"triples: rows {badr.tolist()} have relation ids outside [0, {vocab.NUM_RELATIONS - 1}]"
        )
    roots = np.nonzero(c == vocab.SCENE_CLASS_ID)[0]
    if roots.size > 1:
        raise ValueError(f"classes: at most one '_scene_' root, found at indices {roots.tolist()}")
    root = int(roots[0]) if roots.size else -1
    if node_ids is None:
        ids = np.arange(n, dtype=np.int64)
        if root >= 0:
            ids[root] = ROOT_ID
            ids[root + 1 :] -= 1
    else:
        ids = np.asarray(_to_numpy(node_ids)).astype(np.int64)
        if ids.shape != (n,):
            raise ValueError(f"node_ids: expected shape ({n},), got {ids.shape}")
    return ids, c, t, root


def graph_elements(
    node_ids: np.ndarray, classes: np.ndarray, triples: np.ndarray, root: int
) -> tuple[list[Node], list[Edge]]:
    """``(nodes, edges)`` of the arrays; the root and its relation-0 edges are left out, and any other
    edge touching the root raises ``ValueError`` (nothing is dropped silently)."""
    nodes = []
    for i, (nid, cid) in enumerate(zip(node_ids.tolist(), classes.tolist())):
        if i == root:
            continue
        nodes.append(Node(int(nid), vocab.CLASSES[cid]))
    edges = []
    for row, (s, r, o) in enumerate(triples.tolist()):
        if root >= 0 and o == root and r == vocab.IN_SCENE and s != root:
            continue
        if root >= 0 and root in (s, o):
            raise ValueError(
                f"triples: row {row} {[s, r, o]} touches the '_scene_' root but is not an "
                "_in_scene_ edge (object -> root, relation 0)"
            )
        edges.append(Edge(int(node_ids[s]), r, int(node_ids[o])))
    return nodes, edges


def _to_numpy(x: Any) -> Any:
    if hasattr(x, "detach") and hasattr(x, "cpu"):
        return x.detach().cpu().numpy()
    return x
