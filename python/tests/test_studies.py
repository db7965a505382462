"""The studies from Python: the CLI's JSON keys, and numbers checked against closed forms or
the thesis's figures (each test says which)."""

import math

import numpy as np
import pytest

import steer
from steer import catheter, needle

# `catheter shape --json`'s keys (the report is built by steer-apps for both)
SHAPE_KEYS = {
    "base_force_n", "base_moment_nm", "conjugate_point_mm", "iterations", "jacobian_tip_m_per_t",
    "jacobian_tip_per_length", "residual", "shape_mm", "stable", "status", "tip_heading",
    "tip_position_mm", "wall_seconds",
}


def test_catheter_shape_straight_and_under_a_pure_tip_moment():
    # no field, no gravity: the rod stays straight along its base direction, tip at L
    s = catheter.shape(length_mm=40.0, field_mt=(0, 0, 0), gravity=False)
    assert set(s) == SHAPE_KEYS and s["status"] == "converged"
    np.testing.assert_allclose(s["tip_position_mm"], [40.0, 0.0, 0.0], atol=1e-9)
    # a pure tip moment M bends an inextensible Kirchhoff rod into an arc of curvature M / EI:
    # the chord from base to tip is 2 R sin(θ / 2) with θ = L M / EI (closed form)
    ei, length, moment = 2.8033e-6, 0.04, 2.8033e-6 * 20.0  # 20 1/m: θ = 0.8 rad
    s = catheter.shape(length_mm=length * 1e3, field_mt=(0, 0, 0), gravity=False,
                       tip_moment_nm=(0.0, moment, 0.0), ei=ei)
    theta, radius = length * moment / ei, ei / moment
    chord = np.linalg.norm(s["tip_position_mm"]) * 1e-3
    assert abs(chord - 2 * radius * math.sin(theta / 2)) < 1e-9
    # the tip heading turns by θ
    assert abs(math.acos(np.clip(s["tip_heading"][0], -1, 1)) - theta) < 1e-8


def test_catheter_shape_refuses_bad_input_with_the_reason():
    with pytest.raises(steer.SteerError, match="free length"):
        catheter.shape(length_mm=-60)
    with pytest.raises(steer.SteerError, match="kirchhoff or cosserat"):
        catheter.shape(model="euler")
    with pytest.raises(steer.SteerError, match="base direction must be nonzero"):
        catheter.shape(base_dir=(0, 0, 0))


def test_needle_identify_reproduces_table_2_1():
    # the thesis's Table 2.1 study at N = 100 (seed 1): κ within 0.62 % of the truth (thesis)
    r = needle.identify()
    assert abs(r["parameter"] - 10.0) / 10.0 < 0.0062
    assert {"wall_seconds", "rms_position_error_mm", "status", "iterations", "q", "r"} <= set(r)
    with pytest.raises(steer.SteerError, match="option of the simulation"):
        needle.identify(data="x.csv", n=10)
    with pytest.raises(steer.SteerError, match="one of mnm, binm"):
        needle.identify(model="quadratic")


def test_needle_track_straight_offset_converges():
    # the straight line with a 4 mm offset: the law converges (final error well below the
    # offset; the thesis's noise-free runs end within 1 mm)
    r = needle.track("straight-offset")
    assert r["final_error_mm"] < 1.0
    assert {"avg_error_mm", "case_counts", "control_steps", "feasibility"} <= set(r)
    with pytest.raises(steer.SteerError, match="one of cube"):
        needle.track("zigzag")


def test_catheter_track_closed_loop_meets_the_thesis():
    # a 3 mm cube (shorter than the CLI's 10 mm): closed-loop mean error below the thesis's
    # 0.33 mm for the 10 mm cube
    r = catheter.track(cube_side_mm=3.0)
    assert r["trajectory"] == "cube" and r["closed_loop"] is True
    assert r["mean_error_mm"] < 0.33
    assert r["frames"] == len(r["samples"])
