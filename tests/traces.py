"""Recorded rollouts of the v0 environments, to prove that refactors and speed work change nothing.

``python tests/traces.py`` rewrites ``tests/data/traces_v0.json`` from the code it imports (run
it only from a commit whose behaviour is the reference): the SHA-256 digest, dtype and shape of
every array each rollout hands out. ``tests/test_traces.py`` replays the same rollouts and
compares the digests, so any change of any bit fails.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from mas_quant_env.quantizer import QuantizerSpec

PATH = Path(__file__).parent / "data" / "traces_v0.json"

#: name -> (view, constructor keywords, batch size, steps, action scale)
CASES = {
    "parallel_default": ("parallel", {}, 1, 300, 1.2),
    "parallel_state_history_random": (
        "parallel",
        dict(observation="state", history=3, theta_spread=0.3, y0_spread=0.2, max_cycles=40),
        1,
        90,
        1.5,
    ),
    "parallel_raw_diverging": ("parallel", dict(u_max=None, max_cycles=50), 1, 50, 1e4),
    "vec_random": (
        "vec",
        dict(observation="state", history=2, theta_spread=0.2, y0_spread=0.1, max_cycles=15),
        3,
        40,
        1.5,
    ),
    "vec_threaded": ("vec", dict(max_cycles=12, theta_spread=0.2), 256, 30, 1.5),
    # added before the speed work of 0.5.0: v1 tasks (both model families, random
    # disturbances, a cyclic graph, 16 agents), the other quantizers, action_repeat > 1 with
    # recorded periods, and the VecEnv's episode-end flags
    **{
        f"vec_v1_{task}": ("vec_v1", dict(task=task, max_cycles=9), 256, 20, 2.0)
        for task in ("paper", "mixed", "large", "coarse", "uncertain", "cyclic")
    },
    "vec_v1_diverging": ("vec_v1", dict(state_bound=3.0, max_cycles=30, theta_spread=0.2, y0_spread=1.0), 256, 25, 1.5),
    **{
        f"vec_quantizer_{kind}": ("vec", dict(quantizer=QuantizerSpec(kind), max_cycles=8, y0_spread=0.3), 300, 18, 1.5)
        for kind in ("none", "uniform", "logarithmic")
    },
    "vec_serial_small": ("vec_v1", dict(task="uncertain", max_cycles=7, history=3), 5, 20, 1.5),
    "parallel_v1_mixed": ("parallel_v1", dict(task="mixed", max_cycles=30), 1, 70, 1.5),
}


def rollout(view: str, kwargs: dict, batch: int, steps: int, scale: float) -> dict:
    """Random-action rollout (seeded), returning every array the view hands out."""
    rng = np.random.default_rng(123)
    out = {"obs": [], "reward": [], "done": [], "info": []}
    if view.startswith("parallel"):
        from mas_quant_env import consensus_tracking_v0, consensus_tracking_v1

        module = consensus_tracking_v1 if view.endswith("_v1") else consensus_tracking_v0
        env = module.parallel_env(**kwargs)
        obs, _ = env.reset(seed=7)
        out["obs"].append(np.stack(list(obs.values())))
        for _ in range(steps):
            if not env.agents:
                obs, _ = env.reset()
                out["obs"].append(np.stack(list(obs.values())))
            acts = {a: (rng.uniform(-1, 1, 1) * scale).astype(np.float32) for a in env.agents}
            obs, rew, term, trunc, info = env.step(acts)
            out["obs"].append(np.stack(list(obs.values())))
            out["reward"].append(np.array(list(rew.values())))
            out["done"].append(np.array([[term[a], trunc[a]] for a in obs]))
            out["info"].append(
                np.array(
                    [
                        [
                            info[a][k]
                            for k in ("tracking_error", "consensus_error", "quantized_input", "switches", "diverged")
                        ]
                        for a in obs
                    ],
                    dtype=float,
                )
            )
            out["state"] = out.get("state", []) + [env.state()]
    else:
        from mas_quant_env import consensus_tracking_v1
        from mas_quant_env.vec_env import ConsensusVecEnv

        v1 = view.endswith("_v1")
        env = consensus_tracking_v1.vec_env(batch, **kwargs) if v1 else ConsensusVecEnv(batch, **kwargs)
        if v1:
            env.record_periods(True)
            out["periods"] = []
        env.seed(7)
        out["obs"].append(env.reset())
        for _ in range(steps):
            a = (rng.uniform(-1, 1, (env.num_envs, 1)) * scale).astype(np.float32)
            obs, rew, done, infos = env.step(a)
            out["obs"].append(obs)
            out["reward"].append(rew)
            out["done"].append(done)
            term = [i["terminal_observation"] for i in infos if "terminal_observation" in i]
            out["info"].append(np.stack(term) if term else np.zeros((0, obs.shape[1]), np.float32))
            if v1:
                flags = [(k, i["TimeLimit.truncated"], i["diverged"]) for k, i in enumerate(infos) if i]
                out["flags"] = out.get("flags", []) + [np.array(flags, dtype=np.int64).reshape(-1, 3)]
                metrics = env.step_metrics()
                out["metrics"] = out.get("metrics", []) + [
                    np.stack([metrics[k].astype(float) for k in sorted(metrics)])
                ]
                periods = env.period_metrics()
                out["periods"].append(np.stack([periods["y"], periods["q"]]))
        out["state"] = [env.state()]
    return {k: np.concatenate([np.ravel(v) for v in vals]) for k, vals in out.items()}


def digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return f"{a.dtype.str}{list(a.shape)}:{hashlib.sha256(a.tobytes()).hexdigest()}"


def record(case: str) -> dict:
    return {k: digest(v) for k, v in rollout(*CASES[case]).items()}


if __name__ == "__main__":
    PATH.parent.mkdir(exist_ok=True)
    PATH.write_text(json.dumps({name: record(name) for name in CASES}, indent=1) + "\n")
    print(f"wrote {PATH}")
