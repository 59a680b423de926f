# A flat object: per photo, the best-scoring estimate's rotation error, its planar twin's, the oracle's (the
# smaller), and whether the verified CSV's estimate is the nearer; medians by true tilt (ray against the face
# normal). Standard library only.
#   python3 scripts/experiments/twin_oracle.py SPLIT_DIR HEAD.csv VERIFIED.csv
import csv, json, math, os, sys

from bop_poses import planar_twin as twin, rot_err_deg


def rows(v):
    return [v[0:3], v[3:6], v[6:9]]


def best(path):
    """{(scene_id, im_id): (score, R, t)}: the highest-scoring estimate of each photo."""
    out = {}
    for row in csv.DictReader(open(path)):
        k, s = (int(row["scene_id"]), int(row["im_id"])), float(row["score"])
        if k not in out or s > out[k][0]:
            out[k] = (s, rows([float(x) for x in row["R"].split()]), [float(x) for x in row["t"].split()])
    return out


split, head_csv, ver_csv = sys.argv[1:4]
info = json.load(open(os.path.join(split, "..", "models", "models_info.json")))["1"]
sizes = [info["size_x"], info["size_y"], info["size_z"]]
axis = sizes.index(min(sizes))
head, verified = best(head_csv), best(ver_csv)
bins = {}
for scene in sorted(os.listdir(split)):
    for im, gts in json.load(open(os.path.join(split, scene, "scene_gt.json"))).items():
        k = (int(scene), int(im))
        if k not in head:
            continue
        Rg, tg = rows(gts[0]["cam_R_m2c"]), gts[0]["cam_t_m2c"]
        _, R, t = head[k]
        e_head, e_twin, e_ver = rot_err_deg(R, Rg), rot_err_deg(twin(R, t, axis), Rg), rot_err_deg(verified[k][1], Rg)
        cos_tilt = abs(sum(Rg[i][axis] * tg[i] for i in range(3))) / math.sqrt(sum(x * x for x in tg))
        b = min(int(math.degrees(math.acos(min(1.0, cos_tilt))) // 30), 2)
        for key in (b, "all"):
            bins.setdefault(key, []).append((e_head, min(e_head, e_twin), e_ver, e_ver <= min(e_head, e_twin) + 1e-6))
med = lambda xs: sorted(xs)[len(xs) // 2]
for key, name in ((0, "0-30"), (1, "30-60"), (2, "60-90"), ("all", "all")):
    xs = bins.get(key, [])
    if xs:
        print("tilt %-6s n=%3d head %.1f  oracle %.1f  verified %.1f  verify picks the nearer %d/%d"
              % (name, len(xs), med([x[0] for x in xs]), med([x[1] for x in xs]), med([x[2] for x in xs]), sum(x[3] for x in xs), len(xs)))
