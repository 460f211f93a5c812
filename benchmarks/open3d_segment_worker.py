"""Runs Open3D's table-top segmentation (segment_plane + cluster_dbscan) on frames in an .npz written by
bench_segment.py, and writes per-frame times and label images to another .npz.

Kept apart so it can run in another interpreter (Open3D is a 1.2 GB install we do not make a
dependency): python open3d_segment_worker.py FRAMES.npz OUT.npz

The pipeline is what a user of Open3D writes, timed from the depth image to the clusters: back-projection
(``PointCloud.create_from_depth_image``), the depth range, ``segment_plane`` (RANSAC), the points above
the plane that are not its inliers, ``cluster_dbscan``, clusters below ``min_pixels`` dropped. Labels
are mapped back to pixels (-1 elsewhere, clusters by size, largest first) for the quality measures.
"""

import json
import sys
import time

import numpy as np
import open3d as o3d


def segment(depth, K, p):
    H, W = depth.shape
    intrinsic = o3d.camera.PinholeCameraIntrinsic(W, H, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    cloud = o3d.geometry.PointCloud.create_from_depth_image(
        o3d.geometry.Image(depth),
        intrinsic,
        depth_scale=1.0,
        depth_trunc=p["depth_max"],
        project_valid_depth_only=False,  # one point per pixel (NaN without depth): labels map back
    )
    points = np.asarray(cloud.points)
    with np.errstate(invalid="ignore"):
        valid = np.flatnonzero((points[:, 2] >= p["depth_min"]) & (points[:, 2] <= p["depth_max"]))
    cloud = cloud.select_by_index(valid)
    plane, inliers = cloud.segment_plane(
        distance_threshold=p["plane_distance"], ransac_n=3, num_iterations=p["plane_iterations"]
    )
    normal, offset = np.asarray(plane[:3]), float(plane[3])
    scale = np.linalg.norm(normal)
    if offset < 0:  # the camera (the origin) on the positive side: heights up
        normal, offset = -normal, -offset
    heights = (points[valid] @ normal + offset) / scale
    above = (heights > p["plane_distance"]) & (heights < p["max_height"])
    above[np.asarray(inliers, dtype=np.int64)] = False
    chosen = np.flatnonzero(above)
    labels = np.asarray(
        cloud.select_by_index(chosen).cluster_dbscan(eps=p["eps"], min_points=p["dbscan_min_points"])
    )
    image = np.full(H * W, -1, dtype=np.int32)
    if len(labels) and labels.max() >= 0:
        sizes = np.bincount(labels[labels >= 0])
        order = np.argsort(-sizes, kind="stable")
        rank = np.full(len(sizes), -1, dtype=np.int32)
        kept = order[sizes[order] >= p["min_pixels"]]
        rank[kept] = np.arange(len(kept), dtype=np.int32)
        has = labels >= 0
        image[valid[chosen[has]]] = rank[labels[has]]
    return image.reshape(H, W)


def main() -> int:
    data = np.load(sys.argv[1])
    params = json.loads(str(data["params"]))
    o3d.utility.random.seed(0)
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    seconds, labels = [], []
    for k in range(int(data["count"])):
        depth = np.ascontiguousarray(data[f"depth{k}"], dtype=np.float32)
        start = time.perf_counter()
        image = segment(depth, data[f"K{k}"], params)
        seconds.append(time.perf_counter() - start)
        labels.append(image)
    np.savez(
        sys.argv[2],
        seconds=np.array(seconds),
        version=o3d.__version__,
        **{f"labels{k}": l for k, l in enumerate(labels)},
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
