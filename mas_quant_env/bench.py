"""Benchmarks: ``python -m mas_quant_env.bench [--only SECTION ...] [--json out.json]``.

Sections (each figure the median over ``--repeats`` timing windows, with min and max):

``parallel``   ParallelEnv ``step`` (random actions, pre-sampled), N = 4 default settings and
               N = 16, 64, 256 on sparse random graphs (mean in-degree 2): env-steps/s.
``vec``        The batched SB3 VecEnv at B = 1, 64, 1024, 4096 (N = 4): agent-steps/s.
``core``       :class:`~mas_quant_env.core.BatchedSystem` alone at the same sizes, with 1 and 2
               (the default) RK4 substeps per control period.
``breakdown``  Where the VecEnv's time goes at B = 4096: the step with the disturbance, the
               quantizer or the second RK4 substep removed, on 1 thread and on all threads.
``controller`` The K-filter controller in the loop (practical tuning, as a policy on the VecEnv
               with ``u_max=None``), B = 1 and 1024; and the Section 4 faithful reproduction
               (tau = 6 and 10, 30 s each) wall time.
``sb3``        SB3 PPO training fps on the VecEnv against PPO on Gymnasium's Pendulum-v1 with
               DummyVecEnv(8), same hyperparameters, one torch thread.
``scaling``    Time per step as N grows (4 ... 1024 agents, mean in-degree 2), for the VecEnv
               step and for the controller; fitted exponent of time ~ (N + E)^p.
``memory``     Peak resident memory of a process that builds and steps the VecEnv at B = 4096.
``limit``      The VecEnv at B = 4096 (N = 4) against a model of the step's limit: the
               fraction of the agent-steps/s that the step's operation count allows on the cores
               used, with the code as first written (scalar, libm), vectorized, and for the
               arithmetic alone (:data:`LIMIT_MODEL`).
``parts``      Where a step's time goes: the ParallelEnv step at N = 4 against its kernel call,
               the building of the API's five dicts and the conversion of the actions; the
               VecEnv step at B = 4096 against its kernel call; one evaluation of the
               controller's right-hand side (the faithful loop's unit of work), in us.
``compare``    Same-run comparisons, if installed (``pip install mas_quant_env[bench]``): MPE2
               ``simple_spread`` (``simple_spread_v4`` from mpe2 1.2, ``_v3`` before; N = 3,
               continuous actions) and VMAS ``simple_spread`` on CPU at B = 1, 64, 1024, 4096,
               each row with the package's version. Ratios are printed: machines are shared
               and noisy.

Random actions are drawn before timing (``Box.sample()`` costs more than a step here);
numba compilation happens in an untimed warm-up.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ._argparse import OneLineParser, plain
from .extras import MissingExtra, check_extras
from .files import write_json

BATCHES = (1, 64, 1024, 4096)
#: MPE2's simple_spread modules, newest first (mpe2 1.2 renamed v3 to v4)
SIMPLE_SPREAD_MODULES = ("simple_spread_v4", "simple_spread_v3")
#: distributions whose versions the output records (None: not installed)
RECORDED_PACKAGES = ("numpy", "numba", "gymnasium", "pettingzoo", "torch", "stable-baselines3",
                     "mpe2", "vmas")


def package_version(dist: str):
    """Installed version of distribution ``dist``, or None; imports nothing."""
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def simple_spread_module():
    """MPE2's simple_spread module, whichever of :data:`SIMPLE_SPREAD_MODULES` exists.

    Returns
    -------
    (module, str) or (None, None)
        The module and its name; (None, None) if mpe2 is not installed.

    Raises
    ------
    ImportError
        If mpe2 is installed but has none of those modules (a renamed release).
    """
    try:
        importlib.import_module("mpe2")
    except ImportError:
        return None, None
    for name in SIMPLE_SPREAD_MODULES:
        try:
            return importlib.import_module(f"mpe2.{name}"), name
        except ModuleNotFoundError as e:
            if e.name != f"mpe2.{name}":
                raise  # the module exists but one of its own imports failed
    raise ImportError(f"mpe2 {package_version('mpe2')} has none of {list(SIMPLE_SPREAD_MODULES)}; "
                      "add its simple_spread module name to mas_quant_env.bench.SIMPLE_SPREAD_MODULES")


def _stats(samples):
    a = np.asarray(samples, dtype=float)
    return {"median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def _rate(run, units, repeats):
    """Run ``run()`` once untimed, then ``repeats`` times; return stats of units/s."""
    run()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        rates.append(units / (time.perf_counter() - t0))
    return _stats(rates)


def _sparse_graph(n):
    from .topology import Graph

    return Graph.paper() if n == 4 else Graph.random(n, 0, mean_in_degree=min(2.0, n - 1))


def _steps_for(agent_steps, b, n, minimum=20):
    return max(minimum, int(agent_steps // (b * n)))


# ---------------------------------------------------------------------- sections
def bench_parallel(repeats, sizes=(4, 16, 64, 256), steps=2000):
    from .consensus_tracking_v0 import parallel_env

    rows = []
    for n in sizes:
        env = parallel_env(graph=_sparse_graph(n), max_cycles=10**9)
        env.reset(seed=0)
        acts = np.random.default_rng(0).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
        dicts = [dict(zip(env.possible_agents, a)) for a in acts]

        def run():
            for d in dicts:
                env.step(d)

        r = _rate(run, steps, repeats)
        rows.append({"bench": "parallel", "N": n, "env_steps_per_s": r,
                     "us_per_step": 1e6 / r["median"]})
    return rows


def _vec(b, n=4, **kw):
    from .vec_env import ConsensusVecEnv

    env = ConsensusVecEnv(batch_size=b, graph=_sparse_graph(n), **kw)
    env.seed(0)
    env.reset()
    return env


def _vec_rate(env, agent_steps, repeats):
    """agent-steps/s of ``env.step`` with 16 pre-sampled random action rows, cycled."""
    steps = _steps_for(agent_steps, env.batch_size, env.n_agents)
    acts = np.random.default_rng(0).uniform(-1, 1, (16, env.num_envs, 1)).astype(np.float32)

    def run():
        for k in range(steps):
            env.step(acts[k % 16])

    return _rate(run, steps * env.num_envs, repeats)


def bench_vec(repeats, batches=BATCHES, agent_steps=4e5):
    return [{"bench": "vec", "B": b, "N": 4,
             "agent_steps_per_s": _vec_rate(_vec(b), agent_steps, repeats)} for b in batches]


def bench_core(repeats, batches=BATCHES, agent_steps=4e5, substeps=(1, 2)):
    from .core import BatchedSystem
    from .scenario import Scenario

    rows = []
    for sub in substeps:
        for b in batches:
            sysm = BatchedSystem(Scenario(substeps=sub), b)
            sysm.reset()
            steps = _steps_for(agent_steps, b, 4)
            u = np.random.default_rng(0).uniform(-10, 10, (16, b, 4))

            def run():
                for k in range(steps):
                    sysm.step(u[k % 16])

            r = _rate(run, steps * b * 4, repeats)
            rows.append({"bench": "core", "B": b, "N": 4, "substeps": sub, "agent_steps_per_s": r,
                         "us_per_step": 1e6 * b * 4 / r["median"]})
    return rows


def bench_breakdown(repeats, b=4096, agent_steps=4e5):
    """Where the VecEnv's time goes at B = 4096: the step with one part of the model removed at
    a time (no disturbance, no quantizer, one RK4 substep), single- and multi-threaded."""
    from numba import get_num_threads, set_num_threads

    from .disturbance import Disturbance
    from .quantizer import QuantizerSpec

    variants = {"default": {}, "no disturbance": {"disturbance": Disturbance("none")},
                "no quantizer": {"quantizer": QuantizerSpec("none")},
                "neither": {"disturbance": Disturbance("none"), "quantizer": QuantizerSpec("none")},
                "1 RK4 substep": {"substeps": 1}}
    rows, threads = [], get_num_threads()
    for n_threads in sorted({1, threads}):
        set_num_threads(n_threads)
        try:
            for name, kw in variants.items():
                env = _vec(b, **kw)
                r = _vec_rate(env, agent_steps, repeats)
                rows.append({"bench": "breakdown", "B": b, "threads": n_threads, "variant": name,
                             "us_per_step": 1e6 * env.num_envs / r["median"],
                             "agent_steps_per_s": r})
        finally:
            set_num_threads(threads)
    return rows


def _controller_loop(b, n=4, steps=200):
    from .controller import KFilterBackstepping

    env = _vec(b, n, u_max=None, max_cycles=10**9)
    ctrl = KFilterBackstepping.practical(env.scenario)
    ctrl.reset(b)

    def run():
        for _ in range(steps):
            u = ctrl.act(env)
            env.step(u.reshape(-1, 1))

    return run, steps * b * n


def bench_controller(repeats, batches=(1, 1024), agent_steps=2e5):
    from .closed_loop import simulate
    from .controller import KFilterBackstepping
    from .scenario import Scenario

    rows = []
    for b in batches:
        run, units = _controller_loop(b, steps=_steps_for(agent_steps, b, 4))
        rows.append({"bench": "controller", "mode": "policy on VecEnv (practical tuning)", "B": b,
                     "N": 4, "agent_steps_per_s": _rate(run, units, repeats)})
    sc = Scenario.paper()
    simulate(sc, KFilterBackstepping.paper(sc, tau=6.0), horizon=0.01)  # compile
    walls = []
    for _ in range(max(1, repeats // 2)):
        t0 = time.perf_counter()
        for tau in (6.0, 10.0):
            simulate(sc, KFilterBackstepping.paper(sc, tau=tau), horizon=30.0)
        walls.append(time.perf_counter() - t0)
    rows.append({"bench": "controller", "mode": "Section 4 faithful, tau=6 and tau=10, 30 s each",
                 "wall_s": _stats(walls)})
    return rows


def _ppo_fps(env, total, threads=1):
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(threads)
    model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu",
                verbose=0)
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
    r = _vec_rate(_vec(b), agent_steps, repeats)
    row = {"bench": "limit", "B": b, "N": 4, "cores": cores, "agent_steps_per_s": r,
           "ns_per_agent_step_per_core": 1e9 * cores / r["median"]}
    for name, per_core in LIMIT_MODEL.items():
        row[f"fraction of {name}"] = r["median"] / (per_core * cores)
    return [row]


def _us(run, calls, repeats):
    """Median us per call of ``run()``, which makes ``calls`` calls."""
    return 1e6 / _rate(run, calls, repeats)["median"]


def bench_parts(repeats, b=4096, steps=2000):
    """The parts of the ParallelEnv step (N = 4), of the VecEnv step (B = 4096) and one
    controller right-hand side, each timed alone (the sum need not equal the whole)."""
    from numba import njit

    from .consensus_tracking_v0 import make_infos, parallel_env
    from .controller import KFilterBackstepping
    from .controller.backstepping import controller_rhs
    from .controller.layout import controller_scratch
    from .views import as_actions

    env = parallel_env(max_cycles=10**9)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, 4, 1)).astype(np.float32)
    dicts = [dict(zip(env.possible_agents, a)) for a in acts]
    batch, agents = env._batch, env.agents
    obs, reward, err, z1, q, switches = env._copy_rows()
    a64 = [as_actions(list(d.values()), (1, 4)) for d in dicts]

    def step():
        for d in dicts:
            env.step(d)

    def kernel():
        for a in a64:
            batch.step(a, False)

    def build_dicts():
        for _ in range(steps):
            (dict(zip(agents, obs.copy())), dict(zip(agents, reward.tolist())), dict.fromkeys(agents, False),
             dict.fromkeys(agents, False), make_infos(agents, err, z1, q, switches, False))

    def actions():
        for d in dicts:
            as_actions(list(map(d.__getitem__, agents)), (1, 4), "actions")

    rows = [{"bench": "parts", "path": "ParallelEnv N=4", "step_us": _us(step, steps, repeats),
             "kernel_call_us": _us(kernel, steps, repeats), "five_dicts_us": _us(build_dicts, steps, repeats),
             "actions_us": _us(actions, steps, repeats)}]
    venv = _vec(b)
    vacts = np.random.default_rng(0).uniform(-1, 1, (16, venv.num_envs, 1)).astype(np.float32)
    v64 = [as_actions(x, (b, 4)) for x in vacts]
    n_vec = 30

    def vstep():
        for k in range(n_vec):
            venv.step(vacts[k % 16])

    def vkernel():
        for k in range(n_vec):
            venv._batch.step(v64[k % 16], False)

    rows.append({"bench": "parts", "path": f"VecEnv B={b} N=4", "step_us": _us(vstep, n_vec, repeats),
                 "kernel_call_us": _us(vkernel, n_vec, repeats)})
    sc = env.scenario
    ctrl = KFilterBackstepping.paper(sc, tau=10.0)
    y, qs, ref = np.array([0.1, 0.2, -0.1, 0.3]), np.array([0.5, -0.3, 0.2, 0.1]), np.zeros((4, 3))
    ref[0] = (0.1, 0.2, 0.3)
    C = ctrl.initial_state() + 0.01
    dC, info = np.zeros_like(C), np.zeros((4, 7))
    n_rhs = 20000

    @njit
    def rhs_loop(n, y, q, C, ref, ca, dC, info):
        cs = controller_scratch(y.shape[0], ca.gam.shape[1])
        for _ in range(n):
            controller_rhs(y, q, C, ref, ca, cs, dC, info)

    rhs_loop(1, y, qs, C, ref, ctrl.arrays, dC, info)  # compile
    rows.append({"bench": "parts", "path": "controller right-hand side (Section 4, N=4, tau=10)",
                 "evaluation_us": _us(lambda: rhs_loop(n_rhs, y, qs, C, ref, ctrl.arrays, dC, info), n_rhs,
                                      repeats)})
    return rows


def bench_sb3(repeats, total=32_768):
    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    ours, pend = [], []
    for _ in range(max(1, repeats // 2)):
        ours.append(_ppo_fps(_vec(2), total))  # 2 copies x 4 agents = 8 slots
        pend.append(_ppo_fps(make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=8, seed=0), total))
    o, p = _stats(ours), _stats(pend)
    return [{"bench": "sb3", "env": "ConsensusVecEnv(B=2, N=4) = 8 slots", "ppo_fps": o},
            {"bench": "sb3", "env": "Pendulum-v1 DummyVecEnv(8)", "ppo_fps": p},
            {"bench": "sb3", "ratio_ours_over_pendulum": o["median"] / p["median"]}]


def bench_scaling(repeats, sizes=(4, 16, 64, 256, 1024), b=16, steps=50):
    """VecEnv step and controller ``act`` per control step as N grows (B copies).

    The controller is timed on fixed measurements (advancing t only): its cost does not depend
    on the values, and its gains (tuned on the paper's graph) need not stabilize every graph.
    """
    from .controller import KFilterBackstepping

    rows = []
    for n in sizes:
        g = _sparse_graph(n)
        env = _vec(b, n)
        acts = np.random.default_rng(0).uniform(-1, 1, (env.num_envs, 1)).astype(np.float32)

        def run_env():
            for _ in range(steps):
                env.step(acts)

        r_env = _rate(run_env, steps, repeats)
        ctrl = KFilterBackstepping.practical(env.scenario)
        ctrl.reset(b)
        meas = env.measurements()
        clock = [0.0]

        def run_ctrl():
            for _ in range(steps):
                clock[0] += env.scenario.dt
                meas["t"] = np.full(b, clock[0])
                ctrl.act(meas)

        r_ctrl = _rate(run_ctrl, steps, repeats)
        rows.append({"bench": "scaling", "N": n, "E": g.n_edges, "B": b,
                     "env_us_per_step": 1e6 / r_env["median"],
                     "controller_us_per_step": 1e6 / r_ctrl["median"]})
    size = np.log([r["N"] + r["E"] for r in rows])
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
    return [{"bench": "memory", "B": b, "N": 4, "peak_rss_mib": peak,
             "imports_only_rss_mib": imports}]


def bench_compare(repeats, batches=BATCHES, steps=2000, agent_steps=2e4):
    """MPE2 simple_spread (N = 3, ``steps`` ParallelEnv steps per window) and VMAS
    simple_spread on CPU at each B (about ``agent_steps`` agent-steps per window); a row saying
    "not installed" for a package that is absent. Rows carry the package's version."""
    rows = []
    spread, spread_name = simple_spread_module()
    if spread is None:
        rows.append({"bench": "compare", "mpe2": "not installed"})
    else:
        env = spread.parallel_env(N=3, continuous_actions=True, max_cycles=10**9)
        env.reset(seed=0)
        dicts = [{a: env.action_space(a).sample() for a in env.agents} for _ in range(steps)]

        def run():
            for d in dicts:
                env.step(d)

        rows.append({"bench": "compare", "env": f"mpe2 {spread_name} N=3",
                     "mpe2_version": package_version("mpe2"),
                     "env_steps_per_s": _rate(run, steps, repeats)})
    try:
        import torch
        import vmas
    except ImportError:
        rows.append({"bench": "compare", "vmas": "not installed"})
    else:
        torch.set_num_threads(os.cpu_count() or 1)
        for b in batches:
            env = vmas.make_env("simple_spread", num_envs=b, device="cpu", continuous_actions=True,
                                seed=0)
            env.reset()
            acts = [torch.rand(b, 2) * 2 - 1 for _ in env.agents]
            n_steps = _steps_for(agent_steps, b, len(env.agents), minimum=10)

            def run():
                for _ in range(n_steps):
                    env.step(acts)

            rows.append({"bench": "compare", "env": "vmas simple_spread (cpu)", "B": b,
                         "N": len(env.agents), "vmas_version": package_version("vmas"),
                         "agent_steps_per_s":
                         _rate(run, n_steps * b * len(env.agents), repeats)})
    return rows


#: what each section needs beyond ``import mas_quant_env`` (the ``bench`` extra), checked first
_SB3 = ("stable_baselines3", "bench")  # the VecEnv's base class
SECTION_NEEDS = {**dict.fromkeys(("vec", "breakdown", "controller", "limit", "parts", "scaling", "memory"), (_SB3,)),
                 "sb3": (("torch", "bench"), _SB3),
                 "compare": (("mpe2", "bench"), ("vmas", "bench"), ("torch", "bench"))}

SECTIONS = {"parallel": bench_parallel, "vec": bench_vec, "core": bench_core,
            "breakdown": bench_breakdown, "controller": bench_controller, "sb3": bench_sb3, "scaling": bench_scaling,
            "memory": bench_memory, "limit": bench_limit, "parts": bench_parts, "compare": bench_compare}


# ---------------------------------------------------------------------- report
def machine_info() -> dict:
    from numba import get_num_threads

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"python": platform.python_version(), "cpu": cpu, "cpus": os.cpu_count(),
            "numba_threads": get_num_threads(),
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset"), "numpy": np.__version__,
            "load_avg_at_start": os.getloadavg()[0],
            "packages": {d: package_version(d) for d in RECORDED_PACKAGES}}


