#!/usr/bin/env python3
# Usage: check_pose_params.py CLIP ANALYSIS_DIR (the analysis run with --from-truth on CLIP).
# Needs python3-numpy and python3-yaml.
# Independent check of pose_params.csv (eqs. 1-3) from truth/markers.csv with numpy's SVD (Kabsch).
# Exits 1 when a value differs by more than 1e-6 or there is none (ctest tools.check_pose_params).
import csv, sys, numpy as np, yaml
if len(sys.argv) != 3:
    sys.exit("usage: check_pose_params.py CLIP ANALYSIS_DIR")
clip, out = sys.argv[1], sys.argv[2]
hand = yaml.safe_load(open(f"{clip}/hand.yaml"))
segs = hand["segments"]; parent = {s["name"]: s.get("parent") for s in segs}
M = {}
for r in csv.DictReader(open(f"{clip}/truth/markers.csv")):
    M.setdefault((int(r["pose"]), r["segment"]), []).append([float(r["x"]), float(r["y"]), float(r["z"])])
def kabsch(src, dst):
    a, b = np.asarray(src), np.asarray(dst); ca, cb = a.mean(0), b.mean(0)
    U, S, Vt = np.linalg.svd((a - ca).T @ (b - cb)); d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1, 1, d]) @ U.T; return R, cb - R @ ca
def quat(R):
    w = np.sqrt(max(0, 1 + R[0,0] + R[1,1] + R[2,2])) / 2
    x = np.copysign(np.sqrt(max(0, 1 + R[0,0] - R[1,1] - R[2,2])) / 2, R[2,1] - R[1,2])
    y = np.copysign(np.sqrt(max(0, 1 - R[0,0] + R[1,1] - R[2,2])) / 2, R[0,2] - R[2,0])
    z = np.copysign(np.sqrt(max(0, 1 - R[0,0] - R[1,1] + R[2,2])) / 2, R[1,0] - R[0,1])
    q = np.array([w, x, y, z]); return q if q[0] >= 0 else -q
worst, n = 0.0, 0
for r in csv.DictReader(open(f"{out}/pose_params.csv")):
    k, c = int(r["pose"]), r["joint"]; p = parent[c]
    R1, t1 = kabsch(M[(k, p)], M[(0, p)])
    y = (R1 @ np.asarray(M[(k, c)]).T).T + t1
    R2, t2 = kabsch(y, M[(0, c)])
    want = np.concatenate([quat(R2), t2]); got = np.array([float(r[f]) for f in "qw qx qy qz tx ty tz".split()])
    worst = max(worst, np.abs(want - got).max()); n += 1
print(f"{n} joint values, largest difference from numpy's Kabsch: {worst:.2e}")
sys.exit(0 if n > 0 and worst <= 1e-6 else 1)
