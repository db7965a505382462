"""The needle studies from Python, returning dicts with the keys of the CLI's JSON.

Example (a sharded Monte Carlo study, as a job array or Dask would run it)::

    from steer import needle
    parts = [needle.montecarlo(300, seed=1, shard=(k, 3)) for k in range(3)]
    whole = needle.merge(parts)
    assert whole["trajectories"] == 300
"""

from __future__ import annotations

import json

from . import _native

#: Keys that hold wall-clock timings: they differ between runs, everything else is exact.
TIMING_KEYS = ("wall_seconds", "trajectories_per_second")


def montecarlo(trajectories, seed=1, shard=None):
    """The thesis's Monte Carlo study of the Lyapunov law (``needle montecarlo``).

    ``shard=(k, n)`` runs trajectories k, k+n, k+2n, ... of the ``trajectories`` in all; merge
    the shards with :func:`merge`. With the same seed every trajectory is the same whatever the
    threads, shards or machines. Returns the ``--json`` dict.
    """
    shard = None if shard is None else tuple(_whole(f"shard[{i}]", k) for i, k in enumerate(shard))
    return _native.montecarlo(_whole("trajectories", trajectories), _whole("seed", seed), shard)


def _whole(name, value):
    """``value`` as an int when it is one (``1e4`` too, as before), else a SteerError naming it."""
    if isinstance(value, float):
        if not value.is_integer():
            raise _native.SteerError(f"{name} must be a whole number, got {value}")
        return int(value)
    return value


def merge(summaries):
    """Merges shard summaries (dicts from :func:`montecarlo` or ``--json`` files' contents) of
    one run, as ``needle merge`` does: they must partition the run exactly."""
    return _native.montecarlo_merge([json.dumps(s) for s in summaries])


def identify(data=None, **options):
    """EM identification of the needle model's parameter (κ, or 1/ℓ for ``model="binm"``), Q and
    R (``needle identify``): on the thesis's Table 2.1 simulation when ``data`` is None, else on
    a recorded CSV file (the schema of docs/guides/needle.md; units in the header are converted).

    Options, as the CLI's: ``model`` ("mnm" or "binm"), ``kappa_guess``, ``max_iterations``,
    ``tolerance``, ``ieks_tolerance``, ``ieks_passes``; for the simulation also
    ``kappa_true``, ``q_true`` (= R_true), ``q_guess_factor``, ``r_guess_factor``, ``n``,
    ``seed``. Returns the ``--json`` dict.
    """
    return _native.needle_identify(None if data is None else str(data), **options)


def track(trajectory="cube", **options):
    """The Lyapunov law in closed loop on a scenario (``needle track``): ``trajectory`` is one of
    the CLI's (cube, circle, s-turn, straight-offset, helix); options ``noise``,
    ``saturate``, ``law`` ("blended" or "literal"), ``seed``, ``length_scale``, ``const_v``,
    ``const_b``, ``process_noise_scale``, ``allow_infeasible``. Returns the ``--json`` dict."""
    return _native.needle_track(trajectory, **options)
