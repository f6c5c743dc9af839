"""The K-filter adaptive backstepping controller of Section 3 as a policy object.

``KFilterBackstepping`` holds the design parameters (validated at construction), builds the
compiled parameter arrays used by :func:`mas_quant_env.simulate` (faithful continuous-time
reproduction) and acts as a policy on the environments::

    ctrl = KFilterBackstepping(scenario, tau=6.0)
    ctrl.reset()
    actions = ctrl.act(env)          # env.measurements() is read; or pass that dict

What crosses which edge (errata E8)
-----------------------------------
Agent i's controller uses only: its own output y_i and its own applied quantized input Q_i;
the reference (y_r, y_r', y_r'') if and only if h_i > 0; and, for every in-neighbour j
(a_ij > 0), the message :class:`AgentMessage` that j's controller produces from j's own data:
``y_j, zeta_j, Xi_j, eta_j, Q_j, phi_j(y_j), tau_j, g_j2, f_j1(y_j), f_j2(y_j), f_j1'(y_j)``.
In the compiled kernels the messages are a (N, M) array packed by every agent from its own
data (:func:`.k_filter.pack_message`); agent i's terms (:func:`.backstepping.agent_terms`)
read row i (its own) and rows ``indices[indptr[i]:indptr[i+1]]`` only. :meth:`messages`
returns the same information as a list of dataclasses, for inspection.

From the environment the policy needs exactly ``env.measurements()``: ``t``, ``y`` (all
agents' outputs; agent i's own and those its out-neighbours receive in j's message), ``q`` (the
applied quantized inputs over the last period, Q_i for agent i's filter, Q_j for the messages)
and ``reference`` (rows for pinned agents; rows of unpinned agents are ignored and zeroed).

Discretization on an environment
--------------------------------
Between two samples t_{k-1}, t_k the policy integrates its filters and estimates over the
elapsed period (RK4, ``max_substep`` at most) with y and the reference rows linearly
interpolated between the two samples (both are known at t_k, so this is causal) and the
applied input Q^{k-1} held, which is exactly what the plant received. Then it evaluates the
control law (32) at t_k with the neighbours' Q_j^{k-1} (errata E25).

Cyclic graphs (errata E28)
--------------------------
Through beta_i every u_i contains about (|mu_hat_i| / c_i) Q_j of each neighbour; around a
directed cycle this algebraic loop has gain prod |mu_hat_i| / c_i > 1 and the design is
ill-posed at any sampling period. A cyclic graph therefore raises ``ValueError`` unless
``allow_cyclic=True`` (then a ``UserWarning`` is issued).

Divergence
----------
A design that does not suit the control period (the Section 4 gains at 0.01 s, errata E26, or
the practical gains on a large random graph) can blow up. :meth:`KFilterBackstepping.act`
never returns a non-finite input: a copy whose inputs or state become non-finite is marked in
``diverged`` and gets u = 0 from then on (batched call), or :class:`ControllerDivergedError`
is raised (unbatched call), until its next episode starts.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..models import FAMILIES
from ..policy_io import EnvActor, InputScaling, find_view
from ..scenario import Scenario
from .kernels import PolicySamples, policy_kernel
from .layout import (
    ETA,
    MU,
    NP,
    P_G1,
    P_G2,
    P_GAMMA,
    P_H,
    P_K1,
    P_K2,
    P_SIG1,
    P_SIG2,
    P_SIG3,
    P_TAU,
    P_VARRHO,
    TH,
    THE,
    XI,
    ZETA,
    ControllerArrays,
    n_ctrl_state,
)


@dataclass(frozen=True)
class AgentMessage:
    """What agent j transmits to each agent that has j as an in-neighbour (errata E8)."""

    sender: int
    y: float  # output y_j
    zeta: np.ndarray  # (2,) K-filter state
    Xi: np.ndarray  # (2, S) K-filter state
    eta: np.ndarray  # (2,) K-filter state
    q_applied: float  # Q_j applied over the last period (errata E25)
    family: str  # j's known model structure
    phi: float  # phi_j(y_j)
    tau: float  # tau_j
    g2: float  # g_j2
    f1: np.ndarray  # f_j1(y_j) (S,)
    f2: np.ndarray  # f_j2(y_j) (S,)
    df1: np.ndarray  # f_j1'(y_j) (S,)


class ControllerDivergedError(RuntimeError):
    """The controller's inputs or states became non-finite (unbatched :meth:`KFilterBackstepping.act`).

    ``t`` is the sample time at which it was detected. The controller keeps refusing until a
    new episode starts (a sample time not after the previous one, or ``reset()``).
    """

    def __init__(self, t: float):
        self.t = float(t)
        super().__init__(
            f"KFilterBackstepping diverged at t = {self.t:g} s: its control inputs or "
            "states became non-finite (the gains do not suit this scenario or control "
            "period, errata E26); start a new episode or call reset()"
        )


_POSITIVE = ("g1", "g2", "k1", "k2", "gamma", "sigma1", "sigma2", "sigma3", "varrho")


def _per_agent(name, value, n):
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have one entry per agent ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _gain_matrices(name, value, count, s, what):
    g = np.asarray(value, dtype=np.float64)
    if g.ndim == 0:
        g = np.broadcast_to(g * np.eye(s), (count, s, s))
    elif g.shape == (count,):
        g = g[:, None, None] * np.eye(s)
    elif g.shape == (s, s):
        g = np.broadcast_to(g, (count, s, s))
    elif g.shape != (count, s, s):
        raise ValueError(
            f"{name} must be a scalar, ({count},) per {what}, ({s}, {s}) or ({count}, {s}, {s}); got shape {g.shape}"
        )
    g = np.ascontiguousarray(g, dtype=np.float64).copy()
    for n in range(count):
        if not np.all(np.isfinite(g[n])) or not np.allclose(g[n], g[n].T):
            raise ValueError(f"{name}[{n}] must be a finite symmetric matrix")
        if np.linalg.eigvalsh(g[n]).min() <= 0:
            raise ValueError(f"{name}[{n}] must be positive definite (eigenvalues > 0)")
    return g


class KFilterBackstepping:
    """Distributed K-filter adaptive backstepping controller (eqs. 3-33, errata E3-E28).

    Every per-agent parameter accepts a scalar (same for all agents) or one value per agent;
    defaults are the Section 4 values (errata E16-E18).

    Parameters
    ----------
    scenario : Scenario
        Supplies the graph (a_ij, h_i), the agents' known model structures (family, phi) and
        the quantizer; never the unknown theta_i or disturbances.
    tau : float or (N,)
        tau_i >= 1 of the K-filter (3) (errata E24). Default 6.
    g1, g2 : float or (N,)
        g_i1, g_i2 > 0, so that s^2 + g_i1 s + g_i2 is Hurwitz (3). Default 4, 4.
    k1, k2 : float or (N,)
        k_i1, k_i2 > 0 of (18) and (28) (errata E16). Default 2, 2.
    Gamma : float, (N,), (S, S) or (N, S, S)
        Gamma_i > 0, adaptation gain of theta_hat_i (19), (29). Default I (errata E17).
    Gamma_ij : float, (E,), (S, S) or (E, S, S)
        Gamma_ij > 0 per in-edge (graph CSR order), adaptation gain of theta_hat_ij. Default I.
    gamma : float or (N,)
        gamma_i > 0 of the mu_hat law (33) (errata E18). Default 1.
    sigma1, sigma2, sigma3 : float or (N,)
        Leakage sigma_i1, sigma_i2, sigma_i3 > 0 of (19), (20), (33). Default 0.1 each.
    varrho : float or (N,)
        varrho_i > 0 of the control law (32) ("q_i" in the printed list, errata E18). Default 0.1.
    theta_hat0, theta_hat_ij0, mu_hat0 : float or array
        Initial estimates ((N, S), (E, S), (N,)); zero in the paper (errata E21).
    max_substep : float
        Largest internal RK4 step (s) when acting on an environment. Default 1e-3.
    allow_cyclic : bool
        Accept a cyclic graph (errata E28) with a warning instead of raising.

    Attributes
    ----------
    arrays : ControllerArrays
        The compiled design data (``prm``, ``family``, ``phi``, ``Gamma``, ``Gamma_ij`` and the
        graph's CSR arrays) as one kernel argument.
    diverged : (B,) bool
        Copies whose control inputs or states became non-finite in :meth:`act` during their
        current episode. :meth:`act` never returns a non-finite input: a batched call returns
        u = 0 for these copies (check ``diverged`` after each call); an unbatched call raises
        :class:`ControllerDivergedError` (a ``RuntimeError``), again on every later call of
        the same episode. A new episode (a sample time not after the previous one, or
        :meth:`reset`) clears the flag.
    saturation : InputScaling
        After :meth:`act` on an environment with a finite ``u_max``: the scale and the (B, N)
        entries whose input exceeded it and were saturated at that call.
    """

    def __init__(
        self,
        scenario: Scenario,
        tau=6.0,
        g1=4.0,
        g2=4.0,
        k1=2.0,
        k2=2.0,
        Gamma=1.0,
        Gamma_ij=1.0,
        gamma=1.0,
        sigma1=0.1,
        sigma2=0.1,
        sigma3=0.1,
        varrho=0.1,
        theta_hat0=0.0,
        theta_hat_ij0=0.0,
        mu_hat0=0.0,
        max_substep=1e-3,
        allow_cyclic=False,
    ):
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        self.scenario = scenario
        g = scenario.graph
        n, s, e = scenario.n_agents, scenario.n_params, g.n_edges
        self.n_agents, self.n_params, self.n_edges = n, s, e
        if not g.is_acyclic():
            text = (
                "the communication graph has a directed cycle: through beta_i (errata E25) "
                "the control laws form an algebraic loop of gain prod |mu_hat_i|/c_i, and the "
                "design is ill-posed at any sampling period (errata E28)"
            )
            if not allow_cyclic:
                raise ValueError(text + "; pass allow_cyclic=True to run it anyway")
            warnings.warn(text, UserWarning, stacklevel=2)
        vals = {
            "tau": tau,
            "g1": g1,
            "g2": g2,
            "k1": k1,
            "k2": k2,
            "gamma": gamma,
            "sigma1": sigma1,
            "sigma2": sigma2,
            "sigma3": sigma3,
            "varrho": varrho,
        }
        arr = {k: _per_agent(k, v, n) for k, v in vals.items()}
        if np.any(arr["tau"] < 1.0):
            raise ValueError(f"tau must be >= 1 for every agent (eq. 3, errata E24), got {arr['tau'].tolist()}")
        for k in _POSITIVE:
            if np.any(arr[k] <= 0):
                extra = " (s^2 + g1 s + g2 Hurwitz needs g1 > 0 and g2 > 0)" if k in ("g1", "g2") else ""
                raise ValueError(f"{k} must be > 0 for every agent{extra}, got {arr[k].tolist()}")
        c = g.in_degree + g.pinning
        if np.any(c <= 0):
            raise ValueError("every agent needs an in-neighbour or h_i > 0 (c_i > 0, errata E7)")
        self.params = arr
        prm = np.zeros((n, NP))
        for key, col in (
            ("tau", P_TAU),
            ("g1", P_G1),
            ("g2", P_G2),
            ("k1", P_K1),
            ("k2", P_K2),
            ("gamma", P_GAMMA),
            ("sigma1", P_SIG1),
            ("sigma2", P_SIG2),
            ("sigma3", P_SIG3),
            ("varrho", P_VARRHO),
        ):
            prm[:, col] = arr[key]
        prm[:, P_H] = g.pinning
        self.prm = prm
        self.Gamma = _gain_matrices("Gamma", Gamma, n, s, "agent")
        self.Gamma_ij = _gain_matrices("Gamma_ij", Gamma_ij, max(e, 0), s, "edge") if e else np.zeros((0, s, s))
        self.family = scenario.family_codes
        self.family_names = tuple(a.family for a in scenario.agents)
        self.phi = np.array([a.phi for a in scenario.agents], dtype=np.float64)  # known phi_i
        self.indptr = g.indptr
        self.indices = g.indices
        self.weights = g.weights
        th0 = np.asarray(theta_hat0, dtype=np.float64)
        th0 = np.broadcast_to(th0, (n, s)) if th0.ndim == 0 else th0
        the0 = np.asarray(theta_hat_ij0, dtype=np.float64)
        the0 = np.broadcast_to(the0, (e, s)) if the0.ndim == 0 else the0
        mu0 = np.asarray(mu_hat0, dtype=np.float64)
        mu0 = np.broadcast_to(mu0, (n,)) if mu0.ndim == 0 else mu0
        for name, a_, shape in (("theta_hat0", th0, (n, s)), ("theta_hat_ij0", the0, (e, s)), ("mu_hat0", mu0, (n,))):
            if a_.shape != shape:
                raise ValueError(f"{name} must be a scalar or have shape {shape}, got {a_.shape}")
            if not np.all(np.isfinite(a_)):
                raise ValueError(f"{name} must be finite")
        self.theta_hat0, self.theta_hat_ij0, self.mu_hat0 = th0.copy(), the0.copy(), mu0.copy()
        if not (np.isfinite(max_substep) and max_substep > 0):
            raise ValueError(f"max_substep must be > 0 (seconds), got {max_substep}")
        self.max_substep = float(max_substep)
        self.n_state = n_ctrl_state(n, s, e)
        self.arrays = ControllerArrays(
            prm=self.prm,
            family=self.family,
            phi=self.phi,
            gam=self.Gamma,
            gamE=self.Gamma_ij,
            indptr=self.indptr,
            indices=self.indices,
            weights=self.weights,
        )
        self.reset()  # sets the controller state _C

    # ------------------------------------------------------------------ presets
    @classmethod
    def paper(cls, scenario: Scenario, tau: float = 6.0, **overrides) -> KFilterBackstepping:
        """Section 4 design (tau = 6 or 10, everything else as printed, errata E16-E18)."""
        return cls(scenario, tau=tau, **overrides)

    #: Gains of :meth:`practical` (found by ``examples/practical_tuning.py``).
    #: Bounded on Scenario.paper() at dt = 0.01 s and at 0.02 s (2x margin on the period).
    PRACTICAL = dict(
        tau=2.4,
        g1=1.0,
        g2=8.0,
        k1=0.54,
        k2=1.6,
        gamma=0.0017,
        sigma1=0.011,
        sigma2=0.011,
        sigma3=1.1,
        varrho=0.018,
        mu_hat0=1.5,
    )

    @classmethod
    def practical(cls, scenario: Scenario, **overrides) -> KFilterBackstepping:
        """The same controller structure with gains that stay bounded at the environments'
        control period (0.01 s), found by ``examples/practical_tuning.py`` (docs: practical tuning)."""
        kw = dict(cls.PRACTICAL)
        kw.update(overrides)
        return cls(scenario, **kw)

    #: Gains of :meth:`practical_v1`, found by ``examples/practical_tuning.py --dt 0.05
    #: --samples 300 --refine 150 --margin 1.5`` (seed 0): bounded on Scenario.paper() sampled
    #: at 0.05 s and at 0.075 s, and on 8 of 8 randomized draws.
    PRACTICAL_V1 = dict(
        tau=1.5,
        g1=4.1,
        g2=8.0,
        k1=0.5,
        k2=0.1,
        gamma=0.0011,
        sigma1=0.97,
        sigma2=0.97,
        sigma3=0.082,
        varrho=0.04,
        mu_hat0=1.1,
    )

    @classmethod
    def practical_v1(cls, scenario: Scenario, **overrides) -> KFilterBackstepping:
        """Gains that stay bounded when the controller is sampled at ``consensus_tracking_v1``'s
        decision period (0.05 s = 5 plant periods), so that it can be compared with learned
        policies at their rate."""
        kw = dict(cls.PRACTICAL_V1)
        kw.update(overrides)
        return cls(scenario, **kw)

    # ------------------------------------------------------------------ state
    def initial_state(self) -> np.ndarray:
        """Flat controller state at t = 0: filters zero, estimates at their initial values."""
        n, s, e = self.n_agents, self.n_params, self.n_edges
        c = np.zeros(self.n_state)
        c[TH(n, s) : TH(n, s) + n * s] = self.theta_hat0.ravel()
        c[THE(n, s) : THE(n, s) + e * s] = self.theta_hat_ij0.ravel()
        c[MU(n, s, e) : MU(n, s, e) + n] = self.mu_hat0
        return c

    def reset(self, batch_size: int | None = None):
        """Forget all controller state (filters, estimates, last sample)."""
        b = 1 if batch_size is None else int(batch_size)
        if b < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self._C = np.tile(self.initial_state(), (b, 1))
        self._t_prev = np.full(b, np.nan)
        self._y_prev = np.zeros((b, self.n_agents))
        self._ref_prev = np.zeros((b, self.n_agents, 3))
        self.last_info = np.zeros((b, self.n_agents, 7))
        self.diverged = np.zeros(b, dtype=np.bool_)
        self.saturation = InputScaling(None, np.zeros((b, self.n_agents), dtype=bool))
        if not hasattr(self, "_actor"):  # kept across resets: its env, and whether it warned
            self._actor = EnvActor("KFilterBackstepping")
        self._actor.forget()
        return self

    def state(self, b: int = 0) -> dict:
        """Controller state of copy b as named arrays."""
        n, s, e = self.n_agents, self.n_params, self.n_edges
        c = self._C[b]
        return {
            "zeta": c[ZETA(n) : ZETA(n) + 2 * n].reshape(n, 2).copy(),
            "Xi": c[XI(n) : XI(n) + 2 * n * s].reshape(n, 2, s).copy(),
            "eta": c[ETA(n, s) : ETA(n, s) + 2 * n].reshape(n, 2).copy(),
            "theta_hat": c[TH(n, s) : TH(n, s) + n * s].reshape(n, s).copy(),
            "theta_hat_ij": c[THE(n, s) : THE(n, s) + e * s].reshape(e, s).copy(),
            "mu_hat": c[MU(n, s, e) : MU(n, s, e) + n].copy(),
        }

    @property
    def mu_hat(self) -> np.ndarray:
        """(B, N) mu_hat_i of every copy (a copy)."""
        n, s, e = self.n_agents, self.n_params, self.n_edges
        return self._C[:, MU(n, s, e) : MU(n, s, e) + n].copy()

    def messages(self, y, q, b: int = 0) -> list[AgentMessage]:
        """The messages every agent j sends given outputs y (N,) and applied inputs q (N,)."""
        st = self.state(b)
        out = []
        for j in range(self.n_agents):
            fam = FAMILIES[self.family_names[j]]
            f1, f2, df1, phi = fam.regressors(np.array([y[j]]), self.phi[j])
            pad = self.n_params - fam.n_params
            out.append(
                AgentMessage(
                    sender=j,
                    y=float(y[j]),
                    zeta=st["zeta"][j],
                    Xi=st["Xi"][j],
                    eta=st["eta"][j],
                    q_applied=float(q[j]),
                    family=self.family_names[j],
                    phi=float(phi[0]),
                    tau=float(self.prm[j, P_TAU]),
                    g2=float(self.prm[j, P_G2]),
                    f1=np.pad(f1[0], (0, pad)),
                    f2=np.pad(f2[0], (0, pad)),
                    df1=np.pad(df1[0], (0, pad)),
                )
            )
        return out

    def in_neighbors(self, i: int) -> np.ndarray:
        """The agents whose messages agent i reads."""
        return self.indices[self.indptr[i] : self.indptr[i + 1]].copy()

    # ------------------------------------------------------------------ policy
    @classmethod
    def for_env(cls, env, **overrides) -> KFilterBackstepping:
        """The shipped tuning that suits ``env``'s decision period, on ``env``'s scenario.

        ``env`` is any view of this package, wrapped or not. A decision period up to 0.02 s
        gets :meth:`practical` (bounded at 0.01 s and 0.02 s on the paper's task), one up to
        0.075 s :meth:`practical_v1` (bounded at 0.05 s and 0.075 s: ``consensus_tracking_v1``'s
        period and a margin). ``overrides`` replace single gains.

        The tunings were found on the paper's task and stay bounded on the suite's ``paper``,
        ``mixed``, ``coarse`` and ``uncertain`` tasks; they are not checked on ``env``'s own
        scenario: on deep graphs the initial transient grows hop by hop (errata E27; both
        tunings diverge on the ``large`` task and on many random graphs), which :meth:`act`
        reports (``diverged``, :class:`ControllerDivergedError`), never as a non-finite input.

        Raises
        ------
        ValueError
            For a graph with a directed cycle (the design is ill-posed there, errata E28; unless
            ``allow_cyclic=True``), or a decision period beyond 0.075 s (no shipped tuning is
            known to stay bounded; the message names the search that finds one).
        """
        view = find_view(env)
        sc = view.scenario
        if not sc.graph.is_acyclic() and not overrides.get("allow_cyclic", False):
            raise ValueError(
                "KFilterBackstepping.for_env: the communication graph has a directed cycle, "
                "so the K-filter design is ill-posed at any sampling period (errata E28); "
                "use a model-free baseline (e.g. PD consensus) on this task, or pass "
                "allow_cyclic=True to run it anyway"
            )
        return getattr(cls, cls.tuning_for_period(view.decision_period))(sc, **overrides)

    @staticmethod
    def tuning_for_period(period: float) -> str:
        """The name of the shipped tuning for a decision period (s): ``"practical"`` up to 0.02 s,
        ``"practical_v1"`` up to 0.075 s (the periods each was checked to stay bounded at on the
        paper's task); ValueError beyond."""
        if period <= 0.02 * (1 + 1e-9):
            return "practical"
        if period <= 0.075 * (1 + 1e-9):
            return "practical_v1"
        raise ValueError(
            f"KFilterBackstepping: no shipped tuning is known to stay bounded at a "
            f"decision period of {period:g} s (practical: up to 0.02 s, practical_v1: up to "
            f"0.075 s); search one with `python examples/practical_tuning.py --dt {period:g}`"
        )

    def act(self, env_or_measurements, agents=None):
        """Control inputs for the current sample.

        Parameters
        ----------
        env_or_measurements : environment or dict
            Any view of this package, also behind wrappers (``gymnasium.make``, PettingZoo's
            AEC wrappers, SB3's ``VecNormalize``): the controller reads its ``measurements()``
            and returns actions in that view's own format (:mod:`mas_quant_env.policy_io`).
            Or the measurements dict ``{"t", "y", "q", "reference"}``: unbatched ``t``
            scalar, ``y``/``q`` (N,), ``reference`` (N, 3); or batched with a leading B axis.
        agents : list of str, optional
            Agent names for the returned dict (default: the env's ``possible_agents``, else
            ``"agent_0"``...).

        Returns
        -------
        For an environment: its actions. With ``u_max=None`` they are the raw inputs of
        eq. (32); with a finite ``u_max`` they are ``clip(u / u_max, -1, 1)``, so the plant
        receives u saturated at +-u_max, ``saturation.saturated`` says which entries were
        saturated and the first saturation warns (the paper's design assumes unsaturated
        input). For a measurements dict: ``{agent: np.array([u_i], dtype=float32)}`` when
        unbatched, a (B, N) float64 array when batched, raw u. Always finite: see ``diverged``.

        Raises
        ------
        ControllerDivergedError
            Unbatched input only, when the controller has diverged in this episode.
        """
        src = env_or_measurements
        if isinstance(src, dict):
            return self._act(src, agents)
        actions = self._actor(src, lambda meas: self._act(meas, None, raw=True), agents)
        self.saturation = self._actor.scaling
        return actions

    def _act(self, meas: dict, agents, raw: bool = False):
        """Inputs from a measurements dict: (B, N) with ``raw`` (or for batched input), else the
        unbatched dict of :meth:`act`."""
        y = np.asarray(meas["y"], dtype=np.float64)
        batched = y.ndim == 2
        n = self.n_agents
        y = y.reshape(-1, n)
        bsz = y.shape[0]
        t = np.asarray(meas["t"], dtype=np.float64).reshape(-1)
        if t.size == 1 and bsz > 1:
            t = np.full(bsz, t[0])
        q = np.asarray(meas["q"], dtype=np.float64).reshape(bsz, n)
        ref = np.asarray(meas["reference"], dtype=np.float64).reshape(bsz, n, 3)
        ref = ref * (self.prm[:, P_H] > 0)[None, :, None]  # only pinned agents use y_r (Sec. 3)
        if self._C.shape[0] != bsz:
            self.reset(bsz)
        span = np.zeros(bsz)
        fresh = ~np.isfinite(self._t_prev) | (t <= self._t_prev)
        if np.any(fresh):  # first sample of an episode (or the env was reset)
            self._C[fresh] = self.initial_state()
            self.diverged[fresh] = False
        span[~fresh] = t[~fresh] - self._t_prev[~fresh]
        n_sub = max(1, int(math.ceil(span.max() / self.max_substep - 1e-9))) if span.max() > 0 else 1
        u = np.zeros((bsz, n))
        samples = PolicySamples(
            y_prev=self._y_prev,
            y_now=np.ascontiguousarray(y),
            ref_prev=self._ref_prev,
            ref_now=np.ascontiguousarray(ref),
            q=np.ascontiguousarray(q),
            span=span,
        )
        policy_kernel(self._C, samples, n_sub, self.arrays, self.diverged, u, self.last_info)
        self._t_prev = t.copy()
        self._y_prev = y.copy()
        self._ref_prev = ref.copy()
        if not batched and self.diverged[0]:
            raise ControllerDivergedError(t[0])
        if batched or raw:
            return u
        names = list(agents) if agents is not None else [f"agent_{i}" for i in range(n)]
        return {names[i]: np.array([u[0, i]], dtype=np.float32) for i in range(n)}

    __call__ = act  # (the same frame depth for the saturation warning)

    def describe(self) -> dict:
        """The design parameters (per agent) as plain lists."""
        return {k: v.tolist() for k, v in self.params.items()}

    def __repr__(self):
        p = {k: (float(v[0]) if np.all(v == v[0]) else v.tolist()) for k, v in self.params.items()}
        return f"KFilterBackstepping({', '.join(f'{k}={v}' for k, v in p.items())})"
