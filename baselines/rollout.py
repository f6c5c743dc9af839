"""One policy on one scenario: the evaluation episode of every seed, at every plant period.

:func:`rollout` runs a policy in the env it acts in (``policy.make_env``, with
:func:`policy_options`) on one copy per seed; the policy decides every ``action_repeat`` plant
periods and the returned :class:`~.metrics.Trajectory` of each seed records every plant period.
Used by :mod:`.evaluate` and by the learning curves recorded during training (:mod:`.sb3`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mas_quant_env.options import EnvOptions

from .metrics import Trajectory
from .policies import Policy, env_kwargs


class NotApplicable(ValueError):
    """A policy refuses a scenario (e.g. the K-filter design on a cyclic graph, errata E28)."""


def policy_options(policy: Policy, env_options: dict | None = None) -> EnvOptions:
    """The env options of ``policy``'s evaluation env: ``env_options`` under the policy's own;
    analytic (raw) policies act on the unscaled input u (``u_max = None``) with the default
    observation."""
    opts = {**(env_options or {}), **policy.env_options}
    if policy.raw:
        for k in ("observation", "history", "history_signal", "integral", "integral_bound", "preview"):
            opts.pop(k, None)
        return dataclasses.replace(EnvOptions(**opts), u_max=None)
    return EnvOptions(**opts)


def rollout(
    policy: Policy,
    scenario,
    seeds: list,
    horizon: float,
    env_options: dict | None = None,
    saturate_u_max: float | None = None,
) -> list:
    """Run ``policy`` on one copy per seed for ``horizon`` seconds; one Trajectory per seed.

    The env is built by ``policy.make_env`` with :func:`policy_options`; the policy decides
    every ``action_repeat`` plant periods and the trajectory records every plant period
    (``record_periods``). Seeds must be consecutive (copy b is seeded ``seeds[0] + b``). An
    episode ends early only if it diverges, or if the policy returns a non-finite input
    (counted as divergence).
    """
    seeds = list(seeds)
    if seeds != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"seeds must be consecutive integers, got {seeds}")
    b, n, dt = len(seeds), scenario.n_agents, scenario.dt
    opts = policy_options(policy, env_options)
    k = opts.action_repeat
    n_dec = int(round(horizon / (dt * k)))
    if n_dec < 1:
        raise ValueError(f"horizon must cover at least one decision ({dt * k:g} s), got {horizon}")
    n_steps = n_dec * k
    try:
        policy.reset(scenario, b)
    except ValueError as exc:
        raise NotApplicable(f"{policy.name}: {exc}") from exc
    venv = policy.make_env(scenario, b, max_cycles=n_dec + 1, **env_kwargs(opts))
    venv.record_periods(True)
    venv.seed(seeds[0])
    obs = venv.reset()
    policy.reset(scenario, b)
    t = np.arange(n_steps) * dt
    y = np.full((b, n_steps + 1, n), np.nan)
    q = np.full((b, n_steps, n), np.nan)
    rew = np.full((b, n_dec, n), np.nan)
    length = np.full(b, n_steps)
    diverged = np.zeros(b, dtype=bool)
    alive = np.ones(b, dtype=bool)
    y[:, 0] = venv.measurements()["y"]
    for d in range(n_dec):
        meas = venv.measurements()
        a = np.asarray(policy.act(obs, meas), dtype=np.float64).reshape(b, n)
        if policy.raw and saturate_u_max is not None:
            a = np.clip(a, -saturate_u_max, saturate_u_max)
        bad = alive & ~np.all(np.isfinite(a), axis=1)
        if bad.any():  # controller blew up: the episode counts as diverged at this decision
            length[bad] = d * k
            diverged |= bad
            alive &= ~bad
        a = np.where(alive[:, None] & np.isfinite(a), a, 0.0)
        obs, r, done, infos = venv.step(a.reshape(b * n, 1))
        pm = venv.period_metrics()
        span = slice(d * k, (d + 1) * k)
        y[alive, d * k + 1 : (d + 1) * k + 1] = pm["y"][alive]
        q[alive, span] = pm["q"][alive]
        rew[alive, d] = r.reshape(b, n)[alive]
        ended = alive & done.reshape(b, n).any(axis=1)
        # the periods that ran (Q is recorded for exactly those): a copy that diverged within
        # the decision keeps its states up to the diverging period, as with action_repeat 1
        ran = np.isfinite(pm["q"]).all(axis=2).sum(axis=1)
        length[ended] = d * k + ran[ended]
        diverged |= ended & np.array([bool(infos[c * n].get("diverged")) for c in range(b)])
        alive &= ~ended
        if not alive.any():
            break
    ref = scenario.reference.evaluate(t)[0]
    out = []
    for c in range(b):
        m = length[c]
        out.append(
            Trajectory(
                t[:m],
                y[c, :m],
                ref[:m],
                q[c, :m],
                rew[c, : -(-m // k)],
                dt,
                diverged=bool(diverged[c]),
                decision_period=venv.decision_period,
            )
        )
    venv.close()
    return out
