"""Validation of scene graphs: structure and contradictions, with messages naming the edges.

Kinds of :class:`~sgbot.graph.core.Issue` reported (all errors unless marked):

structure (also raised by :class:`SceneGraph` itself, collected here for documents):
    ``bad_json``, ``bad_document``, ``bad_node``, ``bad_edge``, ``unknown_class``,
    ``unknown_relation``, ``relation_mismatch``, ``scene_node``, ``duplicate_node``,
    ``duplicate_edge``, ``dangling``, ``self_edge``
contradictions:
    ``opposite``        A left B and A right B (or front/behind) on the same ordered pair
    ``mutual``          A left B and B left A (the pair ordered both ways)
    ``cycle``           a longer cycle in the left/right order (x) or the front/behind order (y),
                        e.g. A left B, B left C, C left A
    ``support_cycle``   A on/in B and B on/in A, or a longer support cycle
    ``support_kind``    more than one of standing on / lying on / lying in on one ordered pair
    ``support_spatial`` A on/in B and an order relation between A and B (A's centre lies over B,
                        so it is neither left, right, in front of nor behind it)
    ``table_relation``  the support table as subject of an edge, or ordered against an object
warnings:
    ``none_edge``       an explicit relation-0 ("none") edge; it constrains nothing
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from sgbot.base import vocab
from sgbot.graph.core import Edge, GraphError, Issue, SceneGraph

__all__ = [
    "ValidationReport",
    "validate",
    "validate_document",
    "order_arcs",
    "find_contradictions",
    "check_graph_against_observation",
]


@dataclass
class ValidationReport:
    """The outcome of :func:`validate`.

    Attributes:
        issues: every finding, errors first in detection order, then warnings.
        graph: the parsed graph, or ``None`` when the document could not be parsed.
    """

    issues: list[Issue] = field(default_factory=list)
    graph: SceneGraph | None = None

    @property
    def errors(self) -> list[Issue]:
        return [i for i in self.issues if i.severity == "error"]

    @property
    def warnings(self) -> list[Issue]:
        return [i for i in self.issues if i.severity == "warning"]

    @property
    def ok(self) -> bool:
        """True when there is no error (warnings allowed)."""
        return not self.errors

    def kinds(self) -> list[str]:
        return [i.kind for i in self.issues]

    def raise_if_invalid(self, *, strict: bool = False) -> None:
        """Raise :class:`GraphError` on errors (and on warnings when ``strict``)."""
        bad = self.issues if strict else self.errors
        if bad:
            raise GraphError(bad)

    def __str__(self) -> str:
        if not self.issues:
            return "ok: no problems found"
        head = f"{len(self.errors)} error(s), {len(self.warnings)} warning(s)"
        return head + "\n" + "\n".join(f"  {i}" for i in self.issues)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "issues": [
                {
                    "severity": i.severity,
                    "kind": i.kind,
                    "message": i.message,
                    "edges": [[e.subject, e.object, e.relation, e.name] for e in i.edges],
                    "nodes": list(i.nodes),
                }
                for i in self.issues
            ],
        }


_AXIS_NAME = {0: "left/right (x)", 1: "front/behind (y)"}


def order_arcs(edges: Iterable[Edge]) -> dict[int, dict[tuple[int, int], list[Edge]]]:
    """Per axis (0 = x, 1 = y), arcs ``(u, v)`` meaning ``coord(u) < coord(v)``, each with the
    edges that imply it (``A left B`` and ``B right A`` both give ``A -> B`` on x)."""
    arcs: dict[int, dict[tuple[int, int], list[Edge]]] = {0: defaultdict(list), 1: defaultdict(list)}
    for e in edges:
        name = e.name
        if name in vocab.RELATION_AXIS:
            axis, sign = vocab.RELATION_AXIS[name]
            arc = (e.subject, e.object) if sign > 0 else (e.object, e.subject)
            arcs[axis][arc].append(e)
    return arcs


def _sccs(nodes: Sequence[int], succ: Mapping[int, Sequence[int]]) -> list[list[int]]:
    """Tarjan's strongly connected components (iterative), in a deterministic order."""
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[int] = []
    out: list[list[int]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(succ.get(root, ())))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ.get(w, ()))))
                    advanced = True
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(sorted(comp))
    return out


def _shortest_cycle(start: int, members: set[int], succ: Mapping[int, Sequence[int]]) -> list[int] | None:
    """Shortest cycle through ``start`` inside ``members`` (BFS), as a node list."""
    prev: dict[int, int] = {}
    q = deque([start])
    seen = {start}
    while q:
        v = q.popleft()
        for w in succ.get(v, ()):
            if w not in members:
                continue
            if w == start:
                path = [v]
                while path[-1] != start:
                    path.append(prev[path[-1]])
                return path[::-1]
            if w not in seen:
                seen.add(w)
                prev[w] = v
                q.append(w)
    return None