def _fmt(v):
    if isinstance(v, dict) and "median" in v:
        return f"{v['median']:,.4g} [{v['min']:,.4g}, {v['max']:,.4g}]"
    if isinstance(v, float):
        return f"{v:,.4g}"
    return str(v)


def ratios(sections: dict) -> dict:
    """Our figures over the comparison figures measured in the same run."""
    out = {}
    get = {(r["bench"], r.get("N"), r.get("B")): r for rows in sections.values() for r in rows
           if r.get("substeps", 2) == 2}
    mpe = next((r for r in sections.get("compare", []) if "mpe2" in str(r.get("env"))), None)
    par = get.get(("parallel", 4, None))
    if mpe and par:
        out["parallel_N4_over_mpe2"] = par["env_steps_per_s"]["median"] / mpe["env_steps_per_s"]["median"]
    for b in BATCHES:
        vm = next((r for r in sections.get("compare", []) if r.get("B") == b and "vmas" in str(r.get("env"))), None)
        ve = get.get(("vec", 4, b))
        if vm and ve:
            out[f"vec_B{b}_over_vmas"] = ve["agent_steps_per_s"]["median"] / vm["agent_steps_per_s"]["median"]
    return out


def main(argv=None, prog="python -m mas_quant_env.bench") -> int:
    p = OneLineParser(prog=prog, description=plain(__doc__.split("\n\n")[0]))
    p.add_argument("--only", nargs="+", choices=list(SECTIONS), default=list(SECTIONS),
                   metavar="SECTION", help=f"sections to run (default all): {', '.join(SECTIONS)}")
    p.add_argument("--repeats", type=int, default=5, help="timing windows per figure (>= 1)")
    p.add_argument("--json", help="write the results to this JSON file")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error("--repeats must be >= 1")
    if args.json is not None:  # the output path is checked before hours of timing
        target = Path(args.json)
        if target.is_dir() or not target.absolute().parent.is_dir():
            p.error(f"--json {args.json!r}: " + ("is a folder; give a file name" if target.is_dir()
                                                 else f"folder {str(target.absolute().parent)!r} does not exist"))
    for name in args.only:
        try:
            check_extras(SECTION_NEEDS.get(name, ()), f"bench section {name!r}")
        except MissingExtra as e:
            p.error(str(e))
    results = {"machine": machine_info(), "sections": {}}
    machine = dict(results["machine"])
    packages = machine.pop("packages")
    print(" ".join(f"{k}={v}" for k, v in machine.items()))
    print("packages: " + " ".join(f"{k}={v or 'not installed'}" for k, v in packages.items()))
    print("figures: median [min, max] over timing windows")
    for name in args.only:
        rows = SECTIONS[name](args.repeats)
        results["sections"][name] = rows
        for r in rows:
            print("  ".join(f"{k}={_fmt(v)}" for k, v in r.items()))
        sys.stdout.flush()
    results["ratios"] = ratios(results["sections"])
    for k, v in results["ratios"].items():
        print(f"ratio {k} = {v:.2f}")
    if args.json:
        write_json(args.json, results)  # never a half-written file
    return 0


if __name__ == "__main__":
    sys.exit(main())
