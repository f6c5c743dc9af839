"""Batched simulation core: B independent copies of an N-agent system, arrays (batch, agent, ...).

No RL library is imported here. One call of :meth:`BatchedSystem.step` quantizes the inputs of
every agent of every copy (eq. 2), holds them over the control period (zero-order hold) and
integrates eq. (1) with ``substeps`` fixed RK4 steps, all inside one compiled kernel.

The kernel takes the copies in blocks of :data:`LANES` (:func:`advance_block`): per agent, one
loop over the block quantizes (a branch-free eq. 2, :func:`~mas_quant_env.quantizer.hysteresis_bracketed`),
one gathers the states into the agent-major scratch :class:`Lanes`, and one runs the RK4 stages,
which the compiler turns into SIMD instructions over the block. Every lane does the operations
of one copy in the order of the scalar method, so the results are those of B separate
integrations, bit for bit.

numba inlines (``inline="always"``) only the small helpers whose loops the compiler must see
whole, such as :func:`rk4_lanes`: it copies and retypes a callee's code at every call site, so
inlining the larger ones (:func:`advance_block`, the quantizer's search, the drift of each
model) would cost seconds of compile time at the first step and gain nothing at run time, where
LLVM inlines or calls them as it finds best.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import get_num_threads, prange

from ._checks import ConfigTypeError, integer, nbytes
from ._compile import KernelArgs, borrowed_groups, njit
from .models import MANIPULATOR, SHIP, family_drift, manipulator_drift, ship_drift
from .quantizer import HYSTERESIS, bracket_table, hysteresis_bracketed, level_table, quantize_tabled
from .scenario import Scenario


@njit(cache=True, inline="always")
def disturbance_eval(w_amp, w_freq, w_phase, i, c, t):
    """w_ic(t) = sum_k amp sin(freq t + phase) (Assumption 3); zero terms cost nothing."""
    w = 0.0
    for k in range(w_amp.shape[2]):
        a = w_amp[i, c, k]
        if a != 0.0:
            w += a * np.sin(w_freq[i, c, k] * t + w_phase[i, c, k])
    return w


@njit(cache=True, inline="always")
def plant_rhs(t, x, q_in, family, theta, phi_gain, w_amp, w_freq, w_phase, dx):
    """dx/dt of eq. (1) for one copy: x (N, 2), held quantized input q_in (N,).

    phi is the agent's constant input gain ``phi_gain`` for both shipped families.
    """
    w = np.empty((x.shape[0], 2))
    disturbance_at(w_amp, w_freq, w_phase, t, w)
    plant_rhs_w(x, q_in, family, theta, phi_gain, w, dx)


@njit(cache=True, inline="always")
def disturbance_at(w_amp, w_freq, w_phase, t, w):
    """w_ic(t) of one copy's agents into w (N, 2) (Assumption 3)."""
    for i in range(w.shape[0]):
        w[i, 0] = disturbance_eval(w_amp, w_freq, w_phase, i, 0, t)
        w[i, 1] = disturbance_eval(w_amp, w_freq, w_phase, i, 1, t)


@njit(cache=True, inline="always")
def plant_rhs_w(x, q_in, family, theta, phi_gain, w, dx):
    """:func:`plant_rhs` with the disturbance w (N, 2) already evaluated at the time."""
    for i in range(x.shape[0]):
        f1t, f2t = family_drift(family[i], x[i, 0], theta[i])
        # eq. (1): x1' = x2 + f1 theta + w1, x2' = phi Q(u) + f2 theta + w2
        dx[i, 0] = x[i, 1] + f1t + w[i, 0]
        dx[i, 1] = phi_gain[i] * q_in[i] + f2t + w[i, 1]


@njit(cache=True, inline="always")
def disturbance_stages(w_amp, w_freq, w_phase, w_cos, w_sin, b, i, t, ws):
    """w_ic(t + j h/2) of agent i of copy b into ws[c, j], j = 0 ... ws.shape[1] - 1
    (Assumption 3).

    One sine and cosine per term at t, then rotations by the angle freq h/2 (angle addition,
    with cos and sin of it tabled per episode in ``w_cos``, ``w_sin``).
    """
    for c in range(2):
        for j in range(ws.shape[1]):
            ws[c, j] = 0.0
        for k in range(w_amp.shape[3]):
            a = w_amp[b, i, c, k]
            if a != 0.0:
                arg = w_freq[b, i, c, k] * t + w_phase[b, i, c, k]
                sn, cs = np.sin(arg), np.cos(arg)
                cd, sd = w_cos[b, i, c, k], w_sin[b, i, c, k]
                ws[c, 0] += a * sn
                for j in range(1, ws.shape[1]):
                    sn, cs = sn * cd + cs * sd, cs * cd - sn * sd
                    ws[c, j] += a * sn