def _cycles(
    arcs: Mapping[tuple[int, int], list[Edge]], order: Mapping[Edge, int], limit: int = 32
) -> list[list[tuple[int, int]]]:
    """Up to ``limit`` cycles of the arc set, each as its list of arcs; every arc of a strongly
    connected component ends up in some reported cycle or the limit is hit."""
    remaining = dict(arcs)
    found: list[list[tuple[int, int]]] = []
    while len(found) < limit:
        succ: dict[int, list[int]] = defaultdict(list)
        for u, v in remaining:
            succ[u].append(v)
        nodes = sorted({u for u, _ in remaining} | {v for _, v in remaining})
        comps = [c for c in _sccs(nodes, succ) if len(c) > 1]
        if not comps:
            break
        progress = False
        for comp in comps:
            members = set(comp)
            cyc = _shortest_cycle(comp[0], members, succ)
            if cyc is None:  # pragma: no cover - an SCC always has a cycle through each node
                continue
            cyc_arcs = [(cyc[i], cyc[(i + 1) % len(cyc)]) for i in range(len(cyc))]
            found.append(cyc_arcs)
            # Break this cycle at its last arc (in graph order) and look again.
            last = max(cyc_arcs, key=lambda a: min(order[e] for e in remaining[a]))
            del remaining[last]
            progress = True
            if len(found) >= limit:
                break
        if not progress:  # pragma: no cover
            break
    return found


def find_contradictions(graph: SceneGraph) -> list[Issue]:
    """Every contradiction of ``graph`` (see the module docstring), in a deterministic order."""
    issues: list[Issue] = []
    d = graph.describe_edge
    classes = graph.classes
    order = {e: i for i, e in enumerate(graph.edges)}

    def sort_edges(es: Iterable[Edge]) -> tuple[Edge, ...]:
        return tuple(sorted(set(es), key=order.__getitem__))

    # Support table misuse.
    for e in graph.edges:
        if classes[e.subject] == vocab.SUPPORT_CLASS and e.name != "none":
            issues.append(
                Issue(
                    "table_relation",
                    f"'{d(e)}': the support table carries the objects; it cannot be the subject of "
                    f"'{e.name}'",
                    edges=(e,),
                    nodes=(e.subject,),
                )
            )
        elif classes[e.object] == vocab.SUPPORT_CLASS and e.name in vocab.ORDER_RELATIONS:
            issues.append(
                Issue(
                    "table_relation",
                    f"'{d(e)}': an object on the table cannot be '{e.name}' of the table itself",
                    edges=(e,),
                    nodes=(e.subject, e.object),
                )
            )

    # Order relations: pairwise conflicts, then longer cycles, per axis.
    arcs = order_arcs(graph.edges)
    for axis in (0, 1):
        ax = arcs[axis]
        pair_done: set[frozenset[int]] = set()
        two_cycle_arcs: set[tuple[int, int]] = set()
        for (u, v), es in ax.items():
            key = frozenset((u, v))
            if (v, u) not in ax or key in pair_done:
                continue
            pair_done.add(key)
            involved = sort_edges(es + ax[(v, u)])
            two_cycle_arcs.update({(u, v), (v, u)})
            same_pair = any(
                a.subject == b.subject and a.object == b.object and a != b for a in involved for b in involved
            )
            kind = "opposite" if same_pair else "mutual"
            what = (
                "the same pair is related both ways"
                if kind == "opposite"
                else "each object is placed on the same side of the other"
            )
            issues.append(
                Issue(
                    kind,
                    f"{_AXIS_NAME[axis]} contradiction, {what}: " + "; ".join(f"'{d(e)}'" for e in involved),
                    edges=involved,
                    nodes=tuple(sorted(key)),
                )
            )
        rest = {a: es for a, es in ax.items() if a not in two_cycle_arcs}
        for cyc in _cycles(rest, order):
            involved = tuple(min(rest[a], key=order.__getitem__) for a in cyc)
            nodes_in = tuple(a[0] for a in cyc)
            issues.append(
                Issue(
                    "cycle",
                    f"cycle in the {_AXIS_NAME[axis]} order: "
                    + " -> ".join(f"'{d(e)}'" for e in involved)
                    + f" (nodes {', '.join(graph.label(n) for n in nodes_in)} cannot all be ordered)",
                    edges=involved,
                    nodes=nodes_in,
                )
            )

    # Support relations.
    support = [e for e in graph.edges if e.name in vocab.SUPPORT_RELATIONS]
    by_pair: dict[tuple[int, int], list[Edge]] = defaultdict(list)
    for e in support:
        by_pair[(e.subject, e.object)].append(e)
    for pair, es in by_pair.items():
        if len(es) > 1:
            issues.append(
                Issue(
                    "support_kind",
                    "one object is supported by another in more than one way: "
                    + "; ".join(f"'{d(e)}'" for e in es),
                    edges=sort_edges(es),
                    nodes=pair,
                )
            )
    sup_arcs = {pair: es for pair, es in by_pair.items()}
    done_pairs: set[frozenset[int]] = set()
    two = set()
    for (u, v), es in sup_arcs.items():
        if (v, u) in sup_arcs and frozenset((u, v)) not in done_pairs:
            done_pairs.add(frozenset((u, v)))
            two.update({(u, v), (v, u)})
            involved = sort_edges(es + sup_arcs[(v, u)])
            issues.append(
                Issue(
                    "support_cycle",
                    "two objects support each other: " + "; ".join(f"'{d(e)}'" for e in involved),
                    edges=involved,
                    nodes=tuple(sorted((u, v))),
                )
            )
    rest_sup = {a: es for a, es in sup_arcs.items() if a not in two}
    for cyc in _cycles(rest_sup, order):
        involved = tuple(min(rest_sup[a], key=order.__getitem__) for a in cyc)
        issues.append(
            Issue(
                "support_cycle",
                "cycle of support relations: " + " -> ".join(f"'{d(e)}'" for e in involved),
                edges=involved,
                nodes=tuple(a[0] for a in cyc),
            )
        )
    for e in support:
        spatial = [f for f in graph.edges_between(e.subject, e.object) if f.name in vocab.ORDER_RELATIONS]
        if spatial:
            involved = sort_edges([e, *spatial])
            issues.append(
                Issue(
                    "support_spatial",
                    f"'{d(e)}' puts the subject over the object, which contradicts "
                    + "; ".join(f"'{d(f)}'" for f in spatial),
                    edges=involved,
                    nodes=(e.subject, e.object),
                )
            )
    return issues


