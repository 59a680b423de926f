#!/usr/bin/env python3
"""Translation error of the best estimate per image, split into depth (t_z) and image-plane (t_x, t_y) parts,
and the signed relative depth error by GT depth bin (a depth head that shrinks towards the middle of the range
overestimates near objects and underestimates far ones).
   scripts/experiments/depth_by_range.py RESULTS_CSV BOP_SPLIT_DIR [BIN_MM]
Standard library only; millimetres as in the BOP files."""
import csv, glob, json, math, os, sys

res_csv, split = sys.argv[1], sys.argv[2]
bin_mm = float(sys.argv[3]) if len(sys.argv) > 3 else 60.0
gt = {}
for scene in sorted(glob.glob(os.path.join(split, "*", ""))):
    sid = int(os.path.basename(scene.rstrip("/")))
    for im, lst in json.load(open(os.path.join(scene, "scene_gt.json"))).items():
        gt[(sid, int(im))] = lst[0]["cam_t_m2c"]
best = {}
for r in csv.DictReader(open(res_csv)):
    k = (int(r["scene_id"]), int(r["im_id"]))
    s = float(r["score"])
    if k not in best or s > best[k][0]:
        best[k] = (s, [float(x) for x in r["t"].split()])

def median(a):
    a = sorted(a)
    return a[len(a) // 2] if a else float("nan")

ez, exy, rel, bins = [], [], [], {}
lo = min(t[2] for t in gt.values())
for k, tg in gt.items():
    if k not in best:
        continue
    t = best[k][1]
    ez.append(abs(t[2] - tg[2]))
    exy.append(math.hypot(t[0] - tg[0], t[1] - tg[1]))
    r = (t[2] - tg[2]) / tg[2]
    rel.append(r)
    bins.setdefault(int((tg[2] - lo) // bin_mm), []).append(r)
print(f"images {len(ez)} of {len(gt)}: |dz| median {median(ez):.2f} mm, |dxy| median {median(exy):.2f} mm, "
      f"|dz|/z median {100 * median([abs(x) for x in rel]):.2f}%, mean dz/z {100 * sum(rel) / max(1, len(rel)):+.2f}%")
for b in sorted(bins):
    v = bins[b]
    print(f"  t_z {lo + b * bin_mm:5.0f}-{lo + (b + 1) * bin_mm:5.0f} mm: {len(v):3d} images, dz/z mean {100 * sum(v) / len(v):+.2f}%, "
          f"median {100 * median(v):+.2f}%")