class PlantArrays(NamedTuple):
    """Everything :func:`advance_block` reads or updates, as one argument of the kernels.

    One definition of the contents (``BatchedSystem.plant_arrays``), so adding a state array
    cannot misalign a kernel's positional arguments. Shapes as in :class:`BatchedSystem`;
    ``levels`` is the quantizer's level table and ``q_start ... q_dead`` its
    :class:`~mas_quant_env.quantizer.BracketTable`. Python passes it as a plain tuple
    (``tuple(plant_arrays)``) in the ``plant`` group of a :class:`~mas_quant_env._compile.KernelArgs`,
    and the kernel names it again with ``PlantArrays(*plant)``, ``plant`` from
    :func:`~mas_quant_env._compile.borrowed_groups`.
    """

    steps: np.ndarray
    x: np.ndarray
    q: np.ndarray
    switches: np.ndarray
    q_code: int
    q_p0: float
    q_p1: float
    levels: np.ndarray
    q_start: np.ndarray
    q_top: np.ndarray
    q_raised: np.ndarray
    q_shift: int
    q_first: int
    q_dead: float
    dt: float
    substeps: int
    family: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    w_amp: np.ndarray
    w_freq: np.ndarray
    w_phase: np.ndarray
    w_cos: np.ndarray
    w_sin: np.ndarray
    w_shared: np.ndarray


#: copies integrated side by side, one SIMD lane each, by :func:`advance_block`
LANES = 32


class Lanes(NamedTuple):
    """Scratch of :func:`advance_block` for one block of up to :data:`LANES` copies, agent-major
    so that each agent's RK4 runs over the copies as one vectorizable loop, and of the
    per-copy bookkeeping of :func:`~mas_quant_env.step.env_step`."""

    x1: np.ndarray  # (N, LANES)
    x2: np.ndarray  # (N, LANES)
    u2: np.ndarray  # (N, LANES): phi Q(u), the held input term of eq. (1)
    theta: np.ndarray  # (N, S, LANES)
    w: np.ndarray  # (N, 2, 2 substeps + 1, LANES): w_c at the RK4 stage times
    ws: np.ndarray  # (2, 2 substeps + 1): one copy's stages
    running: np.ndarray  # (LANES,) bool: the copy has not diverged in this decision
    periods: np.ndarray  # (LANES,) int64: plant periods done in this decision
    total: np.ndarray  # (LANES, N): reward summed over those periods
    q: np.ndarray  # (LANES,): one agent's Q over the block
    exact: np.ndarray  # (LANES,) bool: q is final (else the input takes the table search)


@njit(cache=True)
def make_lanes(p):
    """Zeroed :class:`Lanes` for the :class:`PlantArrays` ``p``."""
    n, s, j = p.x.shape[1], p.theta.shape[2], 2 * p.substeps + 1
    return Lanes(
        np.zeros((n, LANES)),
        np.zeros((n, LANES)),
        np.zeros((n, LANES)),
        np.zeros((n, s, LANES)),
        np.zeros((n, 2, j, LANES)),
        np.zeros((2, j)),
        np.zeros(LANES, dtype=np.bool_),
        np.zeros(LANES, dtype=np.int64),
        np.zeros((LANES, n)),
        np.zeros(LANES),
        np.zeros(LANES, dtype=np.bool_),
    )


