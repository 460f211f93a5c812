"""How close imagined goal scenes come to the true ones: :func:`measure_imaginer`, the
Graph-to-3D part of :func:`sgbot.imagine.train.measure.evaluate`.

Per test scene the imaginer imagines the goal from the observed initial state and the true goal
graph (without the objects perception missed); the boxes are compared with the true goal boxes
(IoU, centre, size and symmetry-aware yaw errors), the graph's edges are checked on them, the
imagined shapes are compared with the true instances, and a graph with the fork and the knife
swapped around the plate tests that edits are followed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch

from sgbot.base import vocab
from sgbot.base.hashing import stable_seed
from sgbot.data.loaders import table_of
from sgbot.graph import satisfied
from sgbot.graph.edit import set_relation
from sgbot.imagine.nets.atlasnet import chamfer_distance, normalise_canonical, resample_points
from sgbot.scene.boxes import box_iou, footprint_overlaps, symmetry_of

__all__ = ["measure_imaginer"]


def _yaw_error(a: float, b: float, cls: str) -> float | None:
    sym = symmetry_of(cls)
    if sym == "z":
        return None
    period = math.pi if sym == "d2" else 2 * math.pi
    d = (a - b) % period
    return float(min(d, period - d))


def _overlapping_pairs(boxes: Mapping[int, np.ndarray], min_area: float = 1e-4) -> tuple[int, int]:
    """``(pairs whose yawed footprints overlap by more than min_area m^2, pairs)``."""
    n = len(boxes)
    return len(footprint_overlaps(boxes, min_area)), n * (n - 1) // 2


def mean_of(xs: Sequence[float | None]) -> float | None:
    """The mean of the values that are not ``None`` (``None`` when there are none)."""
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def _shape_error(im: Any, alpha: Sequence[float], points: Any, seed: int, scene_id: str, node: int) -> float:
    """Chamfer distance between the imagined shape ``A_D(alpha_hat)`` and the true instance, both
    in A's normalised canonical frame (independent of the imagined box)."""
    with torch.no_grad():
        code = torch.tensor([alpha], dtype=torch.float32)
        xa = im.shape.decode(code, max(1, -(-1024 // im.shape.config.patches))).double()
    b = normalise_canonical(np.asarray(points))[0]
    rng = np.random.default_rng(stable_seed(seed, scene_id, node))
    xb = torch.from_numpy(resample_points(b, 1024, rng)[None])
    return float(chamfer_distance(xa, xb))


def _edited_edges(im: Any, observation: Any, g: Any, table: Any) -> tuple[int, int]:
    """The edited graph (fork and knife swap sides of the plate) imagined: ``(edited edges
    checked, edited edges that hold)``; ``(0, 0)`` for a scene without plate, fork and knife."""
    cls_of = g.classes
    plates = [n for n, c in cls_of.items() if c == "plate"]
    forks = [n for n, c in cls_of.items() if c == "fork"]
    knives = [n for n, c in cls_of.items() if c == "knife"]
    if not (plates and forks and knives):
        return 0, 0
    e = g.copy()
    p, f, k = plates[0], forks[0], knives[0]
    set_relation(e, f, "right", p)
    set_relation(e, k, "left", p)
    ge = im.imagine(observation, e)
    rep_e = satisfied(e, ge.boxes(), table=table)
    edges = held = 0
    for c in rep_e.checks:
        if (c.edge.subject, c.edge.name, c.edge.object) in ((f, "right", p), (k, "left", p)):
            edges += 1
            held += bool(c.holds)
    return edges, held


def measure_imaginer(
    name: str,
    im: Any,
    tests: Sequence[Any],
    obs: Mapping[str, Any],
    default_table: Any,
    *,
    seed: int,
    progress: bool,
    say: Callable[[str], None],
) -> dict[str, Any]:
    """The metrics of imaginer ``im`` (called ``name`` in the log) on the test records, given
    their observations ``obs[scene_id]`` (see the module docstring).  One pass over the scenes
    with every metric gathered on the way."""
    from tqdm import tqdm  # deferred: tqdm only for a run

    ious, centre, size, yaw_err, shape_cd, ms = [], [], [], [], [], []
    n_edges = n_sat = 0
    ov_hit = ov_pairs = ov_true = 0
    var_edges = var_sat = 0
    ed_edges = ed_sat = 0
    by_cls: dict[str, list[float]] = {}
    sizes: list[int] = []
    for r in tqdm(tests, desc=f"imagine ({name})", disable=not progress, unit="scene"):
        table_r = table_of(r, default_table)
        o = obs[r.scene_id]
        g = r.goal_spec
        keep = [n for n in g.node_ids if g.node(n).cls == vocab.SUPPORT_CLASS or n in o.objects]
        g = g.subgraph(keep)  # an object perception missed cannot be imagined
        t = time.perf_counter()
        gs = im.imagine(o, g)
        ms.append((time.perf_counter() - t) * 1e3)
        sizes.append(len(gs.objects))
        rep = satisfied(g, gs.boxes(), table=table_r)
        h, tot = _overlapping_pairs(gs.boxes())
        ov_hit, ov_pairs = ov_hit + h, ov_pairs + tot
        ov_true += _overlapping_pairs({n: np.asarray(r.goal.boxes[n], float) for n in gs.objects})[0]
        n_edges += rep.evaluated
        n_sat += rep.n_satisfied
        if r.goal_source == "variant":
            var_edges += rep.evaluated
            var_sat += rep.n_satisfied
        for n, go in gs.objects.items():
            tb = np.asarray(r.goal.boxes[n], dtype=np.float64)
            iou = box_iou(go.box, tb)
            ious.append(iou)
            by_cls.setdefault(go.cls, []).append(iou)
            centre.append(float(np.linalg.norm(go.box[3:6] - tb[3:6])))
            size.append(float(np.mean(np.abs(go.box[:3] - tb[:3]))))
            yaw_err.append(_yaw_error(float(go.box[6]), float(tb[6]), go.cls))
            shape_cd.append(_shape_error(im, gs.meta["alpha"][n], r.objects[n].points, seed, r.scene_id, n))
        edges, held = _edited_edges(im, o, g, table_r)
        ed_edges, ed_sat = ed_edges + edges, ed_sat + held
    res = {
        "iou_mean": mean_of(ious),
        "iou_gt_0.25": float(np.mean(np.asarray(ious) > 0.25)) if ious else None,
        "iou_gt_0.5": float(np.mean(np.asarray(ious) > 0.5)) if ious else None,
        "centre_error_m": mean_of(centre),
        "size_error_m": mean_of(size),
        "yaw_error_rad": mean_of(yaw_err),
        "constraint_accuracy": n_sat / n_edges if n_edges else None,
        "edges": n_edges,
        "variant_graph_accuracy": var_sat / var_edges if var_edges else None,
        "variant_edges": var_edges,
        "edited_edge_accuracy": ed_sat / ed_edges if ed_edges else None,
        "edited_edges": ed_edges,
        "shape_chamfer_vs_true": mean_of(shape_cd),
        "objects": len(ious),
        "overlapping_pairs": ov_hit / ov_pairs if ov_pairs else None,
        "pairs": ov_pairs,
        "overlapping_pairs_true_goal": ov_true / ov_pairs if ov_pairs else None,
        "iou_by_class": {c: float(np.mean(v)) for c, v in sorted(by_cls.items())},
        "imagine_ms_median": float(np.median(ms)) if ms else None,
    }
    big = [m for m, n in zip(ms, sizes) if n >= 8]
    res["imagine_ms_median_8_objects"] = float(np.median(big)) if big else None
    res["scenes_8_objects"] = len(big)
    say(
        f"[eval] {name}: IoU {res['iou_mean']:.3f} (>0.25 {res['iou_gt_0.25']:.3f}, >0.5 {res['iou_gt_0.5']:.3f}), "
        f"centre {res['centre_error_m'] * 100:.2f} cm, size {res['size_error_m'] * 100:.2f} cm, "
        f"yaw {res['yaw_error_rad']:.3f} rad, constraints {res['constraint_accuracy']:.3f}, "
        f"edited {res['edited_edge_accuracy']}, overlapping pairs {res['overlapping_pairs']}, "
        f"shape CD {res['shape_chamfer_vs_true']:.4f}, "
        f"{res['imagine_ms_median']:.1f} ms/scene"
    )
    return res
