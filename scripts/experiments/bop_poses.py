"""What rot_by_view.py and rot_by_roll.py share: 3x3 rotation helpers (lists of rows) and the best-scoring
estimate per (scene, image, object) of a BOP results CSV. Standard library only."""
import csv, math

def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]

def rot_err_deg(Ra, Rb):
    Rr = matmul(transpose(Ra), Rb)
    c = max(-1.0, min(1.0, (Rr[0][0] + Rr[1][1] + Rr[2][2] - 1) / 2))
    return math.degrees(math.acos(c))

def planar_twin(R, t, axis):
    """geometry::planarTwin: (I - 2 r r^T) R with its column `axis` (the thin one) negated; r the unit ray through t."""
    n = math.sqrt(sum(x * x for x in t))
    r = [x / n for x in t]
    X = matmul([[(1 if i == j else 0) - 2 * r[i] * r[j] for j in range(3)] for i in range(3)], R)
    for i in range(3):
        X[i][axis] = -X[i][axis]
    return X


def best_estimates(res_csv):
    """{(scene_id, im_id, obj_id): (score, R as rows)}, the highest score of each."""
    best = {}
    for row in csv.DictReader(open(res_csv)):
        key = (int(row["scene_id"]), int(row["im_id"]), int(row["obj_id"]))
        if key not in best or float(row["score"]) > best[key][0]:
            v = [float(x) for x in row["R"].split()]
            best[key] = (float(row["score"]), [v[0:3], v[3:6], v[6:9]])
    return best
