"""Independent reference for the OctoMag calibration: the field and gradient per ampere of every
coil at a few workspace points, from the closed-form point-dipole field of each (order-one,
exterior) source and its closed-form gradient. Reads the YAML with PyYAML; plain Python floats
with math.fsum. Run: python3 octomag_reference.py ../../../data/emns/octomag.yaml > octomag_points.json
"""
import json
import math
import sys

import yaml


def vec(v):
    if isinstance(v[0], list):  # a column [[x], [y], [z]]
        v = [row[0] for row in v]
    return [float(x) for x in v]


def dipole(b1, s, d, p):
    """Field and gradient (rows i, columns j: dB_i/dp_j) of B1 (3 (d·r) r / r^5 - d / r^3)."""
    r = [p[i] - s[i] for i in range(3)]
    rn = math.sqrt(math.fsum(x * x for x in r))
    dr = math.fsum(d[i] * r[i] for i in range(3))
    field = [b1 * (3 * dr * r[i] / rn**5 - d[i] / rn**3) for i in range(3)]
    grad = [[b1 * (3 * d[j] * r[i] / rn**5 + 3 * dr * (1.0 if i == j else 0.0) / rn**5
                   - 15 * dr * r[i] * r[j] / rn**7 + 3 * d[i] * r[j] / rn**5)
             for j in range(3)] for i in range(3)]
    return field, grad


def main(path):
    cal = yaml.safe_load(open(path))
    points = [[0.0, 0.0, 0.0], [0.005, -0.003, 0.002], [-0.009, 0.009, -0.009], [0.01, 0.0, -0.004]]
    out = {"points_m": points, "coils": []}
    for coil in cal["Coil_List"]:
        per_point = []
        for p in points:
            fields, grads = [], []
            for name in cal[coil]["Source_List"]:
                src = cal[coil][name]
                assert src["A_Coeff"] is None and len(src["B_Coeff"]) == 1
                d = vec(src["Source_Direction"])
                dn = math.sqrt(math.fsum(x * x for x in d))
                d = [x / dn for x in d]
                f, g = dipole(float(src["B_Coeff"][0]), vec(src["Source_Position"]), d, p)
                fields.append(f)
                grads.append(g)
            field = [math.fsum(f[i] for f in fields) for i in range(3)]
            grad = [[math.fsum(g[i][j] for g in grads) for j in range(3)] for i in range(3)]
            per_point.append({"field_t_per_a": field, "gradient_t_per_m_a": grad})
        out["coils"].append({"name": coil, "at_points": per_point})
    json.dump(out, sys.stdout, indent=1)


main(sys.argv[1])
