"""The magnetic catheter from Python, returning dicts with the keys of the CLI's JSON.

Example::

    from steer import catheter
    s = catheter.shape(length_mm=50, field_mt=(0, 10, 10))
    print(s["tip_position_mm"], s["stable"])
"""

from __future__ import annotations

from . import _native


def shape(length_mm=50.0, field_mt=(0.0, 10.0, 10.0), **options):
    """The quasi-static equilibrium of the clinical catheter (``catheter shape``): free length in
    mm, uniform field in mT. Options: ``tip_force_n``, ``tip_moment_nm`` (3-tuples), ``ei``
    (N·m²), ``dipole`` (A·m²), ``magnet_length_mm``, ``gravity`` (bool), ``model``
    ("kirchhoff" or "cosserat"), ``base_dir`` (3-tuple). Returns the ``--json`` dict: tip pose,
    base wrench, centreline ``shape_mm``, tip Jacobians, stability."""
    return _native.catheter_shape(float(length_mm), tuple(float(v) for v in field_mt), **options)


def track(**options):
    """Observed control of the catheter on the cube (``catheter track``): ``open_loop`` (no
    disturbance observer), ``seed``, ``disturbance`` ("offset" or "force"), ``cube_side_mm``
    (10 by default). Returns the ``--json`` dict (errors in mm, per-frame samples in m)."""
    return _native.catheter_track(**options)
