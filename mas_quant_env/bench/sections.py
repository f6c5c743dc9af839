"""The benchmark sections: one function per section, ``bench_<name>(repeats, ...) -> rows``.

Each row is a dict with ``"bench"`` (the section) and its figures; :data:`SECTIONS` maps the
names of ``--only`` to the functions, :data:`SECTION_NEEDS` to the extras they need.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

from .compare import bench_compare
from .timing import BATCHES, parallel_run, rate, sparse_graph, stats, steps_for, us_per_call, vec, vec_rate


def bench_parallel(repeats, sizes=(4, 16, 64, 256), steps=2000):
    rows = []
    for n in sizes:
        r = rate(parallel_run(n, steps), steps, repeats)
        rows.append({"bench": "parallel", "N": n, "env_steps_per_s": r, "us_per_step": 1e6 / r["median"]})
    return rows


def bench_vec(repeats, batches=BATCHES, agent_steps=4e5):
    return [
        {"bench": "vec", "B": b, "N": 4, "agent_steps_per_s": vec_rate(vec(b), agent_steps, repeats)} for b in batches
    ]


def bench_core(repeats, batches=BATCHES, agent_steps=4e5, substeps=(1, 2)):
    from ..core import BatchedSystem
    from ..scenario import Scenario

    rows = []
    for sub in substeps:
        for b in batches:
            sysm = BatchedSystem(Scenario(substeps=sub), b)
            sysm.reset()
            steps = steps_for(agent_steps, b, 4)
            u = np.random.default_rng(0).uniform(-10, 10, (16, b, 4))

            def run():
                for k in range(steps):
                    sysm.step(u[k % 16])

            r = rate(run, steps * b * 4, repeats)
            rows.append(
                {
                    "bench": "core",
                    "B": b,
                    "N": 4,
                    "substeps": sub,
                    "agent_steps_per_s": r,
                    "us_per_step": 1e6 * b * 4 / r["median"],
                }
            )
    return rows


def bench_breakdown(repeats, b=4096, agent_steps=4e5):
    """Where the VecEnv's time goes at B = 4096: the step with one part of the model removed at
    a time (no disturbance, no quantizer, one RK4 substep), single- and multi-threaded."""
    from numba import get_num_threads, set_num_threads

    from ..disturbance import Disturbance
    from ..quantizer import QuantizerSpec

    variants = {
        "default": {},
        "no disturbance": {"disturbance": Disturbance("none")},
        "no quantizer": {"quantizer": QuantizerSpec("none")},
        "neither": {"disturbance": Disturbance("none"), "quantizer": QuantizerSpec("none")},
        "1 RK4 substep": {"substeps": 1},
    }
    rows, threads = [], get_num_threads()
    for n_threads in sorted({1, threads}):
        set_num_threads(n_threads)
        try:
            for name, kw in variants.items():
                env = vec(b, **kw)
                r = vec_rate(env, agent_steps, repeats)
                rows.append(
                    {
                        "bench": "breakdown",
                        "B": b,
                        "threads": n_threads,
                        "variant": name,
                        "us_per_step": 1e6 * env.num_envs / r["median"],
                        "agent_steps_per_s": r,
                    }
                )
        finally:
            set_num_threads(threads)
    return rows


def _controller_loop(b, n=4, steps=200):
    from ..controller import KFilterBackstepping

    env = vec(b, n, u_max=None, max_cycles=10**9)
    ctrl = KFilterBackstepping.practical(env.scenario)
    ctrl.reset(b)

    def run():
        for _ in range(steps):
            u = ctrl.act(env)
            env.step(u.reshape(-1, 1))

    return run, steps * b * n


def bench_controller(repeats, batches=(1, 1024), agent_steps=2e5):
    from ..closed_loop import simulate
    from ..controller import KFilterBackstepping
    from ..scenario import Scenario

    rows = []
    for b in batches:
        run, units = _controller_loop(b, steps=steps_for(agent_steps, b, 4))
        rows.append(
            {
                "bench": "controller",
                "mode": "policy on VecEnv (practical tuning)",
                "B": b,
                "N": 4,
                "agent_steps_per_s": rate(run, units, repeats),
            }
        )
    sc = Scenario.paper()
    simulate(sc, KFilterBackstepping.paper(sc, tau=6.0), horizon=0.01)  # compile
    walls = []
    for _ in range(max(1, repeats // 2)):
        t0 = time.perf_counter()
        for tau in (6.0, 10.0):
            simulate(sc, KFilterBackstepping.paper(sc, tau=tau), horizon=30.0)
        walls.append(time.perf_counter() - t0)
    rows.append(
        {"bench": "controller", "mode": "Section 4 faithful, tau=6 and tau=10, 30 s each", "wall_s": stats(walls)}
    )
    return rows


def _ppo_fps(env, total, threads=1):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    torch.set_num_threads(threads)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu", verbose=0)
    # a logger that writes nothing, as verbose=0's default does, but without the empty
    # SB3-<date> folder that learn() otherwise makes in the system temp folder
    model.set_logger(Logger(folder=None, output_formats=[]))
    model.learn(total_timesteps=env.num_envs * 256)  # warm-up: first rollout and update
    t0 = time.perf_counter()
    model.learn(total_timesteps=total, reset_num_timesteps=False)
    return total / (time.perf_counter() - t0)


#: the operation count of the default step in 0.5.0 (``step.py``, ``core.py``, ``quantizer.py``,
#: ``models.py``, ``observation.py`` as they were then): about 195 flops per agent-step (RK4 2
#: substeps x 4 stages 133, disturbance 36, observation and reward 18, quantizer 7), 57 other
#: floating-point operations and 3 transcendentals (sin, cos, log). With the rates measured on a
#: 2-vCPU Intel Xeon (AVX-512) per core (7.4 GFLOP/s scalar, 32 vectorized; libm sin 8.5 ns,
#: cos 10.8 ns, log 3.8 ns, SIMD log 0.9 ns) that gives, per core, the agent-steps/s below.
LIMIT_MODEL = {"as written (scalar, libm)": 17.5e6, "vectorized": 36.5e6, "arithmetic alone": 127.5e6}


def bench_limit(repeats, b=4096, agent_steps=2e6):
    """Achieved fraction of :data:`LIMIT_MODEL` by the VecEnv at B = 4096, on the cores used."""
    from numba import get_num_threads

    cores = min(get_num_threads(), os.cpu_count() or 1)
    r = vec_rate(vec(b), agent_steps, repeats)
    row = {
        "bench": "limit",
        "B": b,
        "N": 4,
        "cores": cores,
        "agent_steps_per_s": r,
        "ns_per_agent_step_per_core": 1e9 * cores / r["median"],
    }
    for name, per_core in LIMIT_MODEL.items():
        row[f"fraction of {name}"] = r["median"] / (per_core * cores)
    return [row]


def bench_parts(repeats, b=4096, steps=2000):
    """The parts of the ParallelEnv step (N = 4), of the VecEnv step (B = 4096) and one
    controller right-hand side, each timed alone (the sum need not equal the whole)."""
    from .._compile import njit
    from ..consensus_tracking_v0 import parallel_env
    from ..controller import KFilterBackstepping
    from ..controller.backstepping import controller_rhs
    from ..controller.layout import controller_scratch
    from ..views import as_actions

    env = parallel_env(max_cycles=10**9)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, 4, 1)).astype(np.float32)
    dicts = [dict(zip(env.possible_agents, a)) for a in acts]
    batch = env._batch
    a64 = [env._action_row(d) for d in dicts]

    def step():
        for d in dicts:
            env.step(d)

    def kernel():
        for a in a64:
            batch.step(a, False)

    def build_dicts():
        for _ in range(steps):
            env._results(False, False)

    def actions():
        for d in dicts:
            env._action_row(d)

    rows = [
        {
            "bench": "parts",
            "path": "ParallelEnv N=4",
            "step_us": us_per_call(step, steps, repeats),
            "kernel_call_us": us_per_call(kernel, steps, repeats),
            "five_dicts_us": us_per_call(build_dicts, steps, repeats),
            "actions_us": us_per_call(actions, steps, repeats),
        }
    ]
    venv = vec(b)
    vacts = np.random.default_rng(0).uniform(-1, 1, (16, venv.num_envs, 1)).astype(np.float32)
    v64 = [as_actions(x, (b, 4)) for x in vacts]
    n_vec = 30

    def vstep():
        for k in range(n_vec):
            venv.step(vacts[k % 16])

    def vkernel():
        for k in range(n_vec):
            venv._batch.step(v64[k % 16], False)

    rows.append(
        {
            "bench": "parts",
            "path": f"VecEnv B={b} N=4",
            "step_us": us_per_call(vstep, n_vec, repeats),
            "kernel_call_us": us_per_call(vkernel, n_vec, repeats),
        }
    )
    sc = env.scenario
    ctrl = KFilterBackstepping.paper(sc, tau=10.0)
    y, qs, ref = np.array([0.1, 0.2, -0.1, 0.3]), np.array([0.5, -0.3, 0.2, 0.1]), np.zeros((4, 3))
    ref[0] = (0.1, 0.2, 0.3)
    C = ctrl.initial_state() + 0.01
    dC, info = np.zeros_like(C), np.zeros((4, 7))
    n_rhs = 20000

    @njit(borrow=True)  # in a borrowing loop, as the policy kernel runs it
    def rhs_loop(n, y, q, C, ref, ca, cs, dC, info):
        for _ in range(n):
            controller_rhs(y, q, C, ref, ca, cs, dC, info)

    cs = controller_scratch(y.shape[0], ctrl.arrays.gam.shape[1])
    rhs_loop(1, y, qs, C, ref, ctrl.arrays, cs, dC, info)  # compile
    rows.append(
        {
            "bench": "parts",
            "path": "controller right-hand side (Section 4, N=4, tau=10)",
            "evaluation_us": us_per_call(
                lambda: rhs_loop(n_rhs, y, qs, C, ref, ctrl.arrays, cs, dC, info), n_rhs, repeats
            ),
        }
    )
    return rows


def bench_sb3(repeats, total=32_768):
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    ours, pend = [], []
    for _ in range(max(1, repeats // 2)):
        ours.append(_ppo_fps(vec(2), total))  # 2 copies x 4 agents = 8 slots
        pend.append(_ppo_fps(make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=8, seed=0), total))
    o, p = stats(ours), stats(pend)
    return [
        {"bench": "sb3", "env": "ConsensusVecEnv(B=2, N=4) = 8 slots", "ppo_fps": o},
        {"bench": "sb3", "env": "Pendulum-v1 DummyVecEnv(8)", "ppo_fps": p},
        {"bench": "sb3", "ratio_ours_over_pendulum": o["median"] / p["median"]},
    ]


def bench_scaling(repeats, sizes=(4, 16, 64, 256, 1024), b=16, steps=50):
    """VecEnv step and controller ``act`` per control step as N grows (B copies).

    The controller is timed on fixed measurements (advancing t only): its cost does not depend
    on the values, and its gains (tuned on the paper's graph) need not stabilize every graph.
    """
    from ..controller import KFilterBackstepping

    rows = []
    for n in sizes:
        g = sparse_graph(n)
        env = vec(b, n)
        acts = np.random.default_rng(0).uniform(-1, 1, (env.num_envs, 1)).astype(np.float32)

        def run_env():
            for _ in range(steps):
                env.step(acts)

        r_env = rate(run_env, steps, repeats)
        ctrl = KFilterBackstepping.practical(env.scenario)
        ctrl.reset(b)
        meas = env.measurements()
        clock = [0.0]

        def run_ctrl():
            for _ in range(steps):
                clock[0] += env.scenario.dt
                meas["t"] = np.full(b, clock[0])
                ctrl.act(meas)

        r_ctrl = rate(run_ctrl, steps, repeats)
        rows.append(
            {
                "bench": "scaling",
                "N": n,
                "E": g.n_edges,
                "B": b,
                "env_us_per_step": 1e6 / r_env["median"],
                "controller_us_per_step": 1e6 / r_ctrl["median"],
            }
        )
    size = np.log([float(r["N"]) + float(r["E"]) for r in rows])
    fit = {"bench": "scaling"}
    for key in ("env_us_per_step", "controller_us_per_step"):
        t = np.log([r[key] for r in rows])
        # exponent p of time ~ (N + E)^p; N = 4 is dominated by fixed per-call costs
        fit["fitted_exponent_" + key] = float(np.polyfit(size[1:], t[1:], 1)[0])
    return rows + [fit]


def bench_memory(repeats, b=4096, steps=200):
    code = (
        "import resource, numpy as np\n"
        "from mas_quant_env.vec_env import ConsensusVecEnv\n"
        f"env = ConsensusVecEnv(batch_size={b}); env.seed(0); env.reset()\n"
        "a = np.zeros((env.num_envs, 1), np.float32)\n"
        f"for _ in range({steps}): env.step(a)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
    )
    base = "import resource, numpy, gymnasium, stable_baselines3; print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    peak = int(subprocess.check_output([sys.executable, "-c", code]).split()[-1]) / 1024
    imports = int(subprocess.check_output([sys.executable, "-c", base]).split()[-1]) / 1024
    return [{"bench": "memory", "B": b, "N": 4, "peak_rss_mib": peak, "imports_only_rss_mib": imports}]


#: what each section needs beyond ``import mas_quant_env`` (the ``bench`` extra), checked first
#: the training run of ``baselines/configs/ppo_v1.toml`` (tests/test_bench.py checks that they agree)
PPO_V1: dict[str, Any] = {
    "n_copies": 128,
    "threads": 1,
    "env": {"max_cycles": 200, "u_max": 10.0, "observation": "state"},
    "scenario": {"theta_spread": 0.2, "y0_spread": 0.1},
    "algo_kwargs": {
        "learning_rate": 3e-4,
        "n_steps": 128,
        "batch_size": 8192,
        "n_epochs": 10,
        "gamma": 0.99,
        "gae_lambda": 0.98,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "use_sde": False,
        "policy_kwargs": {"net_arch": [64, 64], "log_std_init": -1.5},
    },
}


def _matmul_flops(threads: int, rows: int = 8192, width: int = 64, repeats: int = 50) -> float:
    """float32 multiply-add throughput of torch on this CPU (FLOP/s) for the MLP's layer shape."""
    import torch

    torch.set_num_threads(threads)
    a, w = torch.randn(rows, width), torch.randn(width, width)
    for _ in range(5):
        a @ w
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ w
    return 2.0 * rows * width * width * repeats / (time.perf_counter() - t0)


def bench_train(repeats, config=None, rollouts=2):
    """Where a training run's time goes, in Isaac Lab's format: agent-steps/s of the environment
    alone (the training VecEnv of ``ppo_v1``, actions at random), of the environment with the
    policy's inference (SB3's forward pass of rollout collection), and of the whole PPO loop
    (rollouts and updates, as ``mas-quant-env train --config ppo_v1`` trains); and the learner's
    compute floor: the MLP's floating-point operations per agent-step (one forward pass in the
    rollout, forward and backward, about 3 forward passes, per epoch of the update) over torch's
    measured matmul rate for the layer's shape on the threads of the config."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from ..options import TASK_DEFAULTS
    from ..scenario import Scenario
    from ..vec_env import ConsensusVecEnv

    cfg: dict[str, Any] = PPO_V1 if config is None else config
    kw = cfg["algo_kwargs"]
    torch.set_num_threads(cfg["threads"])
    venv = ConsensusVecEnv(
        cfg["n_copies"], scenario=Scenario(**cfg["scenario"]), **{**TASK_DEFAULTS["v1"], **cfg["env"]}
    )
    venv.seed(0)
    slots, n_steps = venv.num_envs, kw["n_steps"]
    steps = n_steps * rollouts
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, slots, 1)).astype(np.float32)
    obs: list = [venv.reset()]

    def env_only():
        for a in acts:
            obs[0] = venv.step(a)[0]

    env_rate = rate(env_only, steps * slots, repeats)
    env = VecNormalize(VecMonitor(venv), norm_obs=True, norm_reward=True)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0, **kw)
    model.set_logger(Logger(folder=None, output_formats=[]))  # writes nothing

    def with_inference():
        o = env.reset()
        for _ in range(steps):
            with torch.no_grad():
                a, _, _ = model.policy(torch.as_tensor(o))
            o = env.step(np.clip(a.numpy(), -1, 1))[0]

    infer_rate = rate(with_inference, steps * slots, repeats)
    model.learn(total_timesteps=n_steps * slots)  # warm-up: the first rollout and update
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps * slots, reset_num_timesteps=False)
        walls.append(steps * slots / (time.perf_counter() - t0))
    loop_rate = stats(walls)
    d, widths = obs[0].shape[1], kw["policy_kwargs"]["net_arch"]
    layers = list(zip([d, *widths], [*widths, 1]))
    forward = 2.0 * 2 * sum(a * b for a, b in layers)  # actor and critic, 2 FLOP per multiply-add
    per_step = forward * (1 + 3 * kw["n_epochs"])
    flops = _matmul_flops(cfg["threads"])
    floor = flops / per_step
    return [
        {"bench": "train", "what": "environment only", "agent_steps_per_s": env_rate},
        {"bench": "train", "what": "environment + policy inference", "agent_steps_per_s": infer_rate},
        {"bench": "train", "what": "PPO loop (rollouts + updates)", "agent_steps_per_s": loop_rate},
        {
            "bench": "train",
            "what": "learner compute floor",
            "flop_per_agent_step": per_step,
            "matmul_gflop_per_s": flops / 1e9,
            "agent_steps_per_s_at_floor": floor,
            "ppo_loop_fraction_of_floor": loop_rate["median"] / floor,
        },
    ]


_SB3 = ("stable_baselines3", "bench")  # the VecEnv's base class

#: what a new user does first, each timed in a process of its own from before ``import
#: mas_quant_env`` to the first result: name -> (code, the extras it needs)
COLD_PATHS = {
    "ParallelEnv v1: reset + step": (
        "from mas_quant_env import consensus_tracking_v1 as m\n"
        "env = m.parallel_env(); env.reset(seed=0)\n"
        "env.step({a: env.action_space(a).sample() * 0 for a in env.agents})",
        (),
    ),
    "Gymnasium v1: make + reset + step": (
        "import gymnasium as gym, mas_quant_env\n"
        "env = gym.make('mas_quant_env/ConsensusTracking-v1'); env.reset(seed=0)\n"
        "env.step(env.action_space.sample() * 0)",
        (),
    ),
    "VecEnv B=4096: reset + step": (
        "import numpy as np\nfrom mas_quant_env.vec_env import ConsensusVecEnv\n"
        "env = ConsensusVecEnv(4096); env.reset()\n"
        "env.step(np.zeros((env.num_envs, 1), np.float32))",
        (_SB3,),
    ),
    "simulate (K-filter, 0.1 s)": (
        "from mas_quant_env import KFilterBackstepping, Scenario, simulate\n"
        "sc = Scenario.paper(); simulate(sc, KFilterBackstepping.practical(sc), horizon=0.1)",
        (),
    ),
}

_CLOCKED = "import time as _t\n_t0 = _t.perf_counter()\n{code}\nprint('\\n', _t.perf_counter() - _t0, *_work)"

#: put before a path's code in its timed span (where numba is imported anyway): counts what
#: numba compiles, a measure of the compile work that does not depend on the machine's speed
_COUNT_WORK = """import numba.core.codegen as _codegen, numba.core.event as _event
_work = [0, 0]  # LLVM IR instructions generated (before optimization), functions compiled
def _count_ir(self, module, _add=_codegen.CPUCodeLibrary.add_llvm_module):
    _work[0] += sum(1 for line in str(module).splitlines() if line.startswith("  "))
    return _add(self, module)
_codegen.CPUCodeLibrary.add_llvm_module = _count_ir
class _Compiles(_event.Listener):
    def on_start(self, event):
        _work[1] += 1
    def on_end(self, event):
        pass
_event.register("numba:compile", _Compiles())
"""


def _timed_process(code: str, env: dict, count: bool = False) -> tuple[float, float, list[int]]:
    """``python -c code`` in a new process: (seconds from before the code's first line to after
    its last, seconds of the whole process: the interpreter's start and exit included, and
    with ``count`` the LLVM IR instructions numba generated and the functions it compiled)."""
    code = (_COUNT_WORK if count else "_work = ()\n") + code
    t0 = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", _CLOCKED.format(code=code)], env=env, check=True, stdout=subprocess.PIPE, text=True
    )
    process = time.perf_counter() - t0
    last = done.stdout.splitlines()[-1].split()
    return float(last[0]), process, [int(v) for v in last[1:]]


def bench_coldstart(repeats, paths=None):
    """Seconds to the first result of each of :data:`COLD_PATHS` in a new process, from before
    ``import mas_quant_env`` to the result: with an empty numba cache (a fresh
    ``NUMBA_CACHE_DIR``, as after ``pip install``) and with a warm one (the same path run
    again); the whole process's seconds too, with the interpreter's start and its exit, where
    Python frees the objects of every module imported (numba's are many); and
    ``mas-quant-env --help``, beyond Python's own start. A path whose extra is not installed is
    a row that says so. The empty-cache run also counts what numba compiled: functions (its
    compile events, numba's own overloads included) and the LLVM IR instructions it generated
    for them before optimizing, the same on any machine for the same code and versions.
    ``paths``: name -> (code, extras), default :data:`COLD_PATHS`."""
    import tempfile

    from ..extras import MissingExtra, check_extras

    paths = COLD_PATHS if paths is None else paths
    rows = []
    base = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    python = stats([_timed_process("pass", base)[1] for _ in range(repeats)])
    for name, (code, needs) in paths.items():
        try:
            check_extras(needs, name)
        except MissingExtra as e:
            rows.append({"bench": "coldstart", "path": name, "skipped": str(e)})
            continue
        with tempfile.TemporaryDirectory() as cache:
            env = {**base, "NUMBA_CACHE_DIR": cache}
            empty, empty_process, (instructions, compiles) = _timed_process(code, env, count=True)
            warm = [_timed_process(code, env) for _ in range(repeats)]
        rows.append(
            {
                "bench": "coldstart",
                "path": name,
                "empty_cache_s": empty,
                "warm_cache_s": stats([w[0] for w in warm]),
                "empty_cache_process_s": empty_process,
                "warm_cache_process_s": stats([w[1] for w in warm]),
                "compiled_functions": compiles,
                "llvm_ir_instructions": instructions,
            }
        )
    cli = stats(
        [
            _timed_process(
                "from mas_quant_env.cli import main; import sys; sys.argv = ['mas-quant-env', "
                "'--help']\ntry: main()\nexcept SystemExit: pass",
                base,
            )[1]
            for _ in range(repeats)
        ]
    )
    rows.append(
        {
            "bench": "coldstart",
            "path": "mas-quant-env --help",
            "warm_cache_s": cli,
            "beyond_python_start_s": cli["median"] - python["median"],
        }
    )
    return rows


SECTION_NEEDS = {
    **dict.fromkeys(("vec", "breakdown", "controller", "limit", "parts", "scaling", "memory"), (_SB3,)),
    "sb3": (("torch", "bench"), _SB3),
    "train": (("torch", "bench"), _SB3),
    "compare": (("mpe2", "bench"), ("vmas", "bench"), ("torch", "bench")),
}

SECTIONS = {
    "parallel": bench_parallel,
    "vec": bench_vec,
    "core": bench_core,
    "breakdown": bench_breakdown,
    "controller": bench_controller,
    "sb3": bench_sb3,
    "scaling": bench_scaling,
    "memory": bench_memory,
    "limit": bench_limit,
    "parts": bench_parts,
    "compare": bench_compare,
    "coldstart": bench_coldstart,
    "train": bench_train,
}
