"""Adapter from the evaluation's policy interface to :class:`mas_quant_env.controller.KFilterBackstepping`."""

from __future__ import annotations

import numpy as np


class _BatchedKFilter:
    """Calls the controller on batched measurements; returns raw inputs u (B, N)."""

    def __init__(self, ctrl, batch_size: int):
        self.ctrl = ctrl
        self.ctrl.reset(batch_size)

    def act(self, meas: dict) -> np.ndarray:
        """u (B, N); rows of copies whose controller diverged are NaN, which the evaluation
        counts as divergence (the controller itself hands them 0)."""
        u = np.asarray(self.ctrl.act(meas), dtype=np.float64)
        return np.where(self.ctrl.diverged[:, None], np.nan, u)


def build_kfilter(scenario, batch_size: int, tuning: str = "practical", **kwargs):
    """The K-filter controller for ``scenario`` with a named tuning, reset for B copies.

    ``tuning`` is a classmethod of ``KFilterBackstepping`` (``"practical"``: gains that stay
    bounded at the env's 0.01 s control period; ``"paper"``: Section 4 gains, which diverge
    under a 0.01 s zero-order hold, errata E26). ``kwargs`` override single design
    parameters.
    """
    from mas_quant_env.controller import KFilterBackstepping

    factory = getattr(KFilterBackstepping, tuning, None)
    if (
        tuning.startswith("_")
        or not callable(factory)
        or not isinstance(KFilterBackstepping.__dict__.get(tuning), classmethod)
    ):
        raise ValueError(
            f"K-filter tuning {tuning!r} is not a KFilterBackstepping constructor; use 'practical' or 'paper'"
        )
    return _BatchedKFilter(factory(scenario, **kwargs), batch_size)
