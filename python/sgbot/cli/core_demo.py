"""``sgbot core-demo``: exercise the native core on generated data and print a short report.

Registration of partial PyBullet depth views of real meshes against dense goal clouds
(``sgbot.match``, ADD-S per case), back-projection of a 640x480 frame into instances, an occupancy
check and a convex-hull collision.  Exit code 1 when fewer cases than ``--min-success`` succeed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sgbot.base.checks import as_int
from sgbot.base.version import __version__
from sgbot.cli.common import add_seed, add_threads, default_of
from sgbot.native.collision import ConvexHull
from sgbot.native.geometry import backproject
from sgbot.native.match import match
from sgbot.native.occupancy import check_occupancy
from sgbot.sim.synthetic import add_s, make_cases

__all__ = ["register"]


def register(p: argparse.ArgumentParser) -> None:
    """Add the arguments of ``core-demo``."""
    add_seed(p, 0, "seed of the cases")
    p.add_argument("--cases", type=int, default=2, help="cases per mesh (default 2)")
    p.add_argument("--meshes", nargs="+", default=None, help="mesh names (default: all 8)")
    seeds = default_of(match, "seeds")
    p.add_argument("--seeds", default=seeds, help=f"seed preset for sgbot.match (default {seeds})")
    add_threads(p, default_of(match, "num_threads"), "threads of sgbot.match")
    p.add_argument(
        "--min-success",
        type=float,
        default=0.5,
        help="exit non-zero when fewer cases than this share succeed (default 0.5)",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    as_int(args.cases, "--cases", minimum=1)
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
