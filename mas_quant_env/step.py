"""One compiled call per environment step, for every view (ParallelEnv, Gymnasium, VecEnv).

:func:`env_step` checks and scales the actions, shifts the output history, runs the physics
of :func:`~mas_quant_env.core.advance_block` (quantizer eq. 2, ZOH, RK4 of eq. 1), flags
divergence, evaluates the reference at the new time and builds observations and rewards
(:func:`~mas_quant_env.observation.observe_unpacked`) and the episode ends of B copies, so that
the Python side of a step only packs the results into the API's containers. The copies are
independent: :data:`env_step_parallel` runs them on all numba threads with the same results.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import prange

from ._compile import borrowed_groups, njit
from .core import LANES, Lanes, PlantArrays, advance_block, copy_diverged, make_lanes
from .observation import ObservationArrays, observe_unpacked
from .reference import CUSTOM, reference_eval


class EpisodeArrays(NamedTuple):
    """The action and episode-end part of :func:`env_step`'s arguments.

    ``u`` (B, N) receives the plant inputs; actions are clipped to
    [-action_bound, action_bound] and multiplied by ``input_scale`` (``EnvOptions``) and held
    for ``repeat`` plant periods (one decision); ``ref_code``, ``ref_params`` select the
    reference (:func:`reference_eval`); a custom (Python) reference is passed in ``ref_seq``
    (B, repeat, 3), its values at the ends of the decision's periods; ``diverged``,
    ``truncated`` (B,) receive the episode ends after ``max_cycles`` decisions.
    ``period_y``, ``period_q`` (B, repeat, N), when recording (B > 0; else (0, 0, 0)),
    receive y_i and Q_i after each plant period of the decision (NaN after a diverging
    period), so that evaluations see every period.
    """

    u: np.ndarray
    action_bound: float
    input_scale: float
    repeat: int
    ref_code: int
    ref_params: np.ndarray
    ref_seq: np.ndarray
    max_cycles: int
    diverged: np.ndarray
    truncated: np.ndarray
    period_y: np.ndarray
    period_q: np.ndarray


@njit(cache=True, borrow=True)
def env_step(actions, args, lanes, first, stop):
    """Advance copies b in [first, stop) one decision; returns -1, or the flat index b * N + i
    of the first non-finite action (then nothing has changed).

    ``args`` is a :class:`~mas_quant_env._compile.KernelArgs` whose groups are taken on loan
    (:func:`~mas_quant_env._compile.borrowed_groups`) and named here.
    ``e`` (:class:`EpisodeArrays`): actions (B, N) are clipped and scaled into ``e.u``, the
    plant input of eq. (2), held for ``e.repeat`` plant periods, each quantized (eq. 2),
    integrated (eq. 1) and observed; the reward is the mean over the periods, everything else
    describes the last one. ``plant`` (:class:`~mas_quant_env.core.PlantArrays`) is advanced by
    :func:`~mas_quant_env.core.advance_block`, which integrates a block of
    :data:`~mas_quant_env.core.LANES` copies side by side in the scratch
    (:class:`~mas_quant_env.core.Lanes`); a copy that diverges stops at that period while the
    others of its block go on. ``o`` (:class:`~mas_quant_env.observation.ObservationArrays`):
    the reference is evaluated here at the new times (read from ``e.ref_seq`` when
    ``ref_code`` is CUSTOM; copies at the same time share one evaluation); ``o.hist`` is
    shifted before the step. ``e.diverged`` (B,): a state left ``o.bound`` or became
    non-finite; ``e.truncated`` (B,): the episode reached ``max_cycles`` decisions without
    diverging.

    ``lanes`` is None for the batch's own scratch (the ``lanes`` group), in the call from
    Python, which checks the actions first; or a chunk's own :class:`~mas_quant_env.core.Lanes`,
    in the calls of :func:`env_step_parallel`, which checked them. Python calls this kernel,
    with no compiled level between: numba optimizes a callee again and generates its machine
    code again inside every compiled caller, so each level costs seconds of the first step's
    compilation. It borrows (counts no references): ``args`` arrives as the address of its
    table, and the groups' arrays come on loan.
    """
    if lanes is None:
        bad = first_non_finite(actions, first, stop)
        if bad >= 0:
            return bad
    episode, plant_group, observed, own = borrowed_groups(args)  # ty: ignore[missing-argument]  # an intrinsic: numba adds the typing context
    e, plant, o = EpisodeArrays(*episode), PlantArrays(*plant_group), ObservationArrays(*observed)
    ln = Lanes(*own) if lanes is None else lanes
    # every field read once, outside the loops
    u, lim, scale, k, ref_code, ref_params, ref_seq = (
        e.u,
        e.action_bound,
        e.input_scale,
        e.repeat,
        e.ref_code,
        e.ref_params,
        e.ref_seq,
    )
    diverged, truncated, max_steps = e.diverged, e.truncated, e.max_cycles * e.repeat
    hist, ref, z1, reward, bound, hist_z1 = o.hist, o.ref, o.z1, o.reward, o.bound, o.history_z1
    indptr, indices, weights, pinning, state_mode = o.indptr, o.indices, o.weights, o.pinning, o.state_mode
    w_track, w_input, hist_bound, consensus, z1_scale = (
        o.w_track,
        o.w_input,
        o.hist_bound,
        o.consensus_reward,
        o.z1_scale,
    )
    obs, err = o.obs, o.err
    period_y, period_q = e.period_y, e.period_q
    record = period_y.shape[0] > 0
    x, q, steps, dt = plant.x, plant.q, plant.steps, plant.dt
    n = actions.shape[1]
    n_hist = hist.shape[1]
    running, done, total = ln.running, ln.periods, ln.total
    for start in range(first, stop, LANES):
        m = min(LANES, stop - start)
        for lane in range(m):
            b = start + lane
            for i in range(n):
                u[b, i] = min(max(actions[b, i], -lim), lim) * scale
                for kk in range(n_hist - 1, 0, -1):
                    hist[b, kk, i] = hist[b, kk - 1, i]
                if n_hist:
                    hist[b, 0, i] = z1[b, i] if hist_z1 else x[b, i, 0]
            if record:
                period_y[b] = np.nan
                period_q[b] = np.nan
            running[lane] = True
            done[lane] = 0
        for period in range(k):
            advance_block(u, plant, ln, start, m)
            for lane in range(m):
                if not running[lane]:
                    continue
                b = start + lane
                done[lane] += 1
                out = copy_diverged(x, b, bound)
                if ref_code == CUSTOM:
                    ref[b, 0], ref[b, 1], ref[b, 2] = (
                        ref_seq[b, period, 0],
                        ref_seq[b, period, 1],
                        ref_seq[b, period, 2],
                    )
                elif b > first and steps[b] == steps[b - 1]:
                    ref[b, 0], ref[b, 1], ref[b, 2] = ref[b - 1, 0], ref[b - 1, 1], ref[b - 1, 2]
                else:
                    ref[b, 0], ref[b, 1], ref[b, 2] = reference_eval(ref_code, ref_params, steps[b] * dt)
                observe_unpacked(
                    b,
                    x,
                    q,
                    ref,
                    hist,
                    indptr,
                    indices,
                    weights,
                    pinning,
                    state_mode,
                    bound,
                    w_track,
                    w_input,
                    hist_z1,
                    hist_bound,
                    consensus,
                    z1_scale,
                    obs,
                    err,
                    z1,
                    reward,
                )
                if record:
                    for i in range(n):
                        period_y[b, period, i] = x[b, i, 0]
                        period_q[b, period, i] = q[b, i]
                if k > 1:
                    for i in range(n):
                        total[lane, i] = reward[b, i] if period == 0 else total[lane, i] + reward[b, i]
                if out:
                    running[lane] = False
        for lane in range(m):
            b = start + lane
            if k > 1:
                for i in range(n):
                    reward[b, i] = total[lane, i] / done[lane]
            out = not running[lane]
            diverged[b] = out
            truncated[b] = steps[b] >= max_steps and not out
    return -1


@njit(cache=True, parallel=True)
def env_step_parallel(actions, args, n_chunks, first, stop):
    """:func:`env_step` with the copies of [first, stop) in ``n_chunks`` contiguous chunks on
    numba's threads, each chunk with scratch of its own (a function call per chunk, as in
    :func:`~mas_quant_env.core.batch_step_parallel`); the copies are independent, so the
    results are those of :func:`env_step`."""
    bad = first_non_finite(actions, first, stop)
    if bad >= 0:
        return bad
    plant = PlantArrays(*borrowed_groups(args)[1])  # ty: ignore[missing-argument]  # an intrinsic: numba adds the typing context
    size = (stop - first + n_chunks - 1) // n_chunks
    for chunk in prange(n_chunks):
        lo = first + chunk * size
        env_step(actions, args, make_lanes(plant), lo, min(stop, lo + size))
    return -1


@njit(cache=True, borrow=True)
def first_non_finite(actions, first, stop):
    """-1, or the flat index b * N + i of the first non-finite action of copies b in
    [first, stop) of (B, N) ``actions``."""
    n = actions.shape[1]
    for b in range(first, stop):
        for i in range(n):
            if not np.isfinite(actions[b, i]):
                return b * n + i
    return -1
