"""Runs Open3D's registration_icp over every seed of every case in an .npz written by bench_match.py.

Kept apart so it can run in another interpreter (Open3D is a 1.2 GB install we do not make a
dependency): python open3d_worker.py CASES.npz MAX_ITERATIONS MAX_CORRESPONDENCE > results.json
"""

import json
import sys
import time

import numpy as np
import open3d as o3d


def main() -> int:
    data = np.load(sys.argv[1])
    max_iterations, d_max = int(sys.argv[2]), float(sys.argv[3])
    seeds = data["seeds"]
    reg = o3d.pipelines.registration
    criteria = reg.ICPConvergenceCriteria(max_iteration=max_iterations)
    out = []
    for k in range(int(data["count"])):
        P, Q = data[f"P{k}"], data[f"Q{k}"]
        start = time.perf_counter()
        source = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(P))
        target = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(Q))
        cP, cQ = P.mean(axis=0), Q.mean(axis=0)
        best, best_T = np.inf, np.eye(4)
        for R0 in seeds:
            init = np.eye(4)
            init[:3, :3], init[:3, 3] = R0, cQ - R0 @ cP
            result = reg.registration_icp(
                source, target, d_max, init, reg.TransformationEstimationPointToPoint(), criteria
            )
            # The truncated score every tool is judged by, from Open3D's own fitness and inlier RMSE.
            score = result.fitness * result.inlier_rmse**2 + (1.0 - result.fitness) * d_max**2
            if score < best:
                best, best_T = score, np.asarray(result.transformation)
        out.append([time.perf_counter() - start, best_T.tolist()])
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