@njit(cache=True, inline="always")
def rk4_lanes(code, i, m, h, n_steps, x1s, x2s, u2s, th, w):
    """Agent i of the block's m copies advanced by ``n_steps`` RK4 steps of size h with
    u2 = phi Q(u) held (ZOH), in place in the :class:`Lanes` arrays x1s, x2s.

    The plants of eq. (1) are coupled only through the controllers, so each agent is
    integrated on its own; the loop over copies has no branch, so it runs on SIMD lanes, and
    every lane does the operations of the scalar method in the same order (the same bits).
    ``w[i, c, j]`` is w_c at the stage time t + j h/2 (:func:`disturbance_stages`).
    """
    for step in range(n_steps):
        j = 2 * step
        for lane in range(m):
            x1, x2, u2 = x1s[i, lane], x2s[i, lane], u2s[i, lane]
            w1s, w1m, w1e = w[i, 0, j, lane], w[i, 0, j + 1, lane], w[i, 0, j + 2, lane]
            w2s, w2m, w2e = w[i, 1, j, lane], w[i, 1, j + 1, lane], w[i, 1, j + 2, lane]
            a, c = th[i, 0, lane], th[i, 1, lane]
            d = th[i, 2, lane] if code == SHIP else 0.0
            # eq. (1): x1' = x2 + f1 theta + w1, x2' = phi Q(u) + f2 theta + w2
            f1t, f2t = ship_drift(x1, a, c, d) if code == SHIP else manipulator_drift(x1, a, c)
            k1a, k1b = x2 + f1t + w1s, u2 + f2t + w2s
            ya, yb = x1 + 0.5 * h * k1a, x2 + 0.5 * h * k1b
            f1t, f2t = ship_drift(ya, a, c, d) if code == SHIP else manipulator_drift(ya, a, c)
            k2a, k2b = yb + f1t + w1m, u2 + f2t + w2m
            ya, yb = x1 + 0.5 * h * k2a, x2 + 0.5 * h * k2b
            f1t, f2t = ship_drift(ya, a, c, d) if code == SHIP else manipulator_drift(ya, a, c)
            k3a, k3b = yb + f1t + w1m, u2 + f2t + w2m
            ya, yb = x1 + h * k3a, x2 + h * k3b
            f1t, f2t = ship_drift(ya, a, c, d) if code == SHIP else manipulator_drift(ya, a, c)
            k4a, k4b = yb + f1t + w1e, u2 + f2t + w2e
            x1s[i, lane] = x1 + h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
            x2s[i, lane] = x2 + h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)


@njit(cache=True, borrow=True)
def advance_block(u, p, ln, first, m):
    """One control period of the copies b = first + lane, lane < m, with ``ln.running[lane]``,
    in place: Q = quantize(u, Q^-) (eq. 2) per agent, then eq. (1) over [t, t + dt] with Q
    held; t = steps[b] * dt. ``p`` is the :class:`PlantArrays`, ``ln`` the :class:`Lanes`.

    When every copy of the block has the disturbance tables of the copy before it
    (``p.w_shared``) and the running ones are at the same time (every copy of a deterministic
    disturbance, stepped in lockstep), the stage values are evaluated once for the block.
    """
    # every field read once per block
    steps, x, family, theta, w_shared, phi = p.steps, p.x, p.family, p.theta, p.w_shared, p.phi
    q_mem, switches, levels, q_code, q_p0, q_p1 = p.q, p.switches, p.levels, p.q_code, p.q_p0, p.q_p1
    q_start, q_top, q_raised, q_shift, q_first, q_dead = p.q_start, p.q_top, p.q_raised, p.q_shift, p.q_first, p.q_dead
    wa, wf, wp, wc, wsn = p.w_amp, p.w_freq, p.w_phase, p.w_cos, p.w_sin
    x1s, x2s, u2s, th, w, ws, running = ln.x1, ln.x2, ln.u2, ln.theta, ln.w, ln.ws, ln.running
    qs, exact = ln.q, ln.exact
    n, n_params, n_stages, substeps = x.shape[1], theta.shape[2], ws.shape[1], p.substeps
    h = p.dt / substeps
    lead = -1  # the first running copy
    shared = True
    for lane in range(m):
        if lane > 0 and not w_shared[first + lane]:
            shared = False
        if running[lane]:
            if lead < 0:
                lead = lane
            elif steps[first + lane] != steps[first + lead]:
                shared = False
    if lead < 0:
        return
    bracketed = q_code == HYSTERESIS and q_start.size > 0
    for i in range(n):
        # eq. (2): one loop without branches over the block, then the inputs it cannot take
        # (every input of the other quantizers)
        inexact = not bracketed
        if bracketed:
            for lane in range(m):
                b = first + lane
                qs[lane], exact[lane] = hysteresis_bracketed(
                    u[b, i], q_mem[b, i], q_p0, levels, q_start, q_top, q_raised, q_shift, q_first, q_dead
                )
                inexact |= not exact[lane]
        if inexact:
            for lane in range(m):
                b = first + lane
                if running[lane] and not (bracketed and exact[lane]):
                    qs[lane] = quantize_tabled(q_code, u[b, i], q_mem[b, i], q_p0, q_p1, levels)
        for lane in range(m):
            b = first + lane
            if running[lane]:
                qn = qs[lane]
                if qn != q_mem[b, i]:
                    switches[b, i] += 1
                q_mem[b, i] = qn
                u2s[i, lane] = phi[b, i] * qn
            x1s[i, lane], x2s[i, lane] = x[b, i, 0], x[b, i, 1]
            for k in range(n_params):
                th[i, k, lane] = theta[b, i, k]
        if shared:
            disturbance_stages(wa, wf, wp, wc, wsn, first + lead, i, steps[first + lead] * p.dt, ws)
            for c in range(2):
                for j in range(n_stages):
                    wcj = ws[c, j]
                    for lane in range(m):
                        w[i, c, j, lane] = wcj
        else:
            for lane in range(m):
                b = first + lane
                if running[lane]:
                    disturbance_stages(wa, wf, wp, wc, wsn, b, i, steps[b] * p.dt, ws)
                    for c in range(2):
                        for j in range(n_stages):
                            w[i, c, j, lane] = ws[c, j]
        if family[i] == SHIP:
            rk4_lanes(SHIP, i, m, h, substeps, x1s, x2s, u2s, th, w)
        else:
            rk4_lanes(MANIPULATOR, i, m, h, substeps, x1s, x2s, u2s, th, w)
        for lane in range(m):
            if running[lane]:
                b = first + lane
                x[b, i, 0], x[b, i, 1] = x1s[i, lane], x2s[i, lane]
    for lane in range(m):
        if running[lane]:
            steps[first + lane] += 1


