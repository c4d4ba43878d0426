#!/usr/bin/python3
"""The deformation stage as a researcher would write it today with Open3D, timed per pose.

Reads the synthetic poses the C++ benchmark wrote (drivers/sim/deformation_scene.h:
DIR/pose_NNNN_{vertices,triangles,points}.npy) and, per pose, builds an
o3d.t.geometry.RaycastingScene over the observed mesh, asks compute_closest_points for every
shape point and applies the paper's 15 mm rule in numpy (NaN beyond the radius). File reading
is outside the timing, as it is for ours. Prints one JSON line: ms per pose (median), the scene
build alone, and, when DIR/ours_distance_0000.npy exists, how pose 0's distances compare with
ours.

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
    parser.add_argument("--repeats", type=int, default=1, help="timed runs per pose")
    args = parser.parse_args()

    totals, builds, values = [], [], []
    first = None
    for pose in range(args.poses):
        vertices = load(args.dir, pose, "vertices").astype(np.float32)
        triangles = load(args.dir, pose, "triangles").astype(np.uint32)
        points = load(args.dir, pose, "points").astype(np.float32)
        for _ in range(args.repeats):
            distance, build_s, total_s = measure(vertices, triangles, points, args.radius)
            totals.append(total_s * 1e3)
            builds.append(build_s * 1e3)
        values.append(int(np.count_nonzero(~np.isnan(distance))))
        if pose == 0:
            first = distance

    out = {
        "open3d": o3d.__version__,
        "poses": args.poses,
        "threads": os.cpu_count(),
        "ms_per_pose": statistics.median(totals),
        "ms_min": min(totals),
        "build_ms": statistics.median(builds),
        "values_per_pose": values,
    }
    ours_path = os.path.join(args.dir, "ours_distance_0000.npy")
    if first is not None and os.path.exists(ours_path):
        ours = np.load(ours_path).reshape(-1)
        if ours.shape == first.shape:
            both = ~np.isnan(ours) & ~np.isnan(first)
            out["value_mismatches"] = int(np.count_nonzero(np.isnan(ours) != np.isnan(first)))
            out["max_difference_mm"] = float(np.max(np.abs(ours[both] - first[both]))) if both.any() else 0.0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
