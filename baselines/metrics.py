"""Episode metrics from recorded trajectories, and their aggregation over seeds.

All metrics are per agent and averaged over agents, so scenarios with the same N compare
directly. Samples are taken at every plant period whatever the policy's decision period, and
the metrics do not depend on the task version a policy was trained on, so every row compares:

``rms_error``
    sqrt(mean of (y_i - y_r)^2 over agents and samples with t >= settle).
``max_error``
    max |y_i - y_r| over agents and samples with t >= settle.
``mean_reward``
    the v0 default reward -(e_i^2 + 0.01 Q_i^2) (:data:`SCORE_WEIGHTS`) of every plant period
    but the last, as the v0 env computes it (e_i = y_i - y_r at the period's end, Q_i held over
    it), averaged over agents and periods.
``train_reward``
    the reward of the env the policy acts in (its own training task: version, weights, reward
    mode), per agent per decision, averaged over the episode.
``energy``
    control energy: (1/N) sum_i integral Q_i(t)^2 dt, with Q held over each period (exact for
    the zero-order hold).
``switch_rate``
    quantizer output changes per agent per second (a change is Q_i^k != Q_i^{k-1}, Q^{-1} = 0).
``diverged``
    1 if the episode ended because a state became non-finite or left ``state_bound``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mas_quant_env.options import EnvOptions

METRICS = ("rms_error", "max_error", "mean_reward", "train_reward", "energy", "switch_rate", "diverged")
#: (tracking, input) weights of ``mean_reward``: the v0 defaults, whatever the policy trained on
SCORE_WEIGHTS = (EnvOptions().tracking_weight, EnvOptions().input_weight)

METRIC_LABELS = {
    "rms_error": "RMS err",
    "max_error": "max err",
    "mean_reward": "reward (v0 weights)",
    "train_reward": "own reward",
    "energy": "energy ∫Q²",
    "switch_rate": "switches/s",
    "diverged": "diverged",
}
# which direction is better, for "best in column" marking
HIGHER_IS_BETTER = {"mean_reward", "train_reward"}


def score_weights(weights: dict) -> tuple[float, float]:
    """(tracking, input) weights of ``mean_reward`` from ``tracking_weight`` / ``input_weight``
    entries of ``weights``, each defaulting to :data:`SCORE_WEIGHTS`."""
    return (weights.get("tracking_weight", SCORE_WEIGHTS[0]), weights.get("input_weight", SCORE_WEIGHTS[1]))


@dataclass
class Trajectory:
    """One evaluation episode of one policy.

    Attributes
    ----------
    t : (T,) sample times t_k = k dt, k = 0..T-1 (the state before plant period k)
    y : (T, N) outputs at t_k
    r : (T,) reference y_r(t_k)
    q : (T, N) quantized input applied over [t_k, t_k + dt)
    reward : (D, N) reward of the policy's env per decision per agent (D = T / action_repeat)
    dt : plant period
    diverged : whether the episode ended by divergence
    decision_period : the policy's decision period (default dt)
    """

    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    q: np.ndarray
    reward: np.ndarray
    dt: float
    diverged: bool = False
    decision_period: float | None = None

    def __post_init__(self):
        t_len = len(self.t)
        if self.decision_period is None:
            self.decision_period = self.dt
        for name in ("y", "r", "q"):
            if len(getattr(self, name)) != t_len:
                raise ValueError(f"Trajectory.{name} has {len(getattr(self, name))} samples, t has {t_len}")
        if not self.dt > 0:
            raise ValueError(f"Trajectory.dt must be > 0, got {self.dt}")

    @property
    def error(self) -> np.ndarray:
        return self.y - self.r[:, None]


def episode_metrics(traj: Trajectory, settle: float, weights=SCORE_WEIGHTS) -> dict[str, float]:
    """The metrics of :data:`METRICS` for one episode (see the module docstring).

    ``weights`` = (tracking, input) weights of ``mean_reward``. The tracking metrics of an
    episode that diverged before ``settle`` are NaN.
    """
    if settle < 0:
        raise ValueError(f"settle must be >= 0, got {settle}")
    e = traj.error
    mask = traj.t >= settle - 1e-9
    tail = e[mask]
    tail = tail[np.all(np.isfinite(tail), axis=1)]
    n = traj.y.shape[1]
    steps = len(traj.t)
    q = np.where(np.isfinite(traj.q), traj.q, 0.0)
    prev = np.vstack([np.zeros((1, n)), q[:-1]])
    switches = np.count_nonzero(q != prev)
    w_track, w_input = weights
    score = -(w_track * e[1:] ** 2 + w_input * q[:-1] ** 2)
    return {
        "rms_error": float(np.sqrt(np.mean(tail**2))) if tail.size else float("nan"),
        "max_error": float(np.max(np.abs(tail))) if tail.size else float("nan"),
        "mean_reward": float(np.mean(score)) if steps > 1 else float("nan"),
        "train_reward": float(np.mean(traj.reward)) if len(traj.reward) else float("nan"),
        "energy": float(np.sum(q**2) * traj.dt / n),
        "switch_rate": float(switches / (n * steps * traj.dt)) if steps else float("nan"),
        "diverged": float(bool(traj.diverged)),
    }


def aggregate(per_seed: list[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Mean and standard deviation over seeds, metric by metric.

    ``diverged`` is averaged over all seeds (the divergence rate); the other metrics over the
    seeds that did not diverge (NaN when every seed diverged).
    """
    out = {}
    ok = [m for m in per_seed if not m["diverged"]]
    for k in METRICS:
        vals = np.array([m[k] for m in (per_seed if k == "diverged" else ok)], dtype=float)
        vals = vals[np.isfinite(vals)]
        out[k] = (float(vals.mean()), float(vals.std())) if vals.size else (float("nan"), float("nan"))
    return out
