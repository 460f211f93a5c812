"""The ``sgbot`` command line.

sgbot demo                 rearrange one cluttered table end to end and write a report folder
sgbot rearrange ...        rearrange one dataset scene towards its commonsense or a given goal graph
sgbot core-demo            exercise the native core on generated data and print a short report
sgbot graph ...            scene graphs: commonsense goals, checks, edits, drawings (sgbot graph -h)
sgbot dataset ...          tabletop datasets: generate, show, info (sgbot dataset -h)
sgbot train ...            train / evaluate the imagination models (sgbot train -h)
sgbot imagine ...          imagine a dataset scene's goal scene (boxes, yaw, points, pictures)
sgbot evaluate ...         run methods on a dataset split: per-scene JSON results, resumable (sgbot evaluate -h)
sgbot report RESULTS/      a Markdown table (the paper's Table I) and plots from per-scene results
sgbot baseline-train ...   train the learned baseline of the evaluation (structformer)
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

import numpy as np

from sgbot.base.version import __version__


def _core_demo(args: argparse.Namespace) -> int:
    from sgbot.native.collision import ConvexHull
    from sgbot.native.geometry import backproject
    from sgbot.native.match import match
    from sgbot.native.occupancy import check_occupancy
    from sgbot.sim.synthetic import add_s, make_cases

    rng = np.random.default_rng(args.seed)
    print(f"sgbot {__version__} core demo (seed {args.seed}, {args.threads} thread(s))")

    # 1. Registration: partial depth views of real meshes against dense goal clouds.
    t0 = time.perf_counter()
    cases = make_cases(args.cases, meshes=args.meshes, seed=args.seed)
    print(
        f"  rendered {len(cases)} partial views with PyBullet in {time.perf_counter() - t0:.1f} s "
        f"(P ~{np.mean([len(c.P) for c in cases]):.0f} points, Q {len(cases[0].Q)} points, 1 mm depth noise)"
    )
    print(f"  {'case':<10} {'ms':>7} {'ADD-S mm':>9} {'inliers':>8} {'rmse mm':>8} {'seed':>5}")
    errors, times = [], []
    for case in cases:
        t0 = time.perf_counter()
        result = match(case.P, case.Q, seeds=args.seeds, num_threads=args.threads)
        times.append(time.perf_counter() - t0)
        errors.append(add_s(result.T, case.T_true, case.model))
        print(
            f"  {case.name:<10} {times[-1] * 1e3:7.1f} {errors[-1] * 1e3:9.2f} {result.inlier_fraction:8.2f} "
            f"{result.rmse * 1e3:8.2f} {result.seed_index:5d}"
        )
    errors_mm = np.array(errors) * 1e3
    print(
        f"  match ({args.seeds}): {np.mean(times) * 1e3:.1f} ms per object, "
        f"ADD-S < 1 cm on {np.mean(errors_mm < 10) * 100:.0f} % ({np.sum(errors_mm < 10)}/{len(errors_mm)}), "
        f"median ADD-S {np.median(errors_mm):.2f} mm"
    )

    # 2. Back-projection of a 640x480 frame split into instances.
    depth = rng.uniform(0.4, 1.2, (480, 640)).astype(np.float32)
    labels = (np.arange(640)[None, :] // 80 + 8 * (np.arange(480)[:, None] // 120)).astype(np.int32)
    K = np.array([[415.69, 0.0, 319.5], [0.0, 415.69, 239.5], [0.0, 0.0, 1.0]])
    t0 = time.perf_counter()
    for _ in range(10):
        clouds = backproject(depth, K, labels=labels, erode_pixels=1)
    print(
        f"  backproject 640x480 into {len(clouds)} instances with erosion: "
        f"{(time.perf_counter() - t0) / 10 * 1e3:.2f} ms"
    )

    # 3. Occupancy of one goal cloud against the other objects, and a convex-hull collision check.
    others = [case.Q for case in cases[1:]]
    t0 = time.perf_counter()
    verdict = check_occupancy(cases[0].Q, others, sigma=0.01, max_distance=1.0)
    elapsed = time.perf_counter() - t0
    print(
        f"  occupancy vs {len(others)} objects (sigma 1 cm): {'free' if verdict.free else 'blocked'}, "
        f"nearest {np.min(verdict.distances) * 100:.1f} cm, {elapsed * 1e3:.2f} ms"
    )
    hull = ConvexHull(cases[0].Q)
    T = np.eye(4)
    T[0, 3] = 0.05
    print(
        f"  convex hull of {len(hull.vertices)} vertices ({hull.volume * 1e6:.0f} cm^3): "
        f"collides with itself shifted 5 cm: {hull.collide(np.eye(4), hull, T)}"
    )
    ok = np.mean(errors_mm < 10) >= args.min_success
    print("core demo: OK" if ok else f"core demo: success below {args.min_success:.0%}")
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sgbot", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"sgbot {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    demo = sub.add_parser("core-demo", help="exercise the native core on generated data and print a report")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--cases", type=int, default=2, help="cases per mesh (default 2)")
    demo.add_argument("--meshes", nargs="*", default=None, help="mesh names (default: all 8)")
    demo.add_argument("--seeds", default="euler125", help="seed preset for sgbot.match")
    demo.add_argument("--threads", type=int, default=1)
    demo.add_argument(
        "--min-success",
        type=float,
        default=0.5,
        help="exit non-zero when fewer cases than this share succeed",
    )
    demo.set_defaults(func=_core_demo)

    # Each area owns its sub-commands; importing them is cheap (heavy modules load inside the handlers).
    from sgbot.cli.baseline import register as register_baselines
    from sgbot.cli.dataset import register as register_dataset
    from sgbot.cli.demo import register as register_demo
    from sgbot.cli.evaluate import register as register_evaluation
    from sgbot.cli.graph import register as register_graph
    from sgbot.cli.imagine import register as register_imagine
    from sgbot.cli.rearrange import register as register_rearrange
    from sgbot.cli.train import register as register_train

    register_demo(sub)
    register_rearrange(sub)
    register_graph(sub)
    register_dataset(sub)
    register_train(sub)
    register_imagine(sub)
    register_evaluation(sub)
    register_baselines(sub)
    return parser


def _version() -> str:
    return __version__


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
