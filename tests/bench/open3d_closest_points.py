#!/usr/bin/python3
"""The deformation stage as a researcher would write it today with Open3D, timed per pose.

Reads the synthetic poses the C++ benchmark wrote (bench/deformation_scene.h:
DIR/pose_NNNN_{vertices,triangles,points}.npy) and, per pose, builds an
o3d.t.geometry.RaycastingScene over the observed mesh, asks compute_closest_points for every
shape point and applies the paper's 15 mm rule in numpy (NaN beyond the radius). File reading
is outside the timing, as it is for ours. Each pose runs --repeats times and keeps its best (the
machine may be shared), as the C++ side does.

Prints one JSON line: ms per pose (the mean over the poses of each one's best), the scene build
alone (add_triangles and the BVH's commit) and, when DIR/ours_distance_0000.npy exists, how
pose 0's distances compare with ours.

    /usr/bin/python3 tests/bench/open3d_closest_points.py --dir /tmp/handscan-deformation --poses 5
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import open3d as o3d
import open3d.core as o3c


def load(directory, pose, what):
    return np.load(os.path.join(directory, "pose_%04d_%s.npy" % (pose, what)))


def measure(vertices, triangles, points, radius):
    """One pose: the scene, the closest points, the distances with the radius rule."""
    t0 = time.perf_counter()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3c.Tensor(vertices), o3c.Tensor(triangles))
    # Open3D commits its Embree scene (builds the BVH) in the first query: one point's query
    # here separates the build from the queries, and changes nothing else.
    scene.compute_closest_points(o3c.Tensor(points[:1]))
    t1 = time.perf_counter()
    answer = scene.compute_closest_points(o3c.Tensor(points))
    closest = answer["points"].numpy()
    distance = np.linalg.norm(closest - points, axis=1)
    distance[distance > radius] = np.nan
    t2 = time.perf_counter()
    return distance, t1 - t0, t2 - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dir", required=True)
    parser.add_argument("--poses", type=int, default=5)
    parser.add_argument("--radius", type=float, default=15.0)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per pose (best kept)")
    args = parser.parse_args()

    best, best_build, every, values = [], [], [], []
    first = None
    for pose in range(args.poses):
        vertices = load(args.dir, pose, "vertices").astype(np.float32)
        triangles = load(args.dir, pose, "triangles").astype(np.uint32)
        points = load(args.dir, pose, "points").astype(np.float32)
        runs = [measure(vertices, triangles, points, args.radius) for _ in range(args.repeats)]
        distance = runs[0][0]
        best.append(min(r[2] for r in runs) * 1e3)
        best_build.append(min(r[1] for r in runs) * 1e3)
        every += [r[2] * 1e3 for r in runs]
        values.append(int(np.count_nonzero(~np.isnan(distance))))
        if pose == 0:
            first = distance

    out = {
        "open3d": o3d.__version__,
        "poses": args.poses,
        "threads": os.cpu_count(),
        "repeats": args.repeats,
        "ms_per_pose": statistics.mean(best),
        "ms_median_of_runs": statistics.median(every),
        "build_ms": statistics.mean(best_build),
        "values_per_pose": values,
    }
    ours_path = os.path.join(args.dir, "ours_distance_0000.npy")
    if first is not None and os.path.exists(ours_path):
        ours = np.load(ours_path).reshape(-1)
        if ours.shape == first.shape:
            both = ~np.isnan(ours) & ~np.isnan(first)
            out["value_mismatches"] = int(np.count_nonzero(np.isnan(ours) != np.isnan(first)))
            difference = np.abs(ours[both] - first[both])
            out["max_difference_mm"] = float(difference.max()) if both.any() else 0.0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