@njit(cache=True, borrow=True)
def batch_step(u, active, args, lanes, first, stop):
    """One control period (:func:`advance_block`) for the active copies b (``active[b]``) in
    [first, stop).

    ``args`` is a :class:`~mas_quant_env._compile.KernelArgs` with the ``plant`` group
    (:class:`PlantArrays`) and the batch's ``lanes`` scratch (:class:`Lanes`), taken on loan
    (:func:`~mas_quant_env._compile.borrowed_groups`). ``lanes`` is None for that scratch (the
    call from Python), or a chunk's own :class:`Lanes` (the calls of
    :func:`batch_step_parallel`). Python calls this kernel, with no compiled level between:
    numba optimizes a callee again and generates its machine code again inside every compiled
    caller, so each level costs seconds of the first call's compilation. It borrows, as
    :func:`~mas_quant_env.step.env_step` does.
    """
    _, plant, _, own = borrowed_groups(args)  # ty: ignore[missing-argument]  # an intrinsic: numba adds the typing context
    p = PlantArrays(*plant)
    ln = Lanes(*own) if lanes is None else lanes
    running = ln.running
    for start in range(first, stop, LANES):
        m = min(LANES, stop - start)
        for lane in range(m):
            running[lane] = active[start + lane]
        advance_block(u, p, ln, start, m)


@njit(cache=True, parallel=True)
def batch_step_parallel(u, active, args, n_chunks, first, stop):
    """:func:`batch_step` with the copies of [first, stop) in ``n_chunks`` contiguous chunks on
    numba's threads, each chunk with scratch of its own; each copy is independent, so results
    do not depend on the chunking. The chunk body is a function call: numba's parallel loops
    lose writes to arrays taken out of a tuple argument inside the loop body itself.
    """
    plant = PlantArrays(*borrowed_groups(args)[1])  # ty: ignore[missing-argument]  # an intrinsic: numba adds the typing context
    size = (stop - first + n_chunks - 1) // n_chunks
    for chunk in prange(n_chunks):
        lo = first + chunk * size
        batch_step(u, active, args, make_lanes(plant), lo, min(stop, lo + size))


#: batches at least this large use the multi-threaded kernel
PARALLEL_MIN_BATCH = 256
#: largest allocation a batch may ask for (a larger one is refused with the size it needs)
MEMORY_LIMIT = 32 * 2**30


