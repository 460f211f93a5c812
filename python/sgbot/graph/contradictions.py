"""Contradictions of a scene graph: order relations both ways or round a cycle, support misused.

The kinds of :class:`~sgbot.graph.elements.Issue` are listed in :mod:`sgbot.graph.validation`, which
reports them with the structural problems.  Arcs: per axis (0 = x, 1 = y), ``(u, v)`` means
``coord(u) < coord(v)``.
"""

from __future__ import annotations

from collections import defaultdict, deque
from collections.abc import Iterable, Mapping, Sequence

from sgbot.base import vocab
from sgbot.graph.core import SceneGraph
from sgbot.graph.elements import Edge, Issue

__all__ = ["order_arcs", "find_contradictions"]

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


def _sort_edges(es: Iterable[Edge], order: Mapping[Edge, int]) -> tuple[Edge, ...]:
    """The distinct edges of ``es`` in graph order (``order``: edge -> position)."""
    return tuple(sorted(set(es), key=order.__getitem__))


def _table_misuse(graph: SceneGraph) -> list[Issue]:
    """``table_relation`` issues: the support table as a subject, or ordered against an object."""
    issues: list[Issue] = []
    d = graph.describe_edge
    classes = graph.classes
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

    return issues


def _order_contradictions(graph: SceneGraph, order: Mapping[Edge, int]) -> list[Issue]:
    """``opposite``, ``mutual`` and ``cycle`` issues of the order relations, per axis."""
    issues: list[Issue] = []
    d = graph.describe_edge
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
            involved = _sort_edges(es + ax[(v, u)], order)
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

    return issues


def _support_contradictions(graph: SceneGraph, order: Mapping[Edge, int]) -> list[Issue]:
    """``support_kind``, ``support_cycle`` and ``support_spatial`` issues of the support relations."""
    issues: list[Issue] = []
    d = graph.describe_edge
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
                    edges=_sort_edges(es, order),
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
            involved = _sort_edges(es + sup_arcs[(v, u)], order)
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
            involved = _sort_edges([e, *spatial], order)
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


def find_contradictions(graph: SceneGraph) -> list[Issue]:
    """Every contradiction of ``graph`` (see :mod:`sgbot.graph.validation`), in a deterministic order:
    table misuse, then the order relations, then the support relations."""
    order = {e: i for i, e in enumerate(graph.edges)}
    return _table_misuse(graph) + _order_contradictions(graph, order) + _support_contradictions(graph, order)
