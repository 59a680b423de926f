#!/usr/bin/env python3
"""Depth error of the best estimate per instance, signed, binned by the true depth (issue 40).
   scripts/experiments/depth_bias.py RESULTS_CSV BOP_SPLIT_DIR
Prints the median of |dz| / z and of dz / z (dz = estimated - true t_z; > 0: estimated farther), over all
instances and per quarter of the true depth. A network unsure of the apparent size answers near the middle of
its range: farther than the truth near d_min, nearer near d_max. Also the lateral error (the estimate's offset
from the true centre, scaled to the true depth): small where only the depth is off. Standard library only."""
import csv, json, math, os, sys

def median(v):
    s = sorted(v)
    return float("nan") if not s else s[len(s) // 2] if len(s) % 2 else 0.5 * (s[len(s) // 2 - 1] + s[len(s) // 2])

if len(sys.argv) != 3:
    sys.exit(__doc__)
res_csv, split = sys.argv[1], sys.argv[2]
best = {}  # (scene, image, object) -> (score, t in mm)
for row in csv.DictReader(open(res_csv)):
    key = (int(row["scene_id"]), int(row["im_id"]), int(row["obj_id"]))
    if key not in best or float(row["score"]) > best[key][0]:
        best[key] = (float(row["score"]), [float(x) for x in row["t"].split()])
rows = []  # (true z, dz / z, lateral mm)
for scene in sorted(os.listdir(split)):
    gt_path = os.path.join(split, scene, "scene_gt.json")
    if not os.path.isfile(gt_path):
        continue
    for im, insts in json.load(open(gt_path)).items():
        for g in insts:
            key = (int(scene), int(im), g["obj_id"])
            if key not in best:
                continue
            t, tg = best[key][1], g["cam_t_m2c"]
            s = tg[2] / t[2]
            rows.append((tg[2], (t[2] - tg[2]) / tg[2], math.hypot(t[0] * s - tg[0], t[1] * s - tg[1])))
if not rows:
    sys.exit(f"depth_bias.py: {res_csv}: no estimate matches an instance of {split}")
print(f"{len(rows)} instances: |dz|/z median {median([abs(r[1]) for r in rows]):.3f}, dz/z median {median([r[1] for r in rows]):+.3f}, "
      f"lateral median {median([r[2] for r in rows]):.1f} mm")
z = sorted(r[0] for r in rows)
edges = [z[len(z) * i // 4] for i in range(4)] + [z[-1] + 1]
for i in range(4):
    part = [r[1] for r in rows if edges[i] <= r[0] < edges[i + 1]]
    print(f"  true depth {edges[i]:6.0f}-{min(edges[i + 1], z[-1]):6.0f} mm: {len(part):4d} instances, dz/z median {median(part):+.3f}")
