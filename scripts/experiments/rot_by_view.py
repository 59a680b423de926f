#!/usr/bin/env python3
"""Rotation error of the best estimate per image, binned by where the camera sits on the object's view sphere.
   scripts/experiments/rot_by_view.py RESULTS_CSV BOP_SPLIT_DIR
Elevation: angle of the camera above the model's x-z plane (model +y up as the generator's view_sphere);
azimuth: about the model's y axis, 0 on its +z side. Standard library only."""
import json, math, os, sys

from bop_poses import best_estimates, rot_err_deg  # this folder

res_csv, split = sys.argv[1], sys.argv[2]
best = best_estimates(res_csv)
bins = {}
for scene in sorted(os.listdir(split)):
    gt = json.load(open(os.path.join(split, scene, "scene_gt.json")))
    for im, insts in gt.items():
        for g in insts[:1]:
            key = (int(scene), int(im), g["obj_id"])
            v = g["cam_R_m2c"]
            R = [v[0:3], v[3:6], v[6:9]]
            t = [x / 1000 for x in g["cam_t_m2c"]]
            c = [-sum(R[k][i] * t[k] for k in range(3)) for i in range(3)]  # camera centre, model frame
            n = math.sqrt(sum(x * x for x in c))
            elev = math.degrees(math.asin(max(-1, min(1, c[1] / n))))
            azim = math.degrees(math.atan2(c[0], c[2]))
            err = rot_err_deg(best[key][1], R) if key in best else 180.0
            b = (int(elev // 20) * 20, int(azim // 45) * 45)
            bins.setdefault(b, []).append(err)
print("elevation  azimuth   count  rot median (deg)  share < 15 deg")
for (e, a), errs in sorted(bins.items()):
    errs.sort()
    med = errs[len(errs) // 2]
    print(f"{e:4d}..{e+20:<4d} {a:4d}..{a+45:<4d} {len(errs):6d}  {med:15.1f}  {sum(x < 15 for x in errs) / len(errs):14.2f}")
