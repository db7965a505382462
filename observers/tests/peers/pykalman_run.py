"""Runs pykalman on a linear-Gaussian problem given as JSON and writes its results as JSON.

Used by observers/tests/pykalman.rs: the independent implementation steer's linear-Gaussian
front end is compared against (filter, smoother, log-likelihood, EM).
Usage: python pykalman_run.py IN.json OUT.json
"""
import json
import sys

import numpy as np
import pykalman


def main(src, dst):
    with open(src) as f:
        p = json.load(f)
    ys = np.ma.masked_invalid(
        np.array([[np.nan] * p["ny"] if y is None else y for y in p["observations"]], dtype=float)
    )

    def model():
        return pykalman.KalmanFilter(
            transition_matrices=np.array(p["A"]),
            observation_matrices=np.array(p["H"]),
            transition_covariance=np.array(p["Q"]),
            observation_covariance=np.array(p["R"]),
            initial_state_mean=np.array(p["m0"]),
            initial_state_covariance=np.array(p["P0"]),
        )

    kf = model()
    fm, fc = kf.filter(ys)
    sm, sc = kf.smooth(ys)
    out = {
        "version": pykalman.__version__ if hasattr(pykalman, "__version__") else "unknown",
        "filtered_means": fm.tolist(),
        "filtered_covs": fc.tolist(),
        "smoothed_means": sm.tolist(),
        "smoothed_covs": sc.tolist(),
        "loglikelihood": float(kf.loglikelihood(ys)),
        "em": [],
    }
    for em_vars in p["em_vars"]:
        # em() updates the filter in place: every set of em_vars starts from the same model
        fit = model().em(ys, n_iter=p["n_iter"], em_vars=em_vars)
        out["em"].append(
            {
                "em_vars": em_vars,
                "Q": fit.transition_covariance.tolist(),
                "R": fit.observation_covariance.tolist(),
                "m0": np.asarray(fit.initial_state_mean).tolist(),
                "P0": np.asarray(fit.initial_state_covariance).tolist(),
                "loglikelihood": float(fit.loglikelihood(ys)),
            }
        )
    with open(dst, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
