"""The search space of the practical tunings: design parameters of eqs. (3)-(33) to draw from.

The paper's gains need sampling periods near 1e-5 s (errata E26). The practical tunings keep
the controller's structure and search its design parameters at a practical period:
``examples/practical_tuning.py`` (on the paper's task, in continuous-time closed loop) and the
leaderboard's same-rate search (per task, on the evaluation's plant) draw from :data:`RANGES`
and refine around the best candidates with :func:`perturb`.
"""

from __future__ import annotations

import numpy as np

#: log-uniform ranges of the design parameters (sigma2 follows sigma1)
RANGES = {
    "tau": (1.0, 4.0),
    "k1": (0.1, 3.0),
    "k2": (0.1, 3.0),
    "g1": (1.0, 8.0),
    "g2": (1.0, 8.0),
    "gamma": (1e-3, 2.0),
    "sigma1": (0.01, 1.0),
    "sigma3": (0.01, 3.0),
    "varrho": (0.01, 2.0),
}
#: the initial values of mu_hat the search tries
MU0 = (0.0, 0.5, 1.0, 1.5, 2.0)


def draw(rng: np.random.Generator) -> dict:
    """One candidate: every parameter log-uniform in :data:`RANGES`, mu_hat(0) from :data:`MU0`."""
    kw = {k: float(np.exp(rng.uniform(np.log(a), np.log(b)))) for k, (a, b) in RANGES.items()}
    kw["sigma2"] = kw["sigma1"]
    kw["mu_hat0"] = float(rng.choice(MU0))
    return kw


def perturb(kw: dict, rng: np.random.Generator, scale: float = 0.3) -> dict:
    """A neighbour of ``kw``: each parameter scaled by exp(N(0, scale)) and kept in its range,
    mu_hat(0) moved by N(0, 0.3) and kept >= 0."""
    out = {}
    for k, v in kw.items():
        if k == "mu_hat0":
            out[k] = float(max(0.0, v + rng.normal(0.0, 0.3)))
        elif k == "sigma2":
            continue
        else:
            lo, hi = RANGES.get(k, (0.0, np.inf))
            out[k] = float(np.clip(v * np.exp(rng.normal(0.0, scale)), lo, hi))
    out["sigma2"] = out["sigma1"]
    return out


def rounded(kw: dict) -> dict:
    """Two significant digits per parameter (the form the shipped tunings are written in)."""
    return {k: float(f"{v:.2g}") for k, v in kw.items()}
