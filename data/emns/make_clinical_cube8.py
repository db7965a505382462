"""Writes clinical_cube8.yaml: a clinical-scale eMNS of 8 coils, each a point dipole (order-one
exterior MPEM source) at a corner of a cube of half-side 0.35 m, pointing at the centre, with
B_1 = 1e-3 r^3 / 2 so that 1 A gives 1 mT at the centre along the coil's axis
(r = 0.35 sqrt(3) = 0.606 m). Workspace: +-150 mm. Run: python3 make_clinical_cube8.py
"""
import itertools
import math

HALF = 0.35
R = HALF * math.sqrt(3.0)
B1 = 1e-3 * R**3 / 2.0

lines = [
    "# A clinical-scale electromagnetic navigation system built for steer's tests and studies:",
    "# 8 coils at the corners of a cube of half-side 0.35 m, each one point dipole (an order-one",
    "# exterior MPEM source) pointing at the centre; 1 A gives 1 mT at the centre along each",
    "# coil's axis (B_1 = 1e-3 r^3 / 2, r = 0.606 m). Written by make_clinical_cube8.py.",
    "# Licence: the project's (MIT OR Apache-2.0).",
    "System_Name: Clinical_Cube8_Point_Dipoles",
    "Workspace_Dimensions: [[-0.15, 0.15], [-0.15, 0.15], [-0.15, 0.15]]",
]
corners = list(itertools.product([-HALF, HALF], repeat=3))
lines.append("Coil_List: [" + ", ".join(f"Coil_{k}" for k in range(8)) + "]")
for k, c in enumerate(corners):
    d = [-x / R for x in c]
    lines += [
        f"Coil_{k}:",
        "  Source_List: [Src_0]",
        "  Src_0:",
        "    A_Coeff: ~",
        f"    B_Coeff: [{B1!r}]",
        f"    Source_Position: [{c[0]!r}, {c[1]!r}, {c[2]!r}]",
        f"    Source_Direction: [{d[0]!r}, {d[1]!r}, {d[2]!r}]",
    ]
open("clinical_cube8.yaml", "w").write("\n".join(lines) + "\n")
