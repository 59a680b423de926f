# GT poses of a BOP split as a BOP results CSV (t in mm); with a third argument, each replaced by its planar twin
# (geometry::planarTwin about the thin axis of models_info.json). Checks eval --verify on exact poses.
#   python3 scripts/experiments/gt_results_csv.py SPLIT_DIR OUT.csv [twin]
import json, os, sys

from bop_poses import planar_twin

split, out, twin = sys.argv[1], sys.argv[2], len(sys.argv) > 3
info = json.load(open(os.path.join(split, "..", "models", "models_info.json")))
lines = ["scene_id,im_id,obj_id,score,R,t,time"]
for scene in sorted(os.listdir(split)):
    for im, gts in json.load(open(os.path.join(split, scene, "scene_gt.json"))).items():
        for g in gts:
            R, t = g["cam_R_m2c"], g["cam_t_m2c"]
            if twin:
                m = info[str(g["obj_id"])]
                sizes = [m["size_x"], m["size_y"], m["size_z"]]
                X = planar_twin([R[0:3], R[3:6], R[6:9]], t, sizes.index(min(sizes)))
                R = [X[i][j] for i in range(3) for j in range(3)]
            lines.append("%d,%d,%d,1.0,%s,%s,0.01" % (int(scene), int(im), g["obj_id"], " ".join("%.9f" % x for x in R), " ".join("%.6f" % x for x in t)))
open(out, "w").write("\n".join(lines) + "\n")
print(len(lines) - 1, "rows")
