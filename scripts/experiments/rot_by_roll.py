#!/usr/bin/env python3
"""Rotation error of the best estimate per image, binned by the object's roll about the viewing ray (issue 40).
   scripts/experiments/rot_by_roll.py RESULTS_CSV BOP_SPLIT_DIR
Roll as the generator's view_sphere draws it (generator/src/scene.cpp): the angle between the camera's x axis
and the level one (the camera's x in the model's x-z plane; the x-y plane when the camera looks along y), about
the ray. Prints the median per |roll| bin and the ratio issue 40 bounds: median(|roll| > 60) / median(|roll| < 30)
<= 1.5. For a flat object (its box's thinnest side under half the middle one) it also bins the error by tilt: the
angle between the ray through the object and its face's normal (0 face on, 90 edge on), from the split's
models/models_info.json. Last, the error's own distribution, and for errors over 150 deg the model axis they turn
about: a half turn about one axis (an ambiguity: a symmetry not declared, a front and back alike) clusters there;
a model that has not learnt the rotation yet spreads over every bin and axis. Errors are plain, not modulo the
object's declared symmetries. Standard library only."""
import json, math, os, sys

from bop_poses import best_estimates, matmul, rot_err_deg, transpose  # this folder

def cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]

def dot(a, b):
    return sum(x * y for x, y in zip(a, b))

def unit(a):
    n = math.sqrt(dot(a, a))
    return [x / n for x in a]

def roll_deg(R):
    x_row, z_cam = R[0], R[2]  # the camera's axes in the model frame (rows of R_m2c)
    up = [0.0, 0.0, 1.0] if abs(z_cam[1]) > 0.999 else [0.0, 1.0, 0.0]
    level_x = unit(cross(z_cam, up))
    level_y = cross(z_cam, level_x)
    return math.degrees(math.atan2(-dot(x_row, level_y), dot(x_row, level_x)))

def median(v):
    s = sorted(v)
    n = len(s)
    return float("nan") if n == 0 else (s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2]))

if len(sys.argv) != 3:
    sys.exit(__doc__)
res_csv, split = sys.argv[1], sys.argv[2]
best = best_estimates(res_csv)
bins = {"|roll| < 30": [], "30 <= |roll| <= 60": [], "|roll| > 60": []}
tilt_bins = {}  # 15-degree bins of tilt, flat objects only
errors = []      # (error deg, the axis it turns about in the model frame: 0, 1, 2), every image
info_path = os.path.join(os.path.dirname(os.path.normpath(split)), "models", "models_info.json")
info = json.load(open(info_path)) if os.path.isfile(info_path) else {}

def normal_axis(obj_id):
    """The thinnest axis of a flat object's box (0, 1, 2), or None."""
    m = info.get(str(obj_id))
    if not m:
        return None
    size = [m["size_x"], m["size_y"], m["size_z"]]
    order = sorted(range(3), key=lambda i: size[i])
    return order[0] if size[order[0]] < 0.5 * size[order[1]] else None
for scene in sorted(os.listdir(split)):
    gt_path = os.path.join(split, scene, "scene_gt.json")
    if not os.path.isfile(gt_path):
        continue
    for im, insts in json.load(open(gt_path)).items():
        for g in insts[:1]:
            key = (int(scene), int(im), g["obj_id"])
            v = g["cam_R_m2c"]
            R = [v[0:3], v[3:6], v[6:9]]
            err = rot_err_deg(best[key][1], R) if key in best else 180.0
            if key in best:
                D = matmul(transpose(R), best[key][1])  # model frame: truth -> estimate
                # Near a half turn the antisymmetric part vanishes: the axis is the largest column of (D + I) / 2.
                w = [D[i][i] + 1 for i in range(3)] if err > 150 else [abs(D[2][1] - D[1][2]), abs(D[0][2] - D[2][0]), abs(D[1][0] - D[0][1])]
                errors.append((err, max(range(3), key=lambda i: w[i])))
            r = abs(roll_deg(R))
            bins["|roll| < 30" if r < 30 else "|roll| > 60" if r > 60 else "30 <= |roll| <= 60"].append(err)
            axis = normal_axis(g["obj_id"])
            if axis is not None:
                n = [R[0][axis], R[1][axis], R[2][axis]]  # the face's normal in the camera frame
                ray = unit(g["cam_t_m2c"])
                tilt = math.degrees(math.acos(min(1.0, abs(dot(n, ray)))))
                E = best[key][1] if key in best else None  # the estimate's tilt: does it see the tilt at all?
                est_tilt = math.degrees(math.acos(min(1.0, abs(sum(E[i][axis] * ray[i] for i in range(3)))))) if E else float("nan")
                tilt_bins.setdefault(min(5, int(tilt // 15)), []).append((err, est_tilt))
for name, errs in bins.items():
    print(f"{name:20s} {len(errs):4d} images, rotation median {median(errs):6.1f} deg")
low, high = median(bins["|roll| < 30"]), median(bins["|roll| > 60"])
print(f"ratio median(|roll| > 60) / median(|roll| < 30): {high / low:.2f} (issue 40: <= 1.5)" if low > 0 and high == high
      else "ratio: n/a (a roll bin is empty)")
if tilt_bins:
    print("flat object, by tilt (0 = face on, 90 = edge on):")
    for b in sorted(tilt_bins):
        errs = [e for e, _ in tilt_bins[b]]
        est = [t for _, t in tilt_bins[b] if t == t]
        print(f"  tilt {15 * b:2d}-{15 * b + 15:2d} deg {len(errs):4d} images, rotation median {median(errs):6.1f} deg,"
              f" estimated tilt median {median(est):5.1f} deg")
edges = [0, 15, 30, 60, 90, 120, 150, 180.1]
print("rotation error, images per bin: " + ", ".join(
    f"{edges[i]:.0f}-{min(180, edges[i + 1]):.0f} {sum(edges[i] <= e < edges[i + 1] for e, _ in errors)}" for i in range(len(edges) - 1)))
flips = [a for e, a in errors if e > 150]
if flips:
    print("errors over 150 deg by the model axis they turn about: " + ", ".join(f"{'xyz'[i]} {flips.count(i)}" for i in range(3)))