def check_memory(what: str, n_bytes: float) -> None:
    """ValueError naming ``what`` if it would allocate more than :data:`MEMORY_LIMIT`."""
    if n_bytes > MEMORY_LIMIT:
        raise ValueError(
            f"{what} would allocate {nbytes(n_bytes)}, more than the limit of "
            f"{nbytes(MEMORY_LIMIT)}: use fewer copies, agents or disturbance modes"
        )


@njit(cache=True, borrow=True)
def copy_diverged(x, b, bound):
    """True if a state of copy b is beyond ``bound`` or non-finite."""
    for i in range(x.shape[1]):
        for c in range(2):
            if not np.abs(x[b, i, c]) <= bound:  # catches NaN too
                return True
    return False


@njit(cache=True)
def batch_diverged(x, bound):
    out = np.zeros(x.shape[0], dtype=np.bool_)
    for b in range(x.shape[0]):
        out[b] = copy_diverged(x, b, bound)
    return out


class BatchedSystem:
    """B copies of the scenario's plant, quantizer and disturbances.

    Parameters
    ----------
    scenario : Scenario
    batch_size : int
        B >= 1.

    Attributes (leading axes (B, N))
    ----------
    x : (B, N, 2) plant states; y = x[..., 0]
    q : (B, N) applied quantized input over the last period (the quantizer memory Q^-)
    switches : (B, N) number of quantizer output changes since reset
    steps : (B,) control steps since reset; ``t = steps * dt``
    theta, phi : (B, N, S), (B, N) the plant parameters of the current episode
    w_amp, w_freq, w_phase : (B, N, 2, K) disturbance tables
    w_cos, w_sin : (B, N, 2, K) cos and sin of freq * dt / (2 substeps), for the kernel
    """

    def __init__(self, scenario: Scenario, batch_size: int = 1):
        if not isinstance(scenario, Scenario):
            raise ConfigTypeError(
                f"BatchedSystem scenario must be a mas_quant_env.Scenario (e.g. Scenario.paper() or "
                f"mas_quant_env.tasks.get_task(name).scenario), got {type(scenario).__name__}"
            )
        b = integer(batch_size, "batch_size", 1)
        n, s, k = scenario.n_agents, scenario.n_params, scenario.disturbance.n_terms
        check_memory(f"batch_size = {b} copies of {n} agents", 8.0 * b * (n * (5 + s + 10 * k) + 1))
        self.scenario = scenario
        self.batch_size = b
        self.family = scenario.family_codes
        self.x = np.zeros((b, n, 2))
        self.q = np.zeros((b, n))
        self.switches = np.zeros((b, n), dtype=np.int64)
        self.steps = np.zeros(b, dtype=np.int64)
        self.theta = np.zeros((b, n, s))
        self.phi = np.ones((b, n))
        self.w_amp = np.zeros((b, n, 2, k))
        self.w_freq = np.zeros((b, n, 2, k))
        self.w_phase = np.zeros((b, n, 2, k))
        self.w_cos = np.ones((b, n, 2, k))  # cos and sin of freq h/2 (disturbance_stages)
        self.w_sin = np.zeros((b, n, 2, k))
        self.w_shared = np.zeros(b, dtype=np.bool_)  # copy b's disturbance tables are copy b-1's
        self._all = np.ones(b, dtype=np.bool_)
        self._q_code = scenario.quantizer.code
        self._q_p0, self._q_p1 = scenario.quantizer.params
        self._levels = level_table(self._q_code, self._q_p0, self._q_p1)
        self._brackets = bracket_table(self._q_code, self._q_p0, self._q_p1, self._levels)
        #: the kernels' view of this system (the same arrays, updated in place)
        self.plant_arrays = PlantArrays(
            self.steps,
            self.x,
            self.q,
            self.switches,
            self._q_code,
            self._q_p0,
            self._q_p1,
            self._levels,
            *self._brackets,
            scenario.dt,
            scenario.substeps,
            self.family,
            self.theta,
            self.phi,
            self.w_amp,
            self.w_freq,
            self.w_phase,
            self.w_cos,
            self.w_sin,
            self.w_shared,
        )
        self.plant_args = tuple(self.plant_arrays)  # what the kernels receive (see PlantArrays)
        #: scratch of the serial kernels (threaded chunks allocate their own)
        # the plain Python function (numpy), so that only the threaded kernels compile it
        self.lanes = tuple(make_lanes.py_func(self.plant_arrays))
        self._step_args = None  # KernelArgs of step(), built on first use

    def __getstate__(self):
        return {**self.__dict__, "_step_args": None}  # see TrackingBatch.__getstate__

    @property
    def t(self) -> np.ndarray:
        return self.steps * self.scenario.dt

    @property
    def y(self) -> np.ndarray:
        return self.x[..., 0]

    def reset(self, rngs=None, indices=None):
        """Start new episodes in copies ``indices`` (default all).

        ``rngs`` gives one numpy Generator per reset copy (needed when the scenario
        randomizes); copy b's episode depends only on its own Generator, so a batch equals B
        single systems seeded alike.
        """
        idx = np.arange(self.batch_size) if indices is None else np.atleast_1d(indices)
        if rngs is None:
            rngs = [None] * len(idx)
        if len(rngs) != len(idx):
            raise ValueError(f"need one Generator per reset copy ({len(idx)}), got {len(rngs)}")
        for b, rng in zip(idx, rngs):  # once per episode, not on the hot path
            d = self.scenario.sample(rng)
            self.x[b] = d.x0
            self.theta[b] = d.theta
            self.phi[b] = d.phi
            self.w_amp[b], self.w_freq[b], self.w_phase[b] = d.w_amp, d.w_freq, d.w_phase
        half_stage = 0.5 * self.scenario.dt / self.scenario.substeps
        self.w_cos[idx] = np.cos(self.w_freq[idx] * half_stage)
        self.w_sin[idx] = np.sin(self.w_freq[idx] * half_stage)
        # copies whose tables may now equal, or no longer equal, the previous copy's
        rows = np.unique(np.concatenate([idx, idx + 1]))
        rows = rows[(rows > 0) & (rows < self.batch_size)]
        same = np.ones(rows.size, dtype=np.bool_)
        for table in (self.w_amp, self.w_freq, self.w_phase):
            same &= (table[rows] == table[rows - 1]).reshape(rows.size, table[0].size).all(axis=1)
        self.w_shared[rows] = same
        self.q[idx] = 0.0  # Q^- = 0 before t = 0 (E1)
        self.switches[idx] = 0
        self.steps[idx] = 0

    def step(self, u, active=None):
        """Apply inputs u (B, N) over one control period; ``active`` masks copies (default all)."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        if u.shape != self.q.shape:
            raise ValueError(f"u must have shape {self.q.shape}, got {u.shape}")
        kernel, how = self.kernel_choice(batch_step, batch_step_parallel)
        active = self._all if active is None else np.ascontiguousarray(active, dtype=np.bool_)
        if active.shape != self.steps.shape:
            raise ValueError(f"active must have shape {self.steps.shape}, got {active.shape}")
        if self._step_args is None:
            self._step_args = KernelArgs((), self.plant_args, (), self.lanes)
        kernel(u, active, self._step_args, how, 0, self.batch_size)

    def kernel_choice(self, serial, parallel):
        """(kernel, how): the multi-threaded variant and its number of chunks for
        B >= PARALLEL_MIN_BATCH, else the serial one and None (it takes the batch's own scratch)."""
        if self.batch_size >= PARALLEL_MIN_BATCH:
            return parallel, 4 * get_num_threads()
        return serial, None

    def diverged(self) -> np.ndarray:
        """(B,) True where a state is non-finite or beyond ``scenario.state_bound``."""
        return batch_diverged(self.x, self.scenario.state_bound)

    def disturbance(self) -> np.ndarray:
        """w(t) at each copy's current time, shape (B, N, 2)."""
        t = self.t[:, None, None, None]
        return np.sum(self.w_amp * np.sin(self.w_freq * t + self.w_phase), axis=-1)


def open_loop(scenario: Scenario, horizon: float | None = None, rng=None):
    """Simulate one copy with zero input; returns (t, y) with t of shape (T+1,), y (T+1, N)."""
    sys = BatchedSystem(scenario, 1)
    sys.reset([np.random.default_rng(rng)] if scenario.is_random else None)
    n_steps = int(round((horizon or scenario.horizon) / scenario.dt))
    ys = np.empty((n_steps + 1, scenario.n_agents))
    ys[0] = sys.y[0]
    u = np.zeros((1, scenario.n_agents))
    for k in range(n_steps):
        sys.step(u)
        ys[k + 1] = sys.y[0]
    return np.arange(n_steps + 1) * scenario.dt, ys
