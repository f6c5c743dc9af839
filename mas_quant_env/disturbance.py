"""Unknown bounded disturbances w_i(t) = [w_i1, w_i2] (Assumption 3).

Every disturbance is a sum of K sinusoids per agent and component,
``w_ic(t) = sum_k amp[i,c,k] sin(freq[i,c,k] t + phase[i,c,k])``, so one compiled formula
serves the paper's disturbance, none, and random smooth ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

from ._checks import boolean, choice, integer, mapping, nbytes, real

KINDS = ("paper", "none", "random")
#: most sinusoids per component; the tables take 5 x 2 x n_modes float64 per agent and copy
MAX_MODES = 1024
#: largest w_bar (Assumption 3) and largest angular frequency (rad/s)
MAX_BOUND = 1e6
MAX_FREQUENCY = 1e6


def _table_bytes(k: int) -> int:
    return 5 * 2 * 8 * k  # amp, freq, phase, cos, sin: (2, K) float64 each, per agent and copy


@dataclass(frozen=True)
class Disturbance:
    """Disturbance specification.

    Parameters
    ----------
    kind : {"paper", "none", "random"}
        ``"paper"``: w_i = [0, 0.1 i sin(i t)] with 1-based i (Section 4, errata E19).
        ``"random"``: ``n_modes`` sinusoids per component with random frequencies in
        ``(0, max_frequency]`` and random phases and weights, scaled so that
        ``||w_i(t)|| <= bound`` for all t (Assumption 3), drawn anew at each reset.
    bound : float
        w_bar of Assumption 3 for ``"random"``, in ``[0, MAX_BOUND]``.
    n_modes : int
        Sinusoids per component for ``"random"``, in ``[1, MAX_MODES]``.
    max_frequency : float
        Highest angular frequency (rad/s) for ``"random"``, in ``(0, MAX_FREQUENCY]``.
    randomize_phase : bool
        For ``"paper"``: draw the phase of each sinusoid uniformly at each reset (a real bool;
        the strings ``"false"``/``"true"`` are refused).
    """

    kind: str = "paper"
    bound: float = 0.5
    n_modes: int = 3
    max_frequency: float = 3.0
    randomize_phase: bool = False

    def __post_init__(self):
        choice(self.kind, "Disturbance.kind", KINDS)
        bound = real(self.bound, "Disturbance.bound", 0.0, MAX_BOUND)
        n_modes = integer(
            self.n_modes,
            "Disturbance.n_modes",
            1,
            MAX_MODES,
            memory=lambda k: f"{nbytes(_table_bytes(k))} per agent and copy",
        )
        max_frequency = real(self.max_frequency, "Disturbance.max_frequency", 0.0, MAX_FREQUENCY, low_open=True)
        randomize_phase = boolean(self.randomize_phase, "Disturbance.randomize_phase")
        for name, v in (
            ("bound", bound),
            ("n_modes", n_modes),
            ("max_frequency", max_frequency),
            ("randomize_phase", randomize_phase),
        ):
            object.__setattr__(self, name, v)

    @property
    def is_random(self) -> bool:
        return self.kind == "random" or (self.kind == "paper" and self.randomize_phase)

    @property
    def n_terms(self) -> int:
        return self.n_modes if self.kind == "random" else 1

    def tables(self, n_agents: int, rng: np.random.Generator | None = None):
        """Sinusoid tables (amp, freq, phase), each shaped (n_agents, 2, K)."""
        k = self.n_terms
        amp = np.zeros((n_agents, 2, k))
        freq = np.zeros((n_agents, 2, k))
        phase = np.zeros((n_agents, 2, k))
        if self.is_random and rng is None:
            raise ValueError(f"a {self.kind!r} disturbance with randomization needs a numpy Generator")
        gen = cast(np.random.Generator, rng)  # not None wherever it is used (is_random)
        if self.kind == "paper":
            idx = np.arange(1, n_agents + 1, dtype=float)
            amp[:, 1, 0] = 0.1 * idx
            freq[:, 1, 0] = idx
            if self.randomize_phase:
                phase[:, 1, 0] = gen.uniform(0.0, 2.0 * np.pi, n_agents)
        elif self.kind == "random":
            weights = gen.dirichlet(np.ones(k), size=(n_agents, 2))
            amp[:] = weights * (self.bound / np.sqrt(2.0))  # |w_ic| <= bound/sqrt(2)
            freq[:] = gen.uniform(0.0, self.max_frequency, (n_agents, 2, k))
            freq[freq == 0.0] = self.max_frequency
            phase[:] = gen.uniform(0.0, 2.0 * np.pi, (n_agents, 2, k))
        return amp, freq, phase

    def evaluate(self, t, amp, freq, phase):
        """w(t) for tables from :meth:`tables`: returns shape ``t.shape + (n_agents, 2)``."""
        t = np.asarray(t, dtype=float)[..., None, None, None]
        return np.sum(amp * np.sin(freq * t + phase), axis=-1)

    def to_dict(self) -> dict:
        return {
            "kind": self.kind,
            "bound": self.bound,
            "n_modes": self.n_modes,
            "max_frequency": self.max_frequency,
            "randomize_phase": self.randomize_phase,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Disturbance:
        """Inverse of :meth:`to_dict` (missing keys take their defaults)."""
        return cls(**mapping(d, "Disturbance", ("kind", "bound", "n_modes", "max_frequency", "randomize_phase")))
