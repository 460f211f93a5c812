"""Result tables and plots from a folder of per-scene records (:mod:`sgbot.evaluation.results`).

:func:`write_report` reads every record under a folder, summarises each method
(:func:`summarise`), and writes a Markdown report laid out like the paper's Table I — methods as
rows; R_e, t_e (cm), R_f, t_f (cm) with the symmetry-aware R_e / R_f beside the plain ones;
success at IoU > 0.25 and > 0.5 (%); goal-graph constraint accuracy (%); moves; FID and FID-CLIP
(when a fidelity record says they were computed); and our weight-free layout Fréchet distance and
chamfer distance, marked as not comparable to FID — plus a per-class table and two PNG plots
(error distributions per method; success rate against the IoU threshold).

Aggregation (the paper does not state its convention): ``by="scene"`` (default) takes the mean
over the objects of each scene, then the mean over scenes; ``by="object"`` pools every object of
the split (and sums constraint counts over scenes).  Error distributions always show objects.
Scenes whose run failed before any object was measured (``status: "error"`` and no objects) are
counted in the "scenes" column and excluded from the means.

Plots use matplotlib's object API (``matplotlib.figure.Figure``, rendered by Agg), so no global
backend is switched.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sgbot.evaluation.results import FidelityRecord, LoadedResults, SceneResult, load_results

__all__ = [
    "METHOD_ORDER",
    "OBJECT_METRICS",
    "MethodSummary",
    "summarise",
    "success_curve",
    "per_class",
    "markdown_report",
    "plot_errors",
    "plot_success_curve",
    "ReportFiles",
    "write_report",
]

#: Row order of the tables (other methods follow alphabetically).
METHOD_ORDER: tuple[str, ...] = ("sgbot", "sgbot-dummy", "graph-placement", "structformer", "oracle-goal")
#: Per-object metrics averaged in the tables (radians and metres as stored).
OBJECT_METRICS: tuple[str, ...] = (
    "R_e",
    "R_e_sym",
    "t_e",
    "R_f",
    "R_f_sym",
    "t_f",
    "iou",
    "iou_sym",
    "success_25",
    "success_50",
)

#: The paper's Table I / II on the authors' data (not ours), for orientation only.
PAPER_TABLE: Mapping[str, Mapping[str, float]] = {
    "StructFormer": {
        "R_e": 0.28,
        "t_e": 10.58,
        "R_f": 0.18,
        "t_f": 11.17,
        "iou25": 28.03,
        "iou50": 14.01,
        "fid": 91.46,
        "fid_clip": 6.32,
    },
    "Socratic Models": {
        "t_e": 12.09,
        "t_f": 13.36,
        "iou25": 43.71,
        "iou50": 36.58,
        "fid": 86.46,
        "fid_clip": 6.96,
    },
    "SG-Bot": {
        "R_e": 0.38,
        "t_e": 4.49,
        "R_f": 0.09,
        "t_f": 4.61,
        "iou25": 53.92,
        "iou50": 34.20,
        "fid": 58.29,
        "fid_clip": 3.91,
    },
    "SG-Bot-dummy": {
        "R_f": 0.09,
        "t_f": 4.86,
        "iou25": 46.32,
        "iou50": 27.08,
        "fid": 64.28,
        "fid_clip": 4.20,
    },
}


def _order(methods: Iterable[str]) -> list[str]:
    ms = set(methods)
    return [m for m in METHOD_ORDER if m in ms] + sorted(ms - set(METHOD_ORDER))


def _check_by(by: str) -> str:
    if by not in ("scene", "object"):
        raise ValueError(
            f"by: expected 'scene' (mean over objects, then scenes) or 'object' (pooled), got {by!r}"
        )
    return by


def _values(objs: Sequence[Any], key: str) -> list[float]:
    return [float(getattr(o, key)) for o in objs if getattr(o, key) is not None]


def _mean(xs: Sequence[float]) -> float | None:
    return float(np.mean(xs)) if len(xs) else None


def _aggregate(scenes: Sequence[SceneResult], key: str, by: str) -> float | None:
    if by == "object":
        return _mean([v for s in scenes for v in _values(s.objects, key)])
    per_scene = [_mean(_values(s.objects, key)) for s in scenes]
    return _mean([v for v in per_scene if v is not None])


@dataclass
class MethodSummary:
    """One row of the table (radians, metres, fractions in [0, 1]; the Markdown converts).

    ``None`` means not measured (e.g. ``R_e`` of a method that predicts no moves).
    """

    method: str
    by: str
    scenes: int
    errors: int
    empty: int
    objects: int
    metrics: dict[str, float | None] = field(default_factory=dict)
    constraint_accuracy: float | None = None
    moves: float | None = None
    seconds: float | None = None
    chamfer: float | None = None
    layout_fd: float | None = None
    layout_fd_reason: str = ""
    fid: Any = None
    fid_clip: Any = None

    def __getitem__(self, key: str) -> float | None:
        return self.metrics[key]


def _layout_fd(scenes: Sequence[SceneResult]) -> tuple[float | None, str]:
    from sgbot.evaluation.fidelity import LAYOUT_FEATURES, frechet_distance_features, layout_descriptors

    fa, fb = [], []
    for s in scenes:
        objs = [o for o in s.objects if o.final_box is not None and o.goal_box is not None]
        if len(objs) < 2:
            continue
        cls = {o.node: o.cls for o in objs}
        fa.append(layout_descriptors({o.node: o.final_box for o in objs}, cls))
        fb.append(layout_descriptors({o.node: o.goal_box for o in objs}, cls))
    xa = np.vstack(fa) if fa else np.zeros((0, len(LAYOUT_FEATURES)))
    xb = np.vstack(fb) if fb else np.zeros((0, len(LAYOUT_FEATURES)))
    if len(xa) < 2:
        return None, f"needs >= 2 non-anchor objects with final and goal boxes, got {len(xa)}"
    return frechet_distance_features(xa, xb), ""


def summarise(
    results: LoadedResults | Sequence[SceneResult],
    *,
    by: str = "scene",
    fidelity: Mapping[str, FidelityRecord] | None = None,
) -> list[MethodSummary]:
    """One :class:`MethodSummary` per method, in :data:`METHOD_ORDER`.

    Args:
        results: what :func:`sgbot.evaluation.results.load_results` returned, or scene records.
        by: ``"scene"`` (mean over each scene's objects, then over scenes) or ``"object"`` (pooled).
        fidelity: fidelity records by method (default: those of ``results``).
    """
    by = _check_by(by)
    if isinstance(results, LoadedResults):
        scenes, fid = list(results.scenes), dict(results.fidelity)
    else:
        scenes, fid = list(results), {}
    if fidelity is not None:
        fid = dict(fidelity)
    out = []
    for m in _order({s.method for s in scenes} | set(fid)):
        ss = [s for s in scenes if s.method == m]
        measured = [s for s in ss if s.objects]
        row = MethodSummary(
            method=m,
            by=by,
            scenes=len(ss),
            errors=sum(s.status == "error" for s in ss),
            empty=len(ss) - len(measured),
            objects=sum(len(s.objects) for s in measured),
            metrics={k: _aggregate(measured, k, by) for k in OBJECT_METRICS},
        )
        if by == "object":
            ev = sum(s.constraints_evaluated or 0 for s in measured if s.constraint_accuracy is not None)
            sat = sum(s.constraints_satisfied or 0 for s in measured if s.constraint_accuracy is not None)
            row.constraint_accuracy = sat / ev if ev else None
        else:
            row.constraint_accuracy = _mean(
                [s.constraint_accuracy for s in measured if s.constraint_accuracy is not None]
            )
        row.moves = _mean([float(s.moves) for s in measured if s.moves is not None])
        row.seconds = _mean([s.timings["total"] for s in ss if "total" in s.timings])
        row.chamfer = _mean([s.chamfer for s in measured if s.chamfer is not None])
        if measured:
            row.layout_fd, row.layout_fd_reason = _layout_fd(measured)
        else:
            row.layout_fd_reason = "no measured scenes"
        if m in fid:
            row.fid, row.fid_clip = fid[m].fid, fid[m].fid_clip
        out.append(row)
    return out


def success_curve(
    scenes: Sequence[SceneResult], thresholds: Sequence[float], *, by: str = "scene"
) -> np.ndarray:
    """Success rate (fraction) at each threshold ``t`` (success: ``iou > t``), aggregated ``by``."""
    by = _check_by(by)
    thr = np.asarray(thresholds, dtype=np.float64).reshape(-1)
    measured = [s for s in scenes if s.objects]
    if not measured:
        return np.full(thr.shape, np.nan)
    if by == "object":
        iou = np.array([o.iou for s in measured for o in s.objects])
        return (iou[None, :] > thr[:, None]).mean(axis=1)
    rates = [(np.array([o.iou for o in s.objects])[None, :] > thr[:, None]).mean(axis=1) for s in measured]
    return np.mean(rates, axis=0)


def per_class(scenes: Sequence[SceneResult]) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """``{method: {class: {"n", "t_f", "R_f", "R_f_sym", "iou", "success_25"}}}`` pooled over objects."""
    out: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for s in scenes:
        for o in s.objects:
            out.setdefault(s.method, {}).setdefault(o.cls, {}).setdefault("_objs", []).append(o)  # type: ignore[union-attr]
    for _m, by_cls in out.items():
        for _c, d in by_cls.items():
            objs = d.pop("_objs")  # type: ignore[assignment]
            d["n"] = len(objs)  # type: ignore[arg-type]
            for k in ("t_f", "R_f", "R_f_sym", "iou", "success_25"):
                d[k] = _mean(_values(objs, k))  # type: ignore[arg-type]
    return out


# ----------------------------------------------------------------------------- Markdown


def _f(v: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v * scale:.{digits}f}"


def _fid_cell(r: Any, notes: list[str]) -> str:
    if r is None:
        return "not run"
    if r.status == "ok":
        return f"{r.value:.2f}"
    note = f"{r.name} {r.status}: {r.reason}"
    if note not in notes:
        notes.append(note)
    return f"n/a[^f{notes.index(note) + 1}]"


def markdown_report(
    summaries: Sequence[MethodSummary],
    *,
    classes: Mapping[str, Mapping[str, Mapping[str, Any]]] | None = None,
    plots: Mapping[str, str] | None = None,
    source: str | None = None,
    ambiguity: Mapping[str, Any] | None = None,
) -> str:
    """The Markdown text: the main table, notes on every column, the layout-ambiguity table
    (``ambiguity``: a :func:`~sgbot.evaluation.ambiguity.layout_ambiguity` result), the
    per-class table and the plot links (``plots``: ``{caption: relative path}``)."""
    by = summaries[0].by if summaries else "scene"
    lines = ["# Rearrangement results", ""]
    if source:
        lines += [
            f"Results: `{source}`. Aggregation: "
            + (
                "mean over each scene's objects, then over scenes."
                if by == "scene"
                else "all objects pooled (constraint counts summed over scenes)."
            ),
            "",
        ]
    head = [
        "Method",
        "scenes",
        "objects",
        "R_e (rad)",
        "R_e sym",
        "t_e (cm)",
        "R_f (rad)",
        "R_f sym",
        "t_f (cm)",
        "IoU>0.25 (%)",
        "IoU>0.5 (%)",
        "constraints (%)",
        "moves",
        "FID",
        "FID-CLIP",
        "layout FD (cm²)†",
        "chamfer (cm)†",
    ]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "|".join([":---"] + ["---:"] * (len(head) - 1)) + "|")
    notes: list[str] = []
    for s in summaries:
        scenes = str(s.scenes) + (f" ({s.empty} unmeasured)" if s.empty else "")
        cells = [
            f"`{s.method}`",
            scenes,
            str(s.objects),
            _f(s["R_e"]),
            _f(s["R_e_sym"]),
            _f(s["t_e"], 100),
            _f(s["R_f"]),
            _f(s["R_f_sym"]),
            _f(s["t_f"], 100),
            _f(s["success_25"], 100),
            _f(s["success_50"], 100),
            _f(s.constraint_accuracy, 100),
            _f(s.moves),
            _fid_cell(s.fid, notes),
            _fid_cell(s.fid_clip, notes),
            _f(s.layout_fd, 1e4, 3),
            _f(s.chamfer, 100),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "- R_e, t_e: the predicted move `T_goal_initial` against the true one "
        "(`T_world_goal · inv(T_world_initial)`): geodesic angle, and the distance between the centre the predicted "
        "move gives and the true goal centre. R_f, t_f: the final pose in the simulator against the true goal pose.",
        "- *sym* columns: the same rotation errors modulo the object's symmetry (plate, bowl, can: any turn about "
        "their own z axis; box: the 180° turns of a cuboid); the plain columns are the paper's definition.",
        "- IoU: a real 3-D IoU of the final and the true goal box (yawed footprints intersected as polygons, times "
        "the z overlap, over the union). The authors' helper divides by the smaller volume instead (`iom` in the "
        "records); success means IoU > threshold.",
        "- constraints: edges of the goal scene graph that hold on the final boxes (the authors' relation tests); "
        "moves: moves the executor made per scene.",
        "- FID / FID-CLIP (clean-fid, rendered final vs true goal scenes): computed only with feature weights on "
        "disk; `not run` when no fidelity record exists.",
        "- † ours, weight-free and **not comparable to the paper's FID**: layout FD is the Fréchet distance "
        "between per-object layout descriptors (offsets from the scene's anchor, footprint, height, spacing) of "
        "final vs true goal boxes; chamfer is the mean symmetric chamfer distance between the final and the true "
        "goal scene clouds.",
    ]
    for s in summaries:
        if s.layout_fd is None and s.layout_fd_reason:
            lines.append(f"- layout FD of `{s.method}`: {s.layout_fd_reason}.")
    if any(s["iou"] is not None for s in summaries):
        lines.append(
            "- mean IoU (and with round objects' box turned to the goal yaw, `iou_sym`): "
            + ", ".join(
                f"`{s.method}` {_f(s['iou'])} ({_f(s['iou_sym'])})" for s in summaries if s["iou"] is not None
            )
            + "."
        )
    if any(s.seconds is not None for s in summaries):
        lines.append(
            "- mean seconds per scene: "
            + ", ".join(f"`{s.method}` {s.seconds:.1f}" for s in summaries if s.seconds is not None)
            + "."
        )
    for i, n in enumerate(notes):
        lines.append(f"\n[^f{i + 1}]: {n}")
    if ambiguity:
        from sgbot.evaluation.ambiguity import format_ambiguity

        lines += [
            "",
            "## How much the goal graph leaves open",
            "",
            format_ambiguity(ambiguity).rstrip(),
            "",
            "A method that sees the initial scene and the goal graph but not the generator's random draw cannot "
            "tell which admitted layout is the true goal: the mean of the draws is about the best single guess "
            "per object (`sgbot ambiguity`, `sgbot.evaluation.ambiguity`).",
        ]
    if classes:
        cls_names = sorted({c for d in classes.values() for c in d})
        lines += [
            "",
            "## Per class (objects pooled): t_f (cm) / IoU>0.25 (%) / n",
            "",
            "| Method | " + " | ".join(cls_names) + " |",
            "|:---|" + "|".join(["---:"] * len(cls_names)) + "|",
        ]
        for s in summaries:
            d = classes.get(s.method, {})
            cells = []
            for c in cls_names:
                if c in d:
                    e = d[c]
                    cells.append(f"{_f(e['t_f'], 100)} / {_f(e['success_25'], 100, 0)} / {e['n']}")
                else:
                    cells.append("")
            lines.append(f"| `{s.method}` | " + " | ".join(cells) + " |")
    labels = {
        "R_e": "R_e",
        "t_e": "t_e (cm)",
        "R_f": "R_f",
        "t_f": "t_f (cm)",
        "iou25": "IoU>0.25 %",
        "iou50": "IoU>0.5 %",
        "fid": "FID",
        "fid_clip": "FID-CLIP",
    }
    lines += [
        "",
        "For orientation only, the paper's Table I/II on the authors' data (not ours): "
        + "; ".join(
            f"{k}: " + ", ".join(f"{labels[m]} {v:.2f}" for m, v in d.items()) for k, d in PAPER_TABLE.items()
        )
        + ".",
    ]
    if plots:
        lines.append("")
        for caption, rel in plots.items():
            lines += [f"![{caption}]({rel})", ""]
    return "\n".join(lines).rstrip() + "\n"


# ----------------------------------------------------------------------------- plots


def _save(fig: Any, path: Path) -> Path:
    from sgbot.base.files import atomic_savefig

    return atomic_savefig(fig, path)


def plot_errors(scenes: Sequence[SceneResult], path: str | os.PathLike[str]) -> Path:
    """Box plots of the per-object R_e, t_e (cm), R_f, t_f (cm) of every method; writes a PNG."""
    from matplotlib.figure import Figure

    methods = _order({s.method for s in scenes})
    fig = Figure(figsize=(max(8.0, 1.6 * len(methods) + 4), 7.5), dpi=100, layout="constrained")
    axes = fig.subplots(2, 2)
    for ax, (key, label, scale) in zip(
        axes.ravel(),
        [
            ("R_e", "R_e (rad)", 1.0),
            ("t_e", "t_e (cm)", 100.0),
            ("R_f", "R_f (rad)", 1.0),
            ("t_f", "t_f (cm)", 100.0),
        ],
    ):
        data = [
            np.array(_values([o for s in scenes if s.method == m for o in s.objects], key)) * scale
            for m in methods
        ]
        pos = [i + 1 for i, d in enumerate(data) if len(d)]
        if pos:
            ax.boxplot([data[i - 1] for i in pos], positions=pos, widths=0.6, showmeans=True)
        for i, d in enumerate(data):
            if not len(d):
                ax.text(
                    i + 1,
                    0.5,
                    "not measured",
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="grey",
                )
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=20, fontsize=8)
        ax.set_xlim(0.4, len(methods) + 0.6)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Per-object errors (boxes: quartiles, triangles: means)")
    return _save(fig, Path(path))


def plot_success_curve(
    scenes: Sequence[SceneResult], path: str | os.PathLike[str], *, by: str = "scene"
) -> Path:
    """Success rate (%) against the IoU threshold (0..1) per method, with the paper's 0.25 and 0.5
    marked; writes a PNG."""
    from matplotlib.figure import Figure

    thr = np.linspace(0.0, 1.0, 101)
    fig = Figure(figsize=(6.5, 4.5), dpi=100, layout="constrained")
    ax = fig.subplots()
    for m in _order({s.method for s in scenes}):
        rate = success_curve([s for s in scenes if s.method == m], thr, by=by)
        if np.all(np.isnan(rate)):
            continue
        ax.step(thr, rate * 100, where="post", label=m)
    for t in (0.25, 0.5):
        ax.axvline(t, color="grey", ls=":", lw=1)
    ax.set_xlabel("IoU threshold (success: IoU > threshold)")
    ax.set_ylabel("success (%)")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Success against the IoU threshold")
    return _save(fig, Path(path))


# ----------------------------------------------------------------------------- files


@dataclass
class ReportFiles:
    """What :func:`write_report` produced: the Markdown text, its path (``None`` when only
    returned), the plot paths and the summaries."""

    text: str
    markdown: Path | None
    plots: list[Path]
    summaries: list[MethodSummary]


def _load_ambiguity(src: str | os.PathLike[str] | Mapping[str, Any] | None) -> Mapping[str, Any] | None:
    import json

    if src is None or isinstance(src, Mapping):
        d = src
    else:
        try:
            d = json.loads(Path(src).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"ambiguity: cannot read {str(src)!r} ({exc})") from None
    if d is not None:
        need = {"scenes", "objects", "draws", "one_draw", "mean_of_draws"}
        if not isinstance(d, Mapping) or not need <= set(d):
            raise ValueError(f"ambiguity: not a `sgbot ambiguity` result (needs keys {sorted(need)})")
    return d


def write_report(
    results_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    by: str = "scene",
    plots: bool = True,
    ambiguity: str | os.PathLike[str] | Mapping[str, Any] | None = None,
) -> ReportFiles:
    """Read every record under ``results_dir`` and write the report.

    Args:
        results_dir: a folder of per-scene records (searched recursively).
        out: the Markdown file (default ``results_dir/report.md``); ``"-"`` writes no file and no
            plots (the text is returned).
        by: aggregation, ``"scene"`` or ``"object"``.
        plots: write ``<stem>_errors.png`` and ``<stem>_success_iou.png`` beside the Markdown.
        ambiguity: a ``sgbot ambiguity`` JSON file (or its loaded dict) to add under the table.
    """
    from sgbot.graph.io import atomic_write_text

    by = _check_by(by)
    amb = _load_ambiguity(ambiguity)
    loaded = load_results(results_dir)
    summaries = summarise(loaded, by=by)
    classes = per_class(loaded.scenes)
    if out is not None and str(out) == "-":
        return ReportFiles(
            markdown_report(summaries, classes=classes, source=str(results_dir), ambiguity=amb),
            None,
            [],
            summaries,
        )
    md = Path(results_dir) / "report.md" if out is None else Path(out)
    if not md.parent.is_dir():
        raise ValueError(f"out: folder {str(md.parent)!r} does not exist")
    written: list[Path] = []
    links: dict[str, str] = {}
    if plots:
        err = plot_errors(loaded.scenes, md.parent / f"{md.stem}_errors.png")
        cur = plot_success_curve(loaded.scenes, md.parent / f"{md.stem}_success_iou.png", by=by)
        written = [err, cur]
        links = {"Per-object error distributions": err.name, "Success against the IoU threshold": cur.name}
    text = markdown_report(summaries, classes=classes, plots=links, source=str(results_dir), ambiguity=amb)
    atomic_write_text(md, text)
    return ReportFiles(text, md, written, summaries)
