#!/usr/bin/env python3
"""Regenerates the table of docs/performance.md: runs the criterion benches behind each target,
the Python peer benchmark (pykalman, filterpy), EM over 10^6 samples with its peak memory and,
with --montecarlo, the 2 x 10^5 Monte Carlo, then prints the table as Markdown with the machine
and its load.

    python3 benches/performance.py --python target/python-ci/venv/bin/python [--montecarlo]

The Python must have steer, pykalman and filterpy installed (`pip install ./python[test]`).
Criterion's medians are read from target/criterion/<group>/<bench>/new/estimates.json.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]

# (label, cargo arguments, criterion path, target in seconds, how the target reads)
BENCHES = [
    ("EKF predict + correct, 4-state CV, position sensor",
     ["-p", "steer-observers", "--bench", "filters"], "cv4_predict_correct/ekf", 150e-9, "≤ 150 ns"),
    ("UKF, same", ["-p", "steer-observers", "--bench", "filters"],
     "cv4_predict_correct/ukf", 400e-9, "≤ 400 ns"),
    ("square-root EKF, same", ["-p", "steer-observers", "--bench", "filters"],
     "cv4_predict_correct/square_root_ekf", 200e-9, "≤ 200 ns"),
    ("EM, 2-state CV, Q and R, 10 iterations, T = 10⁴", ["-p", "steer-observers", "--bench", "filters"],
     "em_cv2/q_r_10_iterations_t10000", None, "(pykalman below)"),
    ("Table 2.1 EM (data included)", ["--bench", "identification"],
     "table21/simulate_and_em_mnm_n100", 20e-3, "≤ 20 ms"),
    ("observed control, cart-pole, Algorithm 3, EKF, N = 100", ["--bench", "observed"],
     "cartpole_update/efficient/100", 150e-6, "≤ 150 µs"),
]


def seconds(path: str) -> float:
    estimates = ROOT / "target" / "criterion" / path / "new" / "estimates.json"
    return json.loads(estimates.read_text())["median"]["point_estimate"] * 1e-9


def human(s: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)):
        if s >= scale:
            return f"{s / scale:.3g} {unit}"
    return f"{s:.3g} s"


def run_benches() -> dict[str, float]:
    done = set()
    for _, args, path, _, _ in BENCHES:
        key = tuple(args)
        if key not in done:
            subprocess.run(["cargo", "bench", *args, "--", "--warm-up-time", "2",
                            "--measurement-time", "6"], cwd=ROOT, check=True,
                           stdout=subprocess.DEVNULL)
            done.add(key)
    return {path: seconds(path) for _, _, path, _, _ in BENCHES}


def run_peers(python: str) -> dict:
    out = subprocess.run([python, str(ROOT / "python" / "bench" / "bench_peers.py")], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def run_montecarlo() -> float:
    subprocess.run(["cargo", "build", "--release", "--bin", "needle"], cwd=ROOT, check=True)
    started = time.perf_counter()
    subprocess.run([str(ROOT / "target" / "release" / "needle"), "montecarlo", "--trajectories",
                    "200000", "--json", os.devnull], cwd=ROOT, check=True)
    return time.perf_counter() - started


def run_em_long_series(samples: int = 1_000_000) -> dict:
    """EM of the 2-state model over `samples` samples: its time and the peak resident memory."""
    subprocess.run(["cargo", "build", "--profile", "bench", "-p", "steer-observers", "--example",
                    "em_long_series"], cwd=ROOT, check=True)
    out = subprocess.run([str(ROOT / "target" / "release" / "examples" / "em_long_series"),
                          str(samples)], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--python", default=sys.executable,
                        help="a Python with steer, pykalman and filterpy")
    parser.add_argument("--montecarlo", action="store_true",
                        help="also time the 2 x 10^5 Monte Carlo (about 2 minutes)")
    options = parser.parse_args()
    load_before = os.getloadavg()[0]
    medians = run_benches()
    peers = run_peers(options.python)
    rows = []
    for label, _, path, target, reads in BENCHES:
        value = medians[path]
        verdict = "" if target is None else ("met" if value <= target else "not met")
        rows.append((label, human(value), reads, verdict))
    em = peers["em_q_r_10_iterations"]
    rows.append((f"EM from Python, Q and R, 10 iterations, T = {em['T']}",
                 f"{human(em['steer_s'])} (pykalman {human(em['pykalman_s'])}, {em['ratio']:.0f}×)",
                 f"≥ {em['target_ratio']}× pykalman",
                 "met" if em["ratio"] >= em["target_ratio"] else "not met"))
    ukf = peers["ukf_predict_update_4_states_2_outputs"]
    for key, what in (("ratio_callables", "callables"), ("ratio_traced", "traced, step by step"),
                      ("ratio_traced_batch_filter", "traced, batch_filter")):
        seconds_key = {"ratio_callables": "steer_callables_s", "ratio_traced": "steer_traced_s",
                       "ratio_traced_batch_filter": "steer_traced_batch_filter_s"}[key]
        rows.append((f"UKF from Python with fx/hx ({what}), per step",
                     f"{human(ukf[seconds_key])} (filterpy {human(ukf['filterpy_s'])}, "
                     f"{ukf[key]:.0f}×)", f"≥ {ukf['target_ratio']}× filterpy",
                     "met" if ukf[key] >= ukf["target_ratio"] else "not met"))
    long = run_em_long_series()
    peak_mb = long["peak_resident_kib"] * 1024 / 1e6
    rows.append((f"EM, 2-state CV, Q and R, 10 iterations, T = {long['samples']:.0e} (Rust)",
                 f"{human(long['em_seconds'])}, {peak_mb:.0f} MB peak", "≤ 3 s, ≤ 200 MB",
                 "met" if long["em_seconds"] <= 3 and peak_mb <= 200 else
                 ("memory met, time not met" if peak_mb <= 200 else "not met")))
    if options.montecarlo:
        wall = run_montecarlo()
        rows.append(("Monte Carlo, 2 × 10⁵ closed-loop insertions", human(wall), "≤ 60 s",
                     "met" if wall <= 60 else "not met"))
    print(f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
          f"load average {load_before:.2f} before, {os.getloadavg()[0]:.2f} after.\n")
    print("| work | steer (median) | target | |")
    print("| --- | --- | --- | --- |")
    for row in rows:
        print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
