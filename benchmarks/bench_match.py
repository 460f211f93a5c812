"""Side-by-side matching benchmark: sgbot.match against small_gicp, Open3D and PCL on the same cases.

Cases are partial depth views (PyBullet, 1 mm depth noise) of real meshes against dense clouds of the
same mesh at a goal pose (sgbot.sim.synthetic.make_cases). Every reference tool runs the same multi-seed task
the paper describes -- the 125 Euler seeds, point-to-point ICP with a 2 cm correspondence bound and an
iteration cap, best seed by the truncated score -- with its target tree built once per case. Success is
ADD-S < 1 cm. Timings are single-threaded unless stated and measured in this run: the reference tools'
in one pass over the cases, sgbot's as the mean of ``--rounds`` passes (its 1- and 2-thread rows timed in
turn on each case, so that a slow spell of the machine hits both alike).

    python benchmarks/bench_match.py                        # 48 cases, all tools found
    python benchmarks/bench_match.py --open3d-python /path/to/venv/bin/python
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

import sgbot
from sgbot.sim.synthetic import add_s, make_cases

D_MAX = 0.02


def truncated_score(P, tree, T):
    d, _ = tree.query(P @ T[:3, :3].T + T[:3, 3], k=1)
    return float(np.minimum(d[:, 0] ** 2, D_MAX**2).mean())


def initial_guess(P, Q, R0):
    T = np.eye(4)
    T[:3, :3] = R0
    T[:3, 3] = Q.mean(axis=0) - R0 @ P.mean(axis=0)
    return T


def run_small_gicp(cases, seeds, max_iterations):
    import small_gicp

    out = []
    for case in cases:
        start = time.perf_counter()
        target = small_gicp.PointCloud(case.Q)
        source = small_gicp.PointCloud(case.P)
        tree = small_gicp.KdTree(target)
        sg_tree = sgbot.KDTree(case.Q)
        best, best_T = np.inf, np.eye(4)
        for R0 in seeds:
            result = small_gicp.align(
                target,
                source,
                tree,
                init_T_target_source=initial_guess(case.P, case.Q, R0),
                registration_type="ICP",
                max_correspondence_distance=D_MAX,
                num_threads=1,
                max_iterations=max_iterations,
            )
            score = truncated_score(case.P, sg_tree, result.T_target_source)
            if score < best:
                best, best_T = score, result.T_target_source
        out.append((time.perf_counter() - start, best_T))
    return out


def run_open3d(python, cases, seeds, max_iterations):
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "cases.npz")
        arrays = {"seeds": seeds, "count": np.array(len(cases))}
        for k, case in enumerate(cases):
            arrays[f"P{k}"], arrays[f"Q{k}"] = case.P, case.Q
        np.savez(path, **arrays)
        worker = os.path.join(os.path.dirname(os.path.abspath(__file__)), "open3d_worker.py")
        proc = subprocess.run(
            [python, worker, path, str(max_iterations), str(D_MAX)], capture_output=True, text=True
        )
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "worker failed")
    return [(s, np.array(T)) for s, T in json.loads(proc.stdout)]


def write_cases_file(path, cases, seeds):
    with open(path, "wb") as f:
        f.write(b"SGBC" + struct.pack("<ii", len(cases), len(seeds)))
        f.write(np.ascontiguousarray(seeds, dtype="<f8").tobytes())
        for case in cases:
            f.write(struct.pack("<ii", len(case.P), len(case.Q)))
            f.write(np.ascontiguousarray(case.P, dtype="<f8").tobytes())
            f.write(np.ascontiguousarray(case.Q, dtype="<f8").tobytes())


def run_native(binary, method, path, max_iterations):
    text = subprocess.run(
        [binary, path, method, str(max_iterations), str(D_MAX)], check=True, capture_output=True, text=True
    ).stdout
    out = []
    for line in text.splitlines():
        values = line.split()
        out.append((float(values[1]), np.array([float(v) for v in values[2:]]).reshape(4, 4)))
    return out


def run_sgbot(cases, preset, num_threads, rounds=1, **options):
    """[(seconds, T)] per case; with several ``num_threads`` (a tuple), a list per count, the counts
    timed in turn on each case and ``rounds`` times over, so a slow spell of the machine hits them alike.
    The seconds are the mean of the rounds."""
    counts = num_threads if isinstance(num_threads, tuple) else (num_threads,)
    seconds = np.zeros((len(counts), len(cases), rounds))
    transforms = [[None] * len(cases) for _ in counts]
    for r in range(rounds):
        for i, case in enumerate(cases):
            for k, threads in enumerate(counts):
                start = time.perf_counter()
                result = sgbot.match(case.P, case.Q, seeds=preset, num_threads=threads, **options)
                seconds[k, i, r] = time.perf_counter() - start
                transforms[k][i] = result.T
    out = [
        [(float(seconds[k, i].mean()), transforms[k][i]) for i in range(len(cases))]
        for k in range(len(counts))
    ]
    return out if isinstance(num_threads, tuple) else out[0]


def summarise(name, results, cases):
    seconds = np.array([r[0] for r in results])
    errors = np.array([add_s(T, c.T_true, c.model) for (_, T), c in zip(results, cases)])
    return {
        "method": name,
        "mean_s": float(seconds.mean()),
        "median_s": float(np.median(seconds)),
        "success": float((errors < 0.01).mean()),
        "median_add_s_mm": float(np.median(errors) * 1e3),
    }


def main() -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--cases-per-mesh", type=int, default=6, help="8 meshes x this many cases (default 6: 48)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-iterations", type=int, default=30, help="ICP cap of the reference tools")
    parser.add_argument(
        "--reference-cases",
        type=int,
        default=None,
        help="run the slow reference tools on only the first N cases (timings per match)",
    )
    parser.add_argument(
        "--native-binary",
        default="build/cpp-bench/benchmarks/sgbot_bench_cases",
        help="PCL runner (cmake -DSGBOT_BUILD_BENCHMARKS=ON)",
    )
    parser.add_argument(
        "--open3d-python", default=None, help="a Python that can import open3d (default: this one)"
    )
    parser.add_argument("--skip", nargs="*", default=[], help="tools to skip: small_gicp open3d pcl")
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="passes over the cases for sgbot's rows, 1 and 2 threads in turn (default 3); "
        "the reference tools run once (seconds per match)",
    )
    parser.add_argument("--json", default=None, help="write the summary here")
    parser.add_argument(
        "--busy", action="store_true", help="also time sgbot while a busy loop occupies one core"
    )
    args = parser.parse_args()

    seeds = sgbot.seed_rotations("euler125")  # the paper's 125 triples, duplicates included

    t0 = time.perf_counter()
    cases = make_cases(args.cases_per_mesh, seed=args.seed)
    print(
        f"{len(cases)} cases generated in {time.perf_counter() - t0:.1f} s "
        f"(P ~{np.mean([len(c.P) for c in cases]):.0f} pts, Q {len(cases[0].Q)} pts)",
        flush=True,
    )
    ref_cases = cases[: args.reference_cases]
    rows = []
    one, two = run_sgbot(cases, "euler125", (1, 2), args.rounds)
    rows.append(summarise("sgbot euler125, 1 thread", one, cases))
    rows.append(summarise("sgbot euler125, 2 threads", two, cases))
    rows.append(
        summarise("sgbot euler125_open, 1 thread", run_sgbot(cases, "euler125_open", 1, args.rounds), cases)
    )
    rows.append(
        summarise("sgbot yaw20_flip, 1 thread", run_sgbot(cases, "yaw20_flip", 1, args.rounds), cases)
    )
    if args.busy:
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            time.sleep(0.5)
            one, two = run_sgbot(cases, "euler125", (1, 2), args.rounds)
            rows.append(summarise("sgbot euler125, 1 thread, other core busy", one, cases))
            rows.append(summarise("sgbot euler125, 2 threads, other core busy", two, cases))
        finally:
            hog.kill()
    if args.reference_cases:
        rows.append(
            summarise(
                f"sgbot euler125, 1 thread, first {len(ref_cases)} cases",
                run_sgbot(ref_cases, "euler125", 1),
                ref_cases,
            )
        )
    for row in rows:
        print(json.dumps(row), flush=True)
    if "small_gicp" not in args.skip:
        try:
            rows.append(
                summarise(
                    "small_gicp ICP x125", run_small_gicp(ref_cases, seeds, args.max_iterations), ref_cases
                )
            )
            print(json.dumps(rows[-1]), flush=True)
        except ImportError:
            print("small_gicp not installed: skipped")
    if "pcl" not in args.skip:
        if os.path.exists(args.native_binary):
            with tempfile.TemporaryDirectory() as tmp:
                path = os.path.join(tmp, "cases.bin")
                write_cases_file(path, ref_cases, seeds)
                rows.append(
                    summarise(
                        "PCL IterativeClosestPoint x125",
                        run_native(args.native_binary, "pcl", path, args.max_iterations),
                        ref_cases,
                    )
                )
                print(json.dumps(rows[-1]), flush=True)
        else:
            print(f"{args.native_binary} not built: PCL skipped")
    if "open3d" not in args.skip:
        try:
            results = run_open3d(args.open3d_python or sys.executable, ref_cases, seeds, args.max_iterations)
            rows.append(summarise("Open3D registration_icp x125", results, ref_cases))
            print(json.dumps(rows[-1]), flush=True)
        except RuntimeError as exc:
            print(f"Open3D unavailable: skipped ({exc})")

    base = rows[0]["mean_s"]
    print(
        "\n| method | time per match | success (ADD-S < 1 cm) | median ADD-S | slower than sgbot (1 thread) |"
    )
    print("|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['method']} | {row['mean_s'] * 1e3:.1f} ms | {row['success'] * 100:.0f} % | "
            f"{row['median_add_s_mm']:.2f} mm | {row['mean_s'] / base:.1f}x |"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
