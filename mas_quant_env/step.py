"""One compiled call per environment step, for every view (ParallelEnv, Gymnasium, VecEnv).

:func:`env_step` checks and scales the actions, shifts the output history, runs the physics
of :func:`~mas_quant_env.core.advance_copy` (quantizer eq. 2, ZOH, RK4 of eq. 1), flags
divergence, evaluates the reference at the new time and builds observations and rewards
(:func:`~mas_quant_env.observation.observe_copy`) and the episode ends of B copies, so that
the Python side of a step only packs the results into the API's containers. The copies are
independent: :data:`env_step_parallel` runs them on all numba threads with the same results.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from ._compile import serial_and_parallel
from .core import advance_copy, copy_diverged
from .observation import observe_copy
from .reference import CUSTOM, reference_eval


def _env_step(actions, u_max, u, hist, steps, x, q, switches, q_code, q_p0, q_p1, levels, dt,
              substeps, family, theta, phi, w_amp, w_freq, w_phase, w_cos, w_sin, bound, ref_code,
              ref_params, ref, indptr, indices, weights, pinning, state_mode, w_track, w_input,
              max_cycles, obs, err, z1, reward, diverged, truncated, n_chunks):
    """Advance every copy one control period; returns -1, or the flat index b * N + i of the
    first non-finite action (then nothing has changed).

    ``actions`` (B, N) are clipped to [-1, 1] and scaled by ``u_max`` into ``u`` (the plant
    input of eq. 2); ``u_max <= 0`` means unscaled. ``ref`` (B, 3) holds the reference at the
    new times on entry when ``ref_code`` is CUSTOM (a Python callable); otherwise it is
    evaluated here. ``diverged`` (B,): a state left ``bound`` or became non-finite;
    ``truncated`` (B,): the episode reached ``max_cycles`` steps without diverging.
    """
    nb, n = actions.shape
    for b in range(nb):
        for i in range(n):
            if not np.isfinite(actions[b, i]):
                return b * n + i
    n_hist = hist.shape[1]
    size = (nb + n_chunks - 1) // n_chunks
    for chunk in prange(n_chunks):
        ws = np.empty((2, 2 * substeps + 1))
        first = chunk * size
        for b in range(first, min(nb, first + size)):
            for i in range(n):
                a = actions[b, i]
                u[b, i] = min(max(a, -1.0), 1.0) * u_max if u_max > 0.0 else a
                for k in range(n_hist - 1, 0, -1):
                    hist[b, k, i] = hist[b, k - 1, i]
                if n_hist:
                    hist[b, 0, i] = x[b, i, 0]
            advance_copy(b, u, steps, x, q, switches, q_code, q_p0, q_p1, levels, dt, substeps,
                         family, theta, phi, w_amp, w_freq, w_phase, w_cos, w_sin, ws)
            out = copy_diverged(x, b, bound)
            diverged[b] = out
            truncated[b] = steps[b] >= max_cycles and not out
            if ref_code != CUSTOM:
                if b > first and steps[b] == steps[b - 1]:  # copies in step share y_r(t)
                    ref[b, 0], ref[b, 1], ref[b, 2] = ref[b - 1, 0], ref[b - 1, 1], ref[b - 1, 2]
                else:
                    ref[b, 0], ref[b, 1], ref[b, 2] = reference_eval(ref_code, ref_params,
                                                                     steps[b] * dt)
            observe_copy(b, x, q, ref, hist, indptr, indices, weights, pinning, state_mode,
                         bound, w_track, w_input, obs, err, z1, reward)
    return -1


env_step, env_step_parallel = serial_and_parallel(_env_step)