def validate(graph: SceneGraph | Mapping[str, Any]) -> ValidationReport:
    """Check a graph (or a JSON document of one) and report every problem.

    Structural problems of a document (unknown class or relation, dangling ids, self edges,
    duplicates, malformed rows) are collected together; when the document parses, its
    contradictions are reported too.  Nothing is dropped: every edge named by a problem is in
    that issue's ``edges``.
    """
    if not isinstance(graph, SceneGraph):
        return validate_document(graph)
    issues = find_contradictions(graph)
    for e in graph.edges:
        if e.relation == vocab.NONE_RELATION:
            issues.append(
                Issue(
                    "none_edge",
                    f"'{graph.describe_edge(e)}' has relation 'none' (id 0), which constrains nothing; "
                    "it is kept as given",
                    edges=(e,),
                    severity="warning",
                )
            )
    errors = [i for i in issues if i.severity == "error"]
    warnings = [i for i in issues if i.severity != "error"]
    return ValidationReport(errors + warnings, graph)


def validate_document(data: Mapping[str, Any] | str) -> ValidationReport:
    """Like :func:`validate` for JSON text or an already-decoded JSON object."""
    from sgbot.graph.io import graph_from_dict, loads

    try:
        graph = loads(data) if isinstance(data, str) else graph_from_dict(data)
    except GraphError as exc:
        return ValidationReport(list(exc.issues), None)
    return validate(graph)


def check_graph_against_observation(graph: Any, objs: Mapping[int, Any]) -> tuple[list[int], tuple[int, ...]]:
    """``(kept object nodes, removed nodes)`` of a goal graph and the observed objects.

    Raises:
        ValueError: a graph object that was not observed, or a class that differs from the observed one.
    """
    from sgbot.base import vocab
    from sgbot.graph.core import SceneGraph

    if not isinstance(graph, SceneGraph):
        raise ValueError(f"graph: expected a SceneGraph or None, got {type(graph).__name__}")
    cls_of = graph.classes
    kept = sorted(n for n, c in cls_of.items() if c != vocab.SUPPORT_CLASS)
    unseen = [n for n in kept if n not in objs]
    if unseen:
        raise ValueError(
            f"graph: node(s) {unseen} are not observed (observed: {sorted(objs)}); the goal can only "
            "hold objects that are on the table"
        )
    wrong = [
        f"{n}: graph {cls_of[n]!r} vs observed {objs[n].cls!r}"
        for n in kept
        if vocab.normalise_class(objs[n].cls) != cls_of[n]
    ]
    if wrong:
        raise ValueError(f"graph: classes differ from the observation ({'; '.join(wrong)})")
    removed = tuple(sorted(n for n in objs if n not in cls_of))
    return kept, removed
