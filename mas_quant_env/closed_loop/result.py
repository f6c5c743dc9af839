"""Results of closed-loop runs: :class:`SimulationResult` (one copy), :class:`SimulationResults`
(a batch)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..files import atomic_path

DEFAULT_WINDOWS = ((0.0, None), (5.0, None), (10.0, None))
#: the values of :attr:`SimulationResult.status`
STATUSES = ("ok", "diverged", "step limit")


@dataclass
class SimulationResult:
    """One closed-loop run. Arrays are on the output grid ``t`` (T,); agents on the last axis.

    Attributes
    ----------
    t, y_r : (T,) time and reference y_r(t)
    y, u, q : (T, N) outputs, control law (32) and quantized input at the grid instants
    u_absmax, q_absmax : (T, N) max abs(u), abs(Q) over all samples since the previous grid point
    mu_hat, z1, z2 : (T, N); theta_hat (T, N, S); theta_hat_ij (T, E, S)
    h_min, n_steps : (T,) smallest sampling period and number of samples in each interval
    switches : (N,) quantizer output changes
    status : "ok" (horizon reached, every state inside its bound), "diverged" (a state or input
        non-finite or beyond its bound) or "step limit" (the run needed more than ``max_steps``
        samples and was stopped, bounded so far)
    t_end : time reached; total_steps : number of samples; wall_time : seconds (whole batch)
    mode : "adaptive", "fixed" or "policy"; dt (fixed, policy) or tol (adaptive)
    """

    t: np.ndarray
    y_r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    q: np.ndarray
    u_absmax: np.ndarray
    q_absmax: np.ndarray
    mu_hat: np.ndarray
    theta_hat: np.ndarray
    theta_hat_ij: np.ndarray
    z1: np.ndarray
    z2: np.ndarray
    h_min: np.ndarray
    n_steps: np.ndarray
    switches: np.ndarray
    status: str
    t_end: float
    total_steps: int
    wall_time: float
    mode: str
    dt: float | None = None
    tol: float | None = None
    tau: tuple = field(default_factory=tuple)

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {STATUSES}, got {self.status!r}")

    @property
    def diverged(self) -> bool:
        """True if a state or input became non-finite or left its bound (not on "step limit")."""
        return self.status == "diverged"

    @property
    def step_limited(self) -> bool:
        """True if the run was stopped at ``max_steps`` samples before the horizon."""
        return self.status == "step limit"

    @property
    def bounded(self) -> bool:
        """True if the run reached the horizon with every state inside its bound."""
        return self.status == "ok"

    @property
    def n_agents(self) -> int:
        return self.y.shape[1]

    @property
    def error(self) -> np.ndarray:
        """(T, N) tracking errors y_i - y_r."""
        return self.y - self.y_r[:, None]

    def _mask(self, t0, t1):
        t1 = self.t[-1] if t1 is None else t1
        return (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12) & np.isfinite(self.y).all(axis=1)

    def metrics(self, windows=DEFAULT_WINDOWS, rms_window=(10.0, None)) -> dict:
        """Per-agent metrics (arrays of shape (N,)).

        ``max_err_<t0>_<t1>``: max abs(y_i - y_r) over each window; ``rms_err_<t0>_<t1>``: RMS
        error over ``rms_window``; ``max_u``, ``max_q``: max abs(u_i), abs(Q_i) over all samples;
        ``switches``: quantizer switches; plus ``status`` and ``total_steps``.
        """
        err = np.abs(self.error)
        out = {}
        for t0, t1 in windows:
            if t0 >= self.t[-1] and t0 > 0:
                continue  # window starts after the horizon
            m = self._mask(t0, t1)
            key = f"max_err_{t0:g}_{(self.t[-1] if t1 is None else t1):g}"
            out[key] = err[m].max(axis=0) if m.any() else np.full(self.n_agents, np.nan)
        r0, r1 = rms_window
        if r0 >= self.t[-1]:
            r0 = self.t[-1] / 2.0  # short run: RMS over its second half
        m = self._mask(r0, r1)
        key = f"rms_err_{r0:g}_{(self.t[-1] if r1 is None else r1):g}"
        out[key] = np.sqrt(np.mean(err[m] ** 2, axis=0)) if m.any() else np.full(self.n_agents, np.nan)
        out["max_u"] = np.nanmax(self.u_absmax, axis=0)
        out["max_q"] = np.nanmax(self.q_absmax, axis=0)
        out["switches"] = self.switches.copy()
        out["status"] = self.status
        out["total_steps"] = self.total_steps
        return out

    def metrics_table(self, title: str | None = None, **kw) -> str:
        """Markdown table of :meth:`metrics`, one row per agent."""
        m = self.metrics(**kw)
        keys = [k for k in m if k not in ("status", "total_steps")]
        head = "| agent | " + " | ".join(keys) + " |"
        sep = "|---|" + "---|" * len(keys)
        rows = []
        for i in range(self.n_agents):
            cells = []
            for k in keys:
                v = m[k][i]
                cells.append(f"{int(v)}" if k == "switches" else f"{v:.4g}")
            rows.append(f"| {i + 1} | " + " | ".join(cells) + " |")
        lines = ([f"**{title}**", ""] if title else []) + [head, sep] + rows
        return "\n".join(lines)

    def to_csv(self, path):
        """Write columns ``t, y_r, y_1..y_N, u_1..u_N, Q_1..Q_N`` (one row per grid point)."""
        n = self.n_agents
        cols = (
            ["t", "y_r"]
            + [f"y_{i + 1}" for i in range(n)]
            + [f"u_{i + 1}" for i in range(n)]
            + [f"Q_{i + 1}" for i in range(n)]
        )
        data = np.column_stack([self.t, self.y_r, self.y, self.u, self.q])
        with atomic_path(path) as tmp:
            np.savetxt(tmp, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
        return path

    def plot(self, path, what: str = "both", title: str | None = None):
        """Save a figure: ``what`` = "outputs" (y_i with y_r, and tracking errors, Figs. 3/5),
        "inputs" (quantized inputs Q_i, Figs. 4/6) or "both". Matplotlib is imported here."""
        from .plotting import plot_runs

        return plot_runs([self], path, what, title)


class SimulationResults(list):
    """The runs of a batch (``simulate(..., batch_size=B)``), one :class:`SimulationResult`
    per copy, in copy order. A plain list with a few batch-wide views."""

    @property
    def status(self) -> list[str]:
        """Every copy's status."""
        return [r.status for r in self]

    @property
    def bounded(self) -> np.ndarray:
        """(B,) True where the copy reached the horizon inside its bounds."""
        return np.array([r.bounded for r in self], dtype=bool)

    @property
    def diverged(self) -> np.ndarray:
        """(B,) True where the copy diverged (not on "step limit")."""
        return np.array([r.diverged for r in self], dtype=bool)

    def plot(self, path, what: str = "both", title: str | None = None):
        """Save one figure with every copy's curves overlaid (agent i in colour Ci), panels as
        :meth:`SimulationResult.plot`."""
        from .plotting import plot_runs

        if not len(self):
            raise ValueError("SimulationResults.plot: no runs to plot")
        return plot_runs(list(self), path, what, title)
