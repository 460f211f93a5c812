"""SG-Bot's imagination stage: observation (+ goal graph) -> a concrete goal scene.

:class:`Imaginer` joins the coarse and the fine stage:

1. **Coarse**: the goal scene graph is the given one, or the commonsense graph of the observed
   classes (:func:`sgbot.graph.commonsense_graph`, with a ``support_table`` node); observed
   objects that are not in it (obstacles) are listed in :attr:`GoalScene.removed`.
2. **Shape priors**: ``beta_i = B_E(normalise_partial(P_i))`` for every observed object, from its
   partial cloud in the world frame (:func:`sgbot.imagine.nets.atlasnet.normalise_partial`), with the
   cloud's scale.
3. **Fine**: Graph-to-3D decodes the latent shape-aware graph ``{z, beta, class}`` (``z`` drawn
   from the Gaussian fitted to the training encodings, seeded) into a box (about the table
   centre; the shipped model lays the scene out around its centroid there), a yaw and a shape
   code ``alpha_hat`` per object (:mod:`sgbot.imagine.nets.graph2box`).
4. **Assembly** (each a named function below, each tested, applied in :data:`DEFAULT_FIXUPS`
   order and recorded in ``GoalScene.meta["fixups"]``):

   * :func:`scale_to_observed_height` (authors: target scaling) - the box (and so the cloud)
     is scaled uniformly so its height matches the observed height of the object;
   * :func:`rest_on_table` (authors: height correction) - every object the graph puts on the
     table stands on its top;
   * :func:`anchor_scene` (authors: plate anchoring) - the scene is shifted in x, y so that
     the anchor (the plate, else the largest object; :func:`sgbot.graph.choose_anchor`) stays
     where it was observed;
   * :func:`keep_on_table` (ours) - a box that anchoring pushed over the table's edge is moved
     back inside by the least shift (an unreachable goal otherwise stops execution);
   * :func:`satisfy_graph` (ours) - where the imagined boxes break an edge of the goal graph or
     overlap, the layout solver (:func:`sgbot.graph.solve_layout`) repairs them, warm-started
     at the imagined centres with sizes, yaws and the anchor kept, so boxes move only as far
     as the violations need; the repair is kept only if it breaks fewer edges without more
     overlaps (``meta["fixups"]["satisfy_graph"]`` says what it changed);
   * then :func:`fit_points_to_box`: ``A_D(alpha_hat)`` is stretched to the box, rotated by the
     yaw and moved to the box centre.

The weights are the shipped ones (``sgbot/weights``: ``atlas_shape.pt``, ``atlas_prior.pt``,
``graph.pt``, ``graph_dummy.pt``) unless a folder is given; ``dummy=True`` uses the variant
trained without shape priors (the paper's SG-Bot-dummy).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.base import vocab
from sgbot.graph.validate import check_graph_against_observation
from sgbot.scene.goal import GoalObject, GoalScene

__all__ = [
    "Imaginer",
    "DEFAULT_FIXUPS",
    "WEIGHT_FILES",
    "shipped_weights_dir",
    "fit_points_to_box",
    "rest_on_table",
    "scale_to_observed_height",
    "anchor_scene",
    "keep_on_table",
    "satisfy_graph",
    "observed_height",
    "table_supported",
]

#: Fix-ups applied by default, in this order.
DEFAULT_FIXUPS: tuple[str, ...] = (
    "scale_to_observed_height",
    "rest_on_table",
    "anchor_scene",
    "keep_on_table",
    "satisfy_graph",
)
#: File names of a weights folder.
WEIGHT_FILES: Mapping[str, str] = {
    "atlas-shape": "atlas_shape.pt",
    "atlas-prior": "atlas_prior.pt",
    "graph": "graph.pt",
    "graph-dummy": "graph_dummy.pt",
}


def shipped_weights_dir() -> Path:
    """The folder of the weights shipped inside the package (``sgbot/weights``)."""
    return Path(__file__).resolve().parent.parent / "weights"


# ----------------------------------------------------------------------------- fix-ups


def _box(b: Any, name: str) -> np.ndarray:
    a = np.asarray(b, dtype=np.float64).reshape(-1)
    if a.shape != (7,) or not np.all(np.isfinite(a)) or np.any(a[:3] <= 0):
        raise ValueError(
            f"{name}: expected a finite box [l, w, h, cx, cy, cz, yaw] with l, w, h > 0, got {b!r}"
        )
    return a


def fit_points_to_box(points: Any, box: Any) -> np.ndarray:
    """Place a canonical cloud in a box (the authors' ``fit_shapes_to_box`` plus the yaw).

    The cloud's axis-aligned extent is mapped onto ``[-l/2, l/2] x [-w/2, w/2] x [-h/2, h/2]``
    (non-uniform stretch; an axis with no extent is set to 0), rotated by ``yaw`` about +z and
    moved to the box centre.

    Args:
        points: ``(N, 3)`` points in the object's canonical frame (any scale).
        box: ``(7,)`` ``[l, w, h, cx, cy, cz, yaw]`` metres, radians, world frame.

    Returns:
        ``(N, 3)`` float64 world points; their yawed bounding box is ``box``.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0 or not np.all(np.isfinite(p)):
        raise ValueError(f"points: expected a finite non-empty (N, 3) array, got shape {p.shape}")
    b = _box(box, "box")
    lo, hi = p.min(0), p.max(0)
    ext = hi - lo
    q = np.where(ext > 1e-12, (p - (lo + hi) / 2) / np.where(ext > 1e-12, ext, 1.0), 0.0) * b[:3]
    c, s = math.cos(b[6]), math.sin(b[6])
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return q @ R.T + b[3:6]


def table_supported(graph: Any, nodes: Iterable[int]) -> set[int]:
    """The nodes of ``nodes`` that the graph puts on the table: a support relation (standing
    on, lying on, lying in) to a ``support_table`` node; every node when the graph has no
    ``support_table`` node, or when a node has no support edge at all (nothing else holds it)."""
    nodes = list(nodes)
    tables = set(graph.nodes_of_class(vocab.SUPPORT_CLASS)) if graph is not None else set()
    if not tables:
        return set(nodes)
    on_table, on_other = set(), set()
    for e in graph.edges:
        if e.name in vocab.SUPPORT_RELATIONS:
            (on_table if e.object in tables else on_other).add(e.subject)
    return {n for n in nodes if n in on_table or n not in on_other}


def rest_on_table(
    boxes: Mapping[int, Any], table: Any, nodes: Iterable[int] | None = None
) -> dict[int, np.ndarray]:
    """Boxes with every node of ``nodes`` (default: all) standing on the table top:
    ``cz = table.height + h / 2``.  The authors shift the whole imagined scene so that the
    imagined table top meets the real one; setting each table-supported object on the top is
    the same correction without the assumption that all errors are one common offset.

    Returns a new ``{node: (7,)}``; other boxes are copied unchanged."""
    out = {n: _box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    for n in out if nodes is None else nodes:
        if n in out:
            out[n][5] = float(table.height) + out[n][2] / 2
    return out


def observed_height(observed_box: Any, table: Any) -> float:
    """Height of an observed object resting on the table: the top of its observed box above the
    table top (``cz + h/2 - table.height``), which does not depend on a hidden bottom; the box's
    own ``h`` when the top is not above the table."""
    b = _box(observed_box, "observed_box")
    top = b[5] + b[2] / 2 - float(table.height)
    return float(top) if top > 1e-3 else float(b[2])


def scale_to_observed_height(
    boxes: Mapping[int, Any],
    observed: Mapping[int, Any],
    table: Any,
    *,
    min_height: float = 0.03,
    limits: tuple[float, float] = (0.5, 2.0),
) -> tuple[dict[int, np.ndarray], dict[int, float]]:
    """Scale each imagined box uniformly about its bottom centre so that its height is the
    observed height (:func:`observed_height`) - the authors' target scaling, done on the box so
    that the cloud fitted to it afterwards agrees.

    Flat objects (imagined and observed height below ``min_height``: cutlery, plates) are left
    alone: 3 mm of depth noise is a large part of their height, and a uniform scale would change
    their length by as much.  The factor is clipped to ``limits``.

    Returns:
        ``(new boxes, {node: factor applied})`` (nodes without an observation keep their box).
    """
    lo, hi = float(limits[0]), float(limits[1])
    if not (0 < lo <= 1 <= hi):
        raise ValueError(f"limits: expected (low, high) with 0 < low <= 1 <= high, got {limits!r}")
    out = {n: _box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    factors: dict[int, float] = {}
    for n, b in out.items():
        if n not in observed:
            continue
        h_obs = observed_height(observed[n], table)
        if max(b[2], h_obs) < min_height:
            continue
        s = float(np.clip(h_obs / b[2], lo, hi))
        bottom = b[5] - b[2] / 2
        b[:3] *= s
        b[5] = bottom + b[2] / 2
        factors[n] = s
    return out, factors


def anchor_scene(
    boxes: Mapping[int, Any], anchor: int | None, observed_box: Any | None, *, keep_yaw: bool = False
) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Shift every box in x, y so that the anchor's centre is where the anchor was observed
    (the authors' plate anchoring: the anchor never moves and the scene is built around it).

    Args:
        boxes: ``{node: (7,)}`` imagined boxes.
        anchor: the anchor node (``None``: nothing to do).
        observed_box: the anchor's observed box ``(7,)``.
        keep_yaw: also give the anchor its observed yaw (only meaningful when the observed
            box's yaw follows the object's canonical heading).

    Returns:
        ``(new boxes, shift (2,) metres applied)``.
    """
    out = {n: _box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    if anchor is None or observed_box is None or anchor not in out:
        return out, np.zeros(2)
    ob = _box(observed_box, "observed_box")
    shift = ob[3:5] - out[anchor][3:5]
    for b in out.values():
        b[3:5] += shift
    if keep_yaw:
        out[anchor][6] = ob[6]
    return out, shift


def keep_on_table(
    boxes: Mapping[int, Any], table: Any, nodes: Iterable[int] | None = None, *, margin: float | None = None
) -> tuple[dict[int, np.ndarray], dict[int, list[float]]]:
    """Move every box whose footprint leaves the table top back inside it, by the least x, y shift.

    Anchoring the scene to where the anchor was observed (:func:`anchor_scene`) can push the far
    side of the imagined layout over the table's edge (an anchor observed near the front edge, a
    layout predicted in front of it); such a goal is unreachable for execution. Each offending
    box is clamped on its own (the anchor, inside by construction, stays), so relations along
    the clamped axis may weaken; execution re-checks collisions.

    Args:
        boxes: ``{node: (7,)}`` boxes (world frame).
        table: a :class:`~sgbot.graph.TableSpec` (``length`` along x, ``width`` along y, centre
            ``cx``, ``cy``, ``margin``).
        nodes: the boxes to keep on the table (default: all).
        margin: clearance from the edge, metres (default: the table's margin).

    Returns:
        ``(new boxes, {node: [dx, dy] applied}`` for the boxes that moved).
    """
    out = {n: _box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    keep = set(out) if nodes is None else set(nodes) & set(out)
    m = float(table.margin if margin is None else margin)
    moved: dict[int, list[float]] = {}
    for n in sorted(keep):
        b = out[n]
        c, s_ = abs(math.cos(b[6])), abs(math.sin(b[6]))
        half = np.array([c * b[0] + s_ * b[1], s_ * b[0] + c * b[1]]) / 2.0
        lo = np.array([table.cx - table.length / 2, table.cy - table.width / 2]) + half + m
        hi = np.array([table.cx + table.length / 2, table.cy + table.width / 2]) - half - m
        centre = b[3:5].copy()
        # a footprint wider than the table cannot fit: centre it on that axis
        target = np.where(lo <= hi, np.clip(centre, lo, hi), (lo + hi) / 2.0)
        if np.any(np.abs(target - centre) > 1e-12):
            b[3:5] = target
            moved[n] = [round(float(d), 5) for d in target - centre]
    return out, moved


def satisfy_graph(
    boxes: Mapping[int, Any],
    graph: Any,
    table: Any,
    *,
    anchor: int | None = None,
    seed: int = 0,
    restarts: int = 0,
    drop_rounds: int = 0,
    max_iter: int = 200,
    gap: float = 0.01,
    min_overlap_area: float = 1e-4,
) -> tuple[dict[int, np.ndarray], dict[str, Any]]:
    """Repair imagined boxes that break edges of the goal graph or overlap, moving them as little as needed.

    A generative layout satisfies most edges but not all (a few centimetres on the wrong side of
    a neighbour, two footprints that touch); execution would then build a scene that does not
    match the user's graph. The layout solver (:func:`sgbot.graph.solve_layout`) is run with the
    boxes' own sizes and yaws, the anchor fixed where it is, and its first start at the imagined
    centres with hard terms only, so boxes move only as far as the violations need. The
    repair is kept only if it breaks fewer edges without adding overlaps, or as many edges with
    fewer overlaps; otherwise the boxes are returned unchanged.

    Args:
        boxes: ``{node: (7,)}`` world-frame boxes of the graph's objects (metres, radians).
        graph: the goal :class:`~sgbot.graph.SceneGraph` (``support_table`` nodes are the table).
        table: the :class:`~sgbot.graph.TableSpec`.
        anchor: the node that must not move (``None``: none).
        seed: the solver's seed (its fallback starts are seeded).
        restarts: seeded solver starts after the warm start, per round (0: the warm start only;
            seeded starts build a new layout rather than repair this one).
        drop_rounds: rounds that each set aside one edge the others make impossible (0: none;
            on the test split they bought nothing for their time).
        max_iter: optimiser iterations per solver start.
        gap: free space the solver keeps between boxes it separates, metres.
        min_overlap_area: footprints (same height level) overlapping by more than this many m^2
            count as overlapping.

    Returns:
        ``(boxes, report)``: ``report`` holds ``broken_before``/``broken_after`` (edges that do
        not hold), ``overlaps_before``/``overlaps_after``, ``applied`` and ``moved_cm``
        ``{node: distance}`` for the boxes that moved, or ``skipped`` with the reason.
    """
    from sgbot.graph import satisfied, solve_layout
    from sgbot.scene.boxes import footprint_overlaps

    out = {n: _box(b, f"boxes[{n}]").copy() for n, b in boxes.items()}
    cls_of = graph.classes
    table_nodes = [n for n, c in cls_of.items() if c == vocab.SUPPORT_CLASS]
    objects = [n for n in cls_of if n not in table_nodes]
    missing = [n for n in objects if n not in out]
    if missing:
        raise ValueError(f"boxes: no box for graph node(s) {missing}")
    floor = {n: round(float(out[n][5] - out[n][2] / 2), 3) for n in objects}

    def judge(bx: Mapping[int, np.ndarray]) -> tuple[int, int]:
        rep = satisfied(graph, {n: bx[n] for n in objects}, table=table)
        broken = sum(1 for c in rep.checks if c.holds is False)
        levels: dict[float, list[int]] = {}
        for n in objects:
            levels.setdefault(floor[n], []).append(n)
        return broken, sum(
            len(footprint_overlaps({n: bx[n] for n in ns}, min_overlap_area)) for ns in levels.values()
        )

    broken0, overlaps0 = judge(out)
    report: dict[str, Any] = {"broken_before": broken0, "overlaps_before": overlaps0, "applied": False}
    if broken0 == 0 and overlaps0 == 0:
        report.update(broken_after=0, overlaps_after=0)
        return out, report
    sizes = {n: out[n][:3] for n in objects}
    anchor_pose = None
    if anchor is not None and anchor in out:
        anchor_pose = (float(out[anchor][3]), float(out[anchor][4]), float(out[anchor][6]))
    try:
        layout = solve_layout(
            graph,
            sizes,
            table,
            seed,
            anchor=anchor if anchor_pose is not None else None,
            anchor_pose=anchor_pose,
            yaw={n: float(out[n][6]) for n in objects},
            yaw_jitter=0.0,
            start={n: out[n][3:5] for n in objects},
            restarts=restarts,
            gap=(gap, gap),
            drop_rounds=drop_rounds,
            max_iter=max_iter,
            align_jitter=0.0,
        )
    except ValueError as exc:  # e.g. a box larger than the table, or an anchor over its edge
        report.update(broken_after=broken0, overlaps_after=overlaps0, skipped=str(exc))
        return out, report
    repaired = {n: out[n].copy() for n in out}
    for n in objects:
        repaired[n][3:6] = layout.boxes[n][3:6]
    broken1, overlaps1 = judge(repaired)
    better = (broken1 < broken0 and overlaps1 <= overlaps0) or (broken1 == broken0 and overlaps1 < overlaps0)
    report.update(
        broken_after=broken1 if better else broken0, overlaps_after=overlaps1 if better else overlaps0
    )
    if not better:
        report["skipped"] = (
            f"the solver's layout breaks {broken1} edge(s) with {overlaps1} overlap(s): not better"
        )
        return out, report
    report["applied"] = True
    report["moved_cm"] = {
        str(n): round(float(np.linalg.norm(repaired[n][3:6] - out[n][3:6])) * 100, 2)
        for n in objects
        if np.linalg.norm(repaired[n][3:6] - out[n][3:6]) > 1e-6
    }
    return repaired, report


# ----------------------------------------------------------------------------- the stage


def _observation_objects(observation: Any) -> dict[int, Any]:
    objs = getattr(observation, "objects", None)
    if not isinstance(objs, Mapping):
        raise ValueError(
            "observation: expected an object with .objects {node: ObjectObservation} and .table, "
            f"got {type(observation).__name__}"
        )
    if getattr(observation, "table", None) is None:
        raise ValueError("observation: .table (a TableSpec) is missing")
    out = {}
    for n, o in objs.items():
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise ValueError(f"observation.objects: keys must be node ids (int), got {n!r}")
        for attr in ("cls", "points", "box"):
            if not hasattr(o, attr):
                raise ValueError(f"observation.objects[{n}]: has no .{attr}")
        out[int(n)] = o
    return out


class Imaginer:
    """Imagines goal scenes (see the module docstring).

    Args:
        weights: a folder with the weight files of :data:`WEIGHT_FILES`; ``None``: the shipped
            ones (:func:`shipped_weights_dir`).
        dummy: use Graph-to-3D without shape priors (``graph_dummy.pt``; B is not loaded).
        seed: seed of the latent draws and of the point resampling; the same seed, observation
            and graph give the same goal scene.
        points_per_object: points decoded per object (a regular grid on A's patches, rounded up
            to a multiple of the patch count).
        fixups: the fix-ups to apply (names of :data:`DEFAULT_FIXUPS`), in that order.
        rules: commonsense rules for ``graph=None`` (a table, a JSON path, or ``None``: shipped).
        keep_anchor_yaw: passed to :func:`anchor_scene`.

    Where the imagined scene stands on the table comes from ``anchor_scene`` (the observed
    anchor keeps its place): a graph model trained in the ``"centroid"`` frame (the shipped one,
    :attr:`~sgbot.imagine.nets.graph2box.GraphConfig.frame`) predicts the layout around the table
    centre, so without that fix-up its scene stays centred on the table.

    Raises:
        sgbot.imagine.checkpoints.CheckpointError: a weight file is missing, corrupt or does not
            match (the message names the file and the command that makes it).
    """

    def __init__(
        self,
        weights: str | os.PathLike[str] | None = None,
        dummy: bool = False,
        seed: int = 0,
        *,
        points_per_object: int = 2500,
        fixups: Sequence[str] = DEFAULT_FIXUPS,
        rules: Any = None,
        keep_anchor_yaw: bool = False,
        _models: Mapping[str, Any] | None = None,
    ) -> None:
        from sgbot.imagine.checkpoints import load_atlas, load_graph

        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: expected an int, got {seed!r}")
        if (
            isinstance(points_per_object, bool)
            or not isinstance(points_per_object, (int, np.integer))
            or points_per_object < 1
        ):
            raise ValueError(f"points_per_object: expected an int >= 1, got {points_per_object!r}")
        bad = [f for f in fixups if f not in DEFAULT_FIXUPS]
        if bad:
            raise ValueError(f"fixups: unknown {bad}; known: {list(DEFAULT_FIXUPS)}")
        self.dummy = bool(dummy)
        self.seed = int(seed)
        self.points_per_object = int(points_per_object)
        self.fixups = tuple(f for f in DEFAULT_FIXUPS if f in set(fixups))
        self.rules = rules
        self.keep_anchor_yaw = bool(keep_anchor_yaw)
        gkind = "graph-dummy" if self.dummy else "graph"
        self.versions: dict[str, str] = {}
        if _models is not None:
            self.shape = _models["shape"]
            self.prior = _models.get("prior")
            self.graph_model = _models["graph"]
            self.weights_dir: Path | None = None
        else:
            folder = shipped_weights_dir() if weights is None else Path(weights)
            self.weights_dir = folder
            self.shape, h = load_atlas(folder / WEIGHT_FILES["atlas-shape"], "atlas-shape")
            self.versions["atlas-shape"] = h.get("code_version", "")
            self.prior = None
            if not self.dummy:
                self.prior, h = load_atlas(folder / WEIGHT_FILES["atlas-prior"], "atlas-prior")
                self.versions["atlas-prior"] = h.get("code_version", "")
            self.graph_model, h = load_graph(folder / WEIGHT_FILES[gkind], gkind)
            self.versions[gkind] = h.get("code_version", "")
        gc = self.graph_model.config
        if gc.use_prior == self.dummy:
            raise ValueError(f"dummy={self.dummy} but the graph model has use_prior={gc.use_prior}")
        if gc.code_dim != self.shape.config.code_dim or (
            self.prior is not None and gc.code_dim != self.prior.config.code_dim
        ):
            raise ValueError("models: the graph model's code_dim does not match the auto-encoders'")
        if not self.dummy and self.prior is None:
            raise ValueError("models: a prior encoder (B) is needed unless dummy=True")

    @classmethod
    def from_models(
        cls, shape: Any, graph: Any, prior: Any = None, *, seed: int = 0, **kwargs: Any
    ) -> Imaginer:
        """An imaginer of in-memory models (A, the graph model, B; e.g. fresh tiny ones in tests)."""
        dummy = not graph.config.use_prior
        return cls(
            None, dummy=dummy, seed=seed, _models={"shape": shape, "graph": graph, "prior": prior}, **kwargs
        )

    # ------------------------------------------------------------------
    def goal_graph(self, observation: Any) -> Any:
        """The commonsense goal graph of the observed classes, with a ``support_table`` node
        (id 0 when free, else one above the largest observed id)."""
        from sgbot.graph import commonsense_graph

        objs = _observation_objects(observation)
        classes = {
            n: vocab.normalise_class(o.cls, argument=f"observation.objects[{n}].cls") for n, o in objs.items()
        }
        table_id = 0 if 0 not in classes else max(classes) + 1
        return commonsense_graph({table_id: vocab.SUPPORT_CLASS, **classes}, rules=self.rules)

    def imagine(self, observation: Any, graph: Any = None, *, seed: int | None = None) -> GoalScene:
        """The goal scene of an observation.

        Args:
            observation: an object with ``objects {node: obj}`` (``obj.cls``, ``obj.points (N, 3)``
                world metres, ``obj.box (7,)``) and ``table`` (a TableSpec).
            graph: the goal :class:`~sgbot.graph.SceneGraph` (node ids = observed node ids, plus
                optional ``support_table`` nodes); ``None``: the commonsense graph.
            seed: overrides the imaginer's seed for this call.

        Returns:
            A :class:`GoalScene` with every graph object, ``removed`` = observed objects not in
            the graph, ``meta``: seed, anchor, fix-up details, the predicted shape codes
            (``alpha``: ``{node: list}``, decodable with A), timings (ms).

        Raises:
            ValueError: a graph object that was not observed, or a class that differs from the
                observed one.
        """
        import torch

        from sgbot.graph import choose_anchor
        from sgbot.imagine.nets.atlasnet import normalise_partial, resample_points
        from sgbot.imagine.nets.graph2box import GraphBatch
        from sgbot.imagine.train.data import stable_seed

        t0 = time.perf_counter()
        seed = self.seed if seed is None else int(seed)
        objs = _observation_objects(observation)
        table = observation.table
        g = self.goal_graph(observation) if graph is None else graph
        object_nodes, removed = check_graph_against_observation(g, objs)
        cls_of = g.classes
        if not object_nodes:
            return GoalScene(
                {},
                removed,
                g,
                "sgbot-dummy" if self.dummy else "sgbot",
                {"seed": seed, "note": "no object stays on the table"},
            )

        # ---- shape priors
        t = g.to_tensors(add_root=True)
        n_all = len(t.node_ids)
        C = self.graph_model.config.code_dim
        beta = np.zeros((n_all, C), np.float32)
        log_scale = np.zeros(n_all, np.float32)
        has_prior = np.zeros(n_all, bool)
        obj_mask = np.array(
            [int(i) in objs and cls_of.get(int(i)) != vocab.SUPPORT_CLASS for i in t.node_ids]
        )
        obj_mask[t.root] = False
        if self.prior is not None:
            rows, clouds = [], []
            for i, nid in enumerate(t.node_ids.tolist()):
                if not obj_mask[i]:
                    continue
                pts = np.asarray(objs[nid].points, dtype=np.float64)
                if pts.ndim != 2 or pts.shape[1] != 3:
                    raise ValueError(
                        f"observation.objects[{nid}].points: expected (N, 3), got shape {pts.shape}"
                    )
                if pts.shape[0] == 0:
                    continue
                p, _, scale = normalise_partial(pts)
                rng = np.random.default_rng(stable_seed(seed, "beta", nid))
                clouds.append(resample_points(p, self.prior.config.input_points, rng))
                rows.append(i)
                log_scale[i] = math.log(max(scale, 1e-6))
            if rows:
                with torch.no_grad():
                    codes = self.prior.encode(torch.from_numpy(np.stack(clouds).astype(np.float32))).numpy()
                beta[rows] = codes
                has_prior[rows] = True
        t_prior = time.perf_counter()

        # ---- Graph-to-3D
        n_ = n_all
        sample = {
            "classes": t.classes,
            "triples": t.triples,
            "obj_mask": obj_mask,
            "boxes": np.zeros((n_, 6), np.float32),
            "yaw": np.zeros(n_, np.float32),
            "alpha": np.zeros((n_, C), np.float32),
            "beta": beta,
            "log_scale": log_scale,
            "has_prior": has_prior,
        }
        batch = GraphBatch.collate([sample])
        gen = torch.Generator().manual_seed(stable_seed(seed, "latent"))
        out = self.graph_model.generate(batch, gen)
        rel = out["boxes"].numpy().astype(np.float64)
        yaw = out["yaw"].numpy().astype(np.float64)
        alpha = out["alpha"]
        t_graph = time.perf_counter()

        boxes: dict[int, np.ndarray] = {}
        index_of: dict[int, int] = {}
        for i, nid in enumerate(t.node_ids.tolist()):
            if obj_mask[i]:
                b = rel[i]
                boxes[nid] = np.array(
                    [b[0], b[1], b[2], b[3] + table.cx, b[4] + table.cy, b[5] + table.height, yaw[i]]
                )
                index_of[nid] = i

        # ---- fix-ups
        meta_fix: dict[str, Any] = {}
        observed_boxes = {}
        for n in boxes:
            try:
                observed_boxes[n] = _box(objs[n].box, f"observation.objects[{n}].box")
            except ValueError:
                pass  # a degenerate observed box (e.g. h = 0): no scaling, no anchoring to it
        if "scale_to_observed_height" in self.fixups:
            boxes, factors = scale_to_observed_height(boxes, observed_boxes, table)
            meta_fix["scale_to_observed_height"] = {str(k): round(v, 4) for k, v in factors.items()}
        if "rest_on_table" in self.fixups:
            on = table_supported(g, boxes)
            boxes = rest_on_table(boxes, table, on)
            meta_fix["rest_on_table"] = sorted(on)
        anchor = choose_anchor(
            g, {n: (observed_boxes[n] if n in observed_boxes else boxes[n])[:3] for n in boxes}
        )
        if "anchor_scene" in self.fixups:
            boxes, shift = anchor_scene(
                boxes,
                anchor,
                observed_boxes.get(anchor) if anchor is not None else None,
                keep_yaw=self.keep_anchor_yaw,
            )
            meta_fix["anchor_scene"] = {"anchor": anchor, "shift": [round(float(s), 5) for s in shift]}
        if "keep_on_table" in self.fixups:
            boxes, moved = keep_on_table(boxes, table, table_supported(g, boxes))
            meta_fix["keep_on_table"] = {str(k): v for k, v in moved.items()}
        if "satisfy_graph" in self.fixups:
            # every object of g has a box here (check_graph_against_observation)
            boxes, rep_fix = satisfy_graph(
                boxes,
                g,
                table,
                anchor=anchor if "anchor_scene" in self.fixups else None,
                seed=stable_seed(seed, "satisfy_graph"),
            )
            meta_fix["satisfy_graph"] = rep_fix

        # ---- shapes
        patches = self.shape.config.patches
        per_patch = -(-self.points_per_object // patches)
        order = sorted(boxes)
        with torch.no_grad():
            codes = torch.stack([alpha[index_of[n]] for n in order])
            canon = self.shape.decode(codes, per_patch).numpy().astype(np.float64)
        objects = {}
        for k, n in enumerate(order):
            pts = fit_points_to_box(canon[k], boxes[n])
            objects[n] = GoalObject(n, cls_of[n], boxes[n], pts)
        t_end = time.perf_counter()
        meta = {
            "seed": seed,
            "dummy": self.dummy,
            "anchor": anchor,
            "fixups": meta_fix,
            "frame": self.graph_model.config.frame,
            "graph_source": "commonsense" if graph is None else "given",
            "weights": None if self.weights_dir is None else str(self.weights_dir),
            "versions": dict(self.versions),
            "prior_observed": sorted(int(t.node_ids[i]) for i in np.flatnonzero(has_prior)),
            "alpha": {int(n): [float(x) for x in alpha[index_of[n]].tolist()] for n in order},
            "ms": {
                "prior": round((t_prior - t0) * 1e3, 2),
                "graph": round((t_graph - t_prior) * 1e3, 2),
                "assembly": round((t_end - t_graph) * 1e3, 2),
                "total": round((t_end - t0) * 1e3, 2),
            },
        }
        return GoalScene(objects, removed, g, "sgbot-dummy" if self.dummy else "sgbot", meta)
