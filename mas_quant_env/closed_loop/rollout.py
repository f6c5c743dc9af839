"""``rollout_policy``: the controller as a sampled policy on the environments' plant."""

from __future__ import annotations

import time

import numpy as np

from ..controller import KFilterBackstepping
from ..core import BatchedSystem
from ..scenario import Scenario
from .driver import check_batch_size, generators
from .result import SimulationResult, SimulationResults


def rollout_policy(
    scenario: Scenario,
    controller: KFilterBackstepping,
    horizon: float | None = None,
    batch_size: int | None = None,
    rng=None,
):
    """Run ``controller`` as a sampled policy on :class:`~mas_quant_env.core.BatchedSystem`
    (the environments' plant, control period ``scenario.dt``), as on an environment with
    ``u_max=None``: each period the controller gets ``t``, ``y``, ``q`` and the reference rows
    of the pinned agents, exactly the measurements the environments publish.

    A copy ends as "diverged" when its plant leaves ``scenario.state_bound`` or its controller
    reports divergence (``controller.diverged``; that sample's ``u`` is NaN and it is not
    applied).

    Returns a :class:`SimulationResult` (``batch_size`` None, the default) or
    :class:`SimulationResults` (``batch_size`` an integer) on the control grid, mode
    ``"policy"``; ``u_absmax``/``q_absmax`` are the per-period values.
    """
    if not isinstance(controller, KFilterBackstepping):
        raise ValueError(f"controller must be a KFilterBackstepping, got {type(controller).__name__}")
    horizon = scenario.horizon if horizon is None else float(horizon)
    B = check_batch_size(batch_size)
    N, S, E = scenario.n_agents, scenario.n_params, scenario.graph.n_edges
    sysm = BatchedSystem(scenario, B)
    gens = generators(scenario, rng, B)
    sysm.reset(gens if scenario.is_random else None)
    controller.reset(B)
    n_steps = int(round(horizon / scenario.dt))
    pinned = (scenario.graph.pinning > 0).astype(float)
    T = n_steps + 1
    Y, U, Q = (np.full((B, T, N), np.nan) for _ in range(3))
    MU_, Z1, Z2 = (np.full((B, T, N), np.nan) for _ in range(3))
    active = np.ones(B, dtype=bool)
    t0 = time.perf_counter()
    t_end = np.full(B, horizon)
    for k in range(T):
        t = sysm.t.astype(float)
        r, rd, rdd = scenario.reference.evaluate(t)
        ref = np.stack([r, rd, rdd], axis=-1)[:, None, :] * pinned[None, :, None]
        meas = {"t": t, "y": sysm.y.copy(), "q": sysm.q.copy(), "reference": ref}
        u = controller.act(meas)
        lost = active & controller.diverged  # the controller's own divergence (never NaN u)
        Y[active, k] = sysm.y[active]
        U[active, k] = np.where(lost[:, None], np.nan, u)[active]
        MU_[active, k] = controller.mu_hat[active]
        Z1[active, k] = controller.last_info[active, :, 0]
        Z2[active, k] = controller.last_info[active, :, 1]
        t_end[lost] = sysm.t[lost]
        active &= ~lost
        if k == n_steps or not active.any():
            break
        sysm.step(u, active)
        Q[active, k] = sysm.q[active]
        bad = active & sysm.diverged()
        t_end[bad] = sysm.t[bad]
        active &= ~bad
        if not active.any():
            break
    wall = time.perf_counter() - t0
    t_grid = np.arange(T) * scenario.dt
    y_r = scenario.reference.evaluate(t_grid)[0]
    out = SimulationResults(
        SimulationResult(
            t=t_grid,
            y_r=y_r,
            y=Y[b],
            u=U[b],
            q=Q[b],
            u_absmax=np.abs(U[b]),
            q_absmax=np.abs(Q[b]),
            mu_hat=MU_[b],
            theta_hat=np.full((T, N, S), np.nan),
            theta_hat_ij=np.full((T, E, S), np.nan),
            z1=Z1[b],
            z2=Z2[b],
            h_min=np.full(T, scenario.dt),
            n_steps=np.ones(T, dtype=np.int64),
            switches=sysm.switches[b].copy(),
            status="ok" if active[b] else "diverged",
            t_end=float(t_end[b]),
            total_steps=n_steps,
            wall_time=wall,
            mode="policy",
            dt=scenario.dt,
            tau=tuple(controller.params["tau"].tolist()),
        )
        for b in range(B)
    )
    return out[0] if batch_size is None else out
