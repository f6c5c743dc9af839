"""SB3 training into a run folder, and the trained model as an evaluation policy.

:func:`train` (``mas-quant-env train``) trains one PPO / SAC / TD3 / RecurrentPPO policy
shared by all agents on the batched :class:`mas_quant_env.vec_env.ConsensusVecEnv`;
:class:`SB3Policy` loads the result for :mod:`mas_quant_baselines.evaluate`. stable-baselines3,
sb3-contrib and torch (the ``train`` extra) are imported when a function needs them.

A run folder (:class:`~.runs.RunFolder`, the layout of every trainer: ``config.toml``,
``seed.txt``, ``backend.txt`` = ``sb3``, ``versions.json``, ``tb/``, ``eval/``, and
``train_info.json`` written last) holds everything needed to reproduce and reuse the run; SB3
adds::

    model.zip            the trained SB3 model
    vecnormalize.pkl     VecNormalize statistics (when ``normalize = true``)
    learning_curve.json  evaluations during training (when ``curve_points`` > 0)
    checkpoints/         while training: the newest checkpoint (:mod:`.checkpoint`), removed at the end

Every file is written to a temporary name and renamed (:mod:`mas_quant_env.files`). An
interrupted run (killed, or stopped by Ctrl-C after its checkpoint) continues with
:func:`resume` (``mas-quant-env train --resume RUN``) and ends as the uninterrupted run would.
``model.zip`` and ``vecnormalize.pkl`` are pickles: loading a run folder executes code from
it, so only load run folders you trust.

``train_info.json`` holds:

- ``requested_agent_steps``: the config's ``total_timesteps``; ``agent_steps``: what was
  trained. SB3 trains whole rollouts (PPO, RecurrentPPO: ``n_steps`` steps of every slot;
  SAC, TD3: ``train_freq`` steps of every slot), so the budget is rounded up to a whole
  number of them (:func:`trained_budget`; ``train`` prints a line when it is);
- ``env_steps``: decisions per slot (``agent_steps / slots``), ``slots``: copies x agents;
- ``decision_period``: seconds of simulated time per decision (``dt * action_repeat``) and
  ``simulated_seconds_per_copy``: ``env_steps * decision_period``;
- ``wall_seconds`` and ``agent_steps_per_second`` (``agent_steps / wall_seconds``, the rate
  the progress bar shows), ``torch_threads``, ``cpu``, ``finished_utc``; ``resumed_from``: the
  agent-steps at which the run was resumed (empty for a run trained in one go), ``wall_seconds``
  then summing the sessions up to their last checkpoints and the last session;
- ``imitation`` (runs with ``train.imitation`` only): the DAgger warm start's expert,
  ``agent_steps`` and ``seconds`` (counted as below) and its rounds (:func:`~.imitation.dagger`);
- ``critic_warmup`` (with ``train.residual.critic_warmup`` or ``train.imitation.critic_warmup``):
  the warm-up's ``agent_steps`` (not in ``agent_steps``), ``seconds`` (in ``wall_seconds``) and
  the mean value loss of its first and last epochs (:func:`warm_up_critic`);
- ``probe``: a reload check, not a result: the deterministic actions of the trained model
  (with its VecNormalize statistics) on the first observations of 2 copies seeded
  :data:`PROBE_SEED`, recorded in the training process; a reloaded run folder must reproduce
  them exactly (:func:`probe_actions`). ``train`` leaves it out of what it prints.
"""

from __future__ import annotations

import copy
import pickle
import time
from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_path, write_json
from mas_quant_env.tasks import get_task

from . import checkpoint, imitation, mixture, residual
from .config import EvalConfig, TrainConfig
from .errors import ConfigError, require
from .metrics import METRICS, aggregate, episode_metrics
from .mixture import mixture_copies
from .policies import LearnedPolicy, analytic_policy
from .rollout import rollout
from .runs import RunFolder, cpu_name, versions
from .scenarios import build_scenario
from .threads import set_threads
from .tomlio import read_toml

ALGO_CLASSES = {
    "ppo": ("stable_baselines3", "PPO"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "recurrent_ppo": ("sb3_contrib", "RecurrentPPO"),
}
#: seed and size of the probe whose actions ``train_info.json`` records
PROBE_SEED = 12345


def algo_class(algo: str):
    """The SB3 / sb3-contrib class of an algorithm name."""
    if algo not in ALGO_CLASSES:
        raise ConfigError(f"algo must be one of {sorted(ALGO_CLASSES)}, got {algo!r}")
    mod, cls = ALGO_CLASSES[algo]
    return getattr(require(mod, "train", f"the {algo} algorithm"), cls)


def task_env(config: TrainConfig, batch_size: int, scenario, **options):
    """The env a config's policy acts in: a ConsensusVecEnv, or a ResidualVecEnv over it when
    ``config.residual`` names a base controller."""
    if config.residual:
        at = (
            options.get("action_repeat", config.options.action_repeat)
            if config.residual.get("base_at_decisions")
            else None
        )
        base = analytic_policy(config.residual["base"], config.residual.get("gains"), action_repeat=at)
        return residual.ResidualVecEnv(batch_size, base, scenario=scenario, **options)
    vec_env = require("mas_quant_env.vec_env", "train", "the batched VecEnv")
    return vec_env.ConsensusVecEnv(batch_size, scenario=scenario, **options)


def make_vec_env(config: TrainConfig, scenario=None, n_copies=None, **env_overrides):
    """The batched training VecEnv of a config (one slot per agent per copy), seeded: with
    ``config.mixture`` (and no ``scenario``) a :class:`~.mixture.MixtureVecEnv` of its tasks,
    ``n_copies`` copies of each when given."""
    kw = {**config.env_options, **env_overrides}
    try:
        if config.mixture and scenario is None:
            tasks = config.mixture["tasks"]
            scenarios = [get_task(t).scenario for t in tasks]
            copies = (
                [n_copies] * len(tasks)
                if n_copies
                else mixture_copies([sc.n_agents for sc in scenarios], config.mixture["slots"])
            )
            envs = [task_env(config, c, sc, **kw) for c, sc in zip(copies, scenarios)]
            venv = mixture.MixtureVecEnv(envs, tasks)
        else:
            sc = build_scenario(config.scenario) if scenario is None else scenario
            venv = task_env(config, n_copies or config.n_copies, sc, **kw)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"train.env {kw}: {exc}") from exc
    venv.seed(config.seed)
    return venv


def venv_decision_period(venv) -> float:
    """Simulated seconds per step of a training VecEnv (one decision): its ``decision_period``
    (``dt * action_repeat``; a ResidualVecEnv's counts its own ``action_repeat``, not that of
    the inner env, which steps every plant period)."""
    return float(venv.decision_period)


def trained_budget(model, total_timesteps: int) -> tuple[int | None, str]:
    """(agent-steps ``model.learn(total_timesteps)`` trains, how they are made up).

    SB3 checks the budget only between collections: an on-policy algorithm (PPO,
    RecurrentPPO) collects whole rollouts of ``n_steps`` steps of every slot, an off-policy
    one (SAC, TD3) ``train_freq`` steps of every slot at a time; the budget is rounded up to a
    whole number of them. (None, "") when it cannot be known in advance (``train_freq`` in
    episodes).
    """
    n_envs = int(model.n_envs)
    train_freq = getattr(model, "train_freq", None)
    if train_freq is None:  # on-policy: whole rollouts
        steps = int(model.n_steps)
        chunk = steps * n_envs
        k = -(-total_timesteps // chunk)
        return k * chunk, f"{k:,} rollout{'' if k == 1 else 's'} of {steps:,} steps x {n_envs:,} slots"
    if str(getattr(train_freq.unit, "value", train_freq.unit)) != "step":
        return None, ""
    steps = int(train_freq.frequency)
    chunk = steps * n_envs
    k = -(-total_timesteps // chunk)
    if steps == 1:
        return k * chunk, f"{k:,} environment step{'' if k == 1 else 's'} x {n_envs:,} slots"
    return k * chunk, (f"{k:,} collection{'' if k == 1 else 's'} of {steps:,} steps (train_freq) x {n_envs:,} slots")


def budget_message(total_timesteps: int, trained: int | None, how: str) -> str | None:
    """The line ``train`` prints when the budget is rounded up (None when it is not)."""
    if trained is None or trained == total_timesteps:
        return None
    return f"[train] total_timesteps={total_timesteps:,} is rounded up to {how} = {trained:,} agent-steps"


def read_run_config(run_dir) -> TrainConfig:
    """The TrainConfig saved in an SB3 run folder."""
    path = Path(run_dir) / "config.toml"
    if not path.is_file():
        raise ConfigError(f"{run_dir} is not a run folder (no config.toml)")
    return TrainConfig.from_dict(read_toml(path))


class ObsNormalizer:
    """The observation part of saved VecNormalize statistics (identity when absent)."""

    def __init__(self, obs_rms=None, clip_obs: float = 10.0, epsilon: float = 1e-8):
        self.obs_rms, self.clip_obs, self.epsilon = obs_rms, float(clip_obs), float(epsilon)

    def __call__(self, obs):
        if self.obs_rms is None:
            return obs
        return np.clip(
            (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon), -self.clip_obs, self.clip_obs
        )


def load_model(run_dir):
    """(model, ObsNormalizer) from a run folder, on CPU (the folder must be trusted: pickles)."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    cls = algo_class(cfg.algo)
    try:
        model = cls.load(run_dir / "model.zip", device="cpu")
    except Exception as exc:  # a corrupt or foreign file: zipfile, pickle, torch or SB3 errors
        raise ConfigError(
            f"{run_dir}/model.zip: cannot load the {cfg.algo} model: {type(exc).__name__}: {exc}"
        ) from exc
    vn = run_dir / "vecnormalize.pkl"
    if vn.is_file():
        try:
            with open(vn, "rb") as fh:
                norm = pickle.load(fh)
            return model, ObsNormalizer(norm.obs_rms, norm.clip_obs, norm.epsilon)
        except Exception as exc:  # a corrupt or foreign pickle
            raise ConfigError(f"{vn}: cannot load the VecNormalize statistics: {type(exc).__name__}: {exc}") from exc
    return model, ObsNormalizer()


def probe_actions(config: TrainConfig, model, normalizer) -> list:
    """Deterministic actions on the first observations of 2 copies seeded PROBE_SEED.

    Stored in ``train_info.json`` right after training; a reloaded model must reproduce them
    exactly (tested).
    """
    venv = make_vec_env(config, n_copies=2)
    venv.seed(PROBE_SEED)
    obs = normalizer(venv.reset())
    kw = {"episode_start": np.ones(len(obs), dtype=bool)} if config.algo == "recurrent_ppo" else {}
    a, _ = model.predict(obs, deterministic=True, **kw)
    return [float(v) for v in np.asarray(a).ravel()]


def build_model(config: TrainConfig, venv, tb_dir=None):
    """The SB3 algorithm of a config on ``venv`` (bad ``algo_kwargs`` raise ConfigError)."""
    cls = algo_class(config.algo)
    kw = copy.deepcopy(config.algo_kwargs)  # SB3 writes into policy_kwargs (SAC adds use_sde)
    try:
        return cls(
            config.policy,
            venv,
            seed=config.seed,
            device=config.device,
            verbose=0,
            tensorboard_log=None if tb_dir is None else str(tb_dir),
            **kw,
        )
    except (TypeError, ValueError, AssertionError) as exc:
        raise ConfigError(f"train.algo_kwargs for {config.algo}: {exc}") from exc


def zero_residual(model) -> None:
    """Zero the last layer of an actor-critic's actor (``action_net``, weights and bias): its
    deterministic action is then exactly 0, so that a residual policy starts as its base
    controller (Silver et al. 2018, residual policy learning). The critic and the action
    spread are unchanged."""
    torch = require("torch", "train", "the residual's zero initialization")
    with torch.no_grad():
        for p in model.policy.action_net.parameters():
            p.zero_()


def start_residual(config: TrainConfig, model, env) -> dict | None:
    """A new model's residual start: ``zero_init`` (:func:`zero_residual`), then
    ``critic_warmup`` (:func:`warm_up_critic`). Returns the warm-up's record for
    ``train_info.json`` (``agent_steps``, ``seconds``, ``value_loss_first_epoch``,
    ``value_loss_last_epoch``), or None without a warm-up."""
    if config.residual.get("zero_init"):
        zero_residual(model)
    if not config.residual.get("critic_warmup"):
        return None
    return critic_warmup_record(model, env, int(config.residual["critic_warmup"]))


def critic_warmup_record(model, env, agent_steps: int) -> dict:
    """:func:`warm_up_critic`, timed: its record for ``train_info.json``."""
    t0 = time.perf_counter()
    steps, losses = warm_up_critic(model, env, agent_steps)
    return {
        "agent_steps": steps,
        "seconds": round(time.perf_counter() - t0, 2),
        "value_loss_first_epoch": losses[0],
        "value_loss_last_epoch": losses[-1],
    }


def start_imitation(config: TrainConfig, model, venv, env) -> dict:
    """A new model's imitation warm start (``train.imitation``): DAgger of the expert into the
    actor (:func:`~.imitation.dagger`), then, with ``critic_warmup``, the critic fitted to the
    clone's own rollouts (:func:`warm_up_critic`). Returns the records for ``train_info.json``:
    ``imitation``, and ``critic_warmup`` when there is one."""
    spec = {**imitation.IMITATION_DEFAULTS, **config.imitation}
    records = {"imitation": imitation.dagger(model, venv, env, spec, config.options, config.seed)}
    if spec["critic_warmup"]:
        records["critic_warmup"] = critic_warmup_record(model, env, int(spec["critic_warmup"]))
    return records


def warm_start(config: TrainConfig, model, venv, env) -> dict:
    """What a new model does before PPO trains: the residual's start (:func:`start_residual`)
    or the imitation warm start (:func:`start_imitation`). Returns their records, keyed
    ``critic_warmup`` and ``imitation`` (empty when neither is asked for)."""
    if config.imitation:
        return start_imitation(config, model, venv, env)
    warmup = start_residual(config, model, env)
    return {} if warmup is None else {"critic_warmup": warmup}


def warm_up_critic(model, env, agent_steps: int) -> tuple[int, list]:
    """Fit a PPO model's critic alone to the returns of its deterministic policy on ``env``;
    returns the agent-steps collected (``agent_steps`` rounded up to whole rollouts, 0 for none)
    and the mean value loss of every epoch, in order.

    With a zero-initialized residual the deterministic action is exactly 0, so the transitions
    are the base controller's own; after an imitation warm start they are the clone's. Each
    rollout has PPO's shape (``n_steps`` per
    slot) and returns (GAE with the model's gamma and lambda, truncated episodes bootstrapped
    from their last observation as SB3's rollouts do); the value network, and nothing else, is
    fitted for ``n_epochs`` passes of ``batch_size`` minibatches with Adam at the model's
    initial learning rate and its gradient-norm clip. The policy's own optimizer is untouched.
    The env's statistics (VecNormalize) update as in training.
    """
    if agent_steps <= 0:
        return 0, []
    torch = require("torch", "train", "the critic warm-up")
    buffers = require("stable_baselines3.common.buffers", "train", "the critic warm-up")
    policy, n_envs, n_steps = model.policy, env.num_envs, model.n_steps
    buf = buffers.RolloutBuffer(
        n_steps,
        env.observation_space,
        env.action_space,
        device=model.device,
        gamma=model.gamma,
        gae_lambda=model.gae_lambda,
        n_envs=n_envs,
    )
    params = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]
    opt = torch.optim.Adam(params, lr=model.lr_schedule(1.0))
    no_log_prob = torch.zeros(n_envs)

    def values(obs):
        return policy.predict_values(policy.obs_to_tensor(obs)[0])

    obs, starts = env.reset(), np.ones(n_envs, dtype=bool)
    done, losses = 0, []
    policy.set_training_mode(False)
    while done < agent_steps:
        buf.reset()
        for _ in range(n_steps):
            with torch.no_grad():
                v = values(obs)
            actions, _ = model.predict(obs, deterministic=True)
            new_obs, rewards, dones, infos = env.step(actions)
            for i in np.flatnonzero(dones):  # bootstrap time-limit ends, as collect_rollouts does
                if infos[i].get("TimeLimit.truncated", False) and "terminal_observation" in infos[i]:
                    with torch.no_grad():
                        rewards[i] += model.gamma * values(infos[i]["terminal_observation"][None])[0, 0].item()
            buf.add(obs, actions, rewards, starts, v, no_log_prob)
            obs, starts = new_obs, dones
        done += n_steps * n_envs
        with torch.no_grad():
            buf.compute_returns_and_advantage(last_values=values(obs), dones=starts)
        for _ in range(model.n_epochs):
            epoch = []
            for batch in buf.get(model.batch_size):
                loss = torch.nn.functional.mse_loss(batch.returns, values(batch.observations).flatten())
                opt.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(params, model.max_grad_norm)
                opt.step()
                epoch.append(loss.item())
            losses.append(float(np.mean(epoch)))
    return done, losses


def _normalizer_of(env) -> ObsNormalizer:
    """A frozen copy of a (VecNormalize-wrapped) training env's observation statistics."""
    rms = getattr(env, "obs_rms", None)
    if rms is None:
        return ObsNormalizer()
    return ObsNormalizer(copy.deepcopy(rms), env.clip_obs, env.epsilon)


def learning_curve_callback(config: TrainConfig, env, state: dict | None = None):
    """SB3 callback evaluating the model in training ``config.curve_points`` times (and at the
    start) with the evaluation protocol of ``config.eval`` on the training scenario; the points
    (agent-steps, wall seconds, and the :data:`~.metrics.METRICS` means over the seeds) are in
    its ``points``. Deterministic actions on a separate env: the training run is unchanged.
    ``state`` (its ``state()`` in a checkpoint) continues a curve in a resumed run."""
    callbacks = require("stable_baselines3.common.callbacks", "train", "the learning curves")
    ev = EvalConfig.from_dict(config.eval)
    options, weights = ev.split_env()
    scenario = build_scenario(config.scenario)
    every = max(config.total_timesteps // config.curve_points, 1)

    class LearningCurve(callbacks.BaseCallback):
        def __init__(self):
            super().__init__()
            s = state or {"points": [], "next": every, "seconds": 0.0}
            self.points, self.next = list(s["points"]), s["next"]
            self.t0 = time.perf_counter() - s["seconds"]
            self.resumed = state is not None

        def state(self) -> dict:
            return {"points": list(self.points), "next": self.next, "seconds": time.perf_counter() - self.t0}

        def _measure(self):
            policy = SB3Policy.from_model(config, self.model, _normalizer_of(env), ev.deterministic)
            ms = [
                episode_metrics(tr, ev.settle, weights)
                for tr in rollout(policy, scenario, ev.seeds, ev.horizon, options)
            ]
            agg = aggregate(ms)
            self.points.append(
                {
                    "agent_steps": int(self.num_timesteps),
                    "wall_seconds": round(time.perf_counter() - self.t0, 2),
                    **{m: agg[m][0] for m in METRICS},
                }
            )

        def _on_training_start(self):
            if not self.resumed:
                self._measure()

        def _on_step(self):
            if self.num_timesteps >= self.next:
                self.next += every
                self._measure()
            return True

    return LearningCurve()


def progress_callback(total: int, initial: int = 0):
    """SB3 callback drawing a tqdm progress bar of agent-steps (stderr), used instead of SB3's
    ``progress_bar=True``: its total is the number of agent-steps that will be trained
    (``total``: the rounded budget of :func:`trained_budget`, not the requested one), and its
    rate is agent-steps so far / time since the bar was made (no smoothing; made right before
    ``learn`` and redrawn when training ends), the ``agent_steps_per_second`` of
    ``train_info.json``. (SB3's bar counts against the requested budget and shows the speed
    of the last updates, i.e. of rollout collection alone, without the gradient updates.)
    The bar is in ``pbar``, the total in ``total``; a resumed run's starts at ``initial``."""
    callbacks = require("stable_baselines3.common.callbacks", "train", "the progress bar")
    tqdm = require("tqdm", "train", "the progress bar").tqdm

    class Bar(tqdm):
        @property
        def format_dict(self):
            d = super().format_dict
            el = d.get("elapsed") or 0
            d["agent_rate"] = f"{(d['n'] - d.get('initial', 0)) / el:,.1f}" if el > 0 else "?"
            return d

    class AgentStepProgress(callbacks.BaseCallback):
        def __init__(self):
            super().__init__()
            self.total = int(total)
            self.pbar = Bar(
                total=self.total,
                initial=initial,
                smoothing=0,
                desc="[train]",
                dynamic_ncols=True,
                bar_format="{desc} {percentage:3.0f}%|{bar}| {n:,}/{total:,} agent-steps "
                "[{elapsed}<{remaining}, {agent_rate} agent-steps/s]",
            )

        def _on_step(self):
            self.pbar.update(int(self.num_timesteps) - self.pbar.n)
            return True

        def _on_training_end(self):
            self.pbar.update(int(self.num_timesteps) - self.pbar.n)
            self.pbar.refresh()  # the final rate includes the last gradient updates
            self.pbar.close()

    return AgentStepProgress()


def training_env(config: TrainConfig, venv):
    """The wrappers SB3 trains through: VecMonitor (episode returns and lengths per slot, for
    TensorBoard's rollout/ep_rew_mean), then VecNormalize when ``normalize``."""
    vec = require("stable_baselines3.common.vec_env", "train", "SB3 training")
    mon = vec.VecMonitor(venv)
    return vec.VecNormalize(mon, norm_obs=True, norm_reward=config.norm_reward) if config.normalize else mon


def train(config: TrainConfig, run_dir=None, verbose: bool = True) -> Path:
    """Train one model; returns the run folder (see the module docstring for its layout).

    Parameters
    ----------
    config : TrainConfig
    run_dir : path, optional
        Use this (new or empty) folder instead of ``<out_dir>/<name>``.
    verbose : bool
        Print a line before training when the budget is rounded up to whole rollouts
        (:func:`trained_budget`).

    Raises
    ------
    checkpoint.Interrupted
        After Ctrl-C (SIGINT), once the rollout in progress and its update are done and a
        checkpoint is written; :func:`resume` continues the run.
    """
    require("torch", "train", "SB3 training")
    set_threads(config.threads)
    np.random.seed(config.seed)  # noqa: NPY002  # the global generator SB3 draws from
    venv = make_vec_env(config)  # validates env options and algo_kwargs before any folder is made
    env = training_env(config, venv)
    model = build_model(config, env)
    run = RunFolder.create("sb3", config.to_dict(), config.seed, out_dir=config.out_dir, name=config.name, path=run_dir)
    start = warm_start(config, model, venv, env)
    return _learn(config, run.path, model, venv, env, verbose=verbose, extra=_new_run_state(start))


def resume(run_dir, verbose: bool = True) -> Path:
    """Continue an interrupted run in its folder from its newest checkpoint (from the start when
    it has none) with the configuration it was started with; returns the folder.

    The finished run is the one an uninterrupted run would have made (:mod:`.checkpoint`). A
    complete run folder is left as it is (a line says so).
    """
    run_dir = Path(run_dir)
    config = read_run_config(run_dir)
    if run_complete(run_dir):
        print(f"[train] {run_dir} is complete (train_info.json): nothing to resume", flush=True)
        checkpoint.remove_all(run_dir)  # left by a kill right after train_info.json was written
        return run_dir
    require("torch", "train", "SB3 training")
    set_threads(config.threads)
    ckpt = checkpoint.latest(run_dir)
    if ckpt is None:
        print(f"[train] {run_dir} has no checkpoint yet: training it from the start", flush=True)
        RunFolder(run_dir).clear()  # what an interrupted start left, but the configuration
        np.random.seed(config.seed)  # noqa: NPY002  # the global generator SB3 draws from
        venv = make_vec_env(config)
        env = training_env(config, venv)
        model = build_model(config, env)
        start = warm_start(config, model, venv, env)
        return _learn(config, run_dir, model, venv, env, verbose=verbose, extra=_new_run_state(start))
    model, venv, env, extra = checkpoint.load(ckpt, algo_class(config.algo), config, lambda v: training_env(config, v))
    print(f"[train] resuming {run_dir} from its checkpoint at {model.num_timesteps:,} agent-steps", flush=True)
    return _learn(config, run_dir, model, venv, env, verbose=verbose, extra=extra)


def checkpoint_callback(config: TrainConfig, run_dir: Path, env, extra, stop: dict):
    """SB3 callback writing a checkpoint at the first rollout boundary past every
    ``config.checkpoint_period`` agent-steps, and at the next one after Ctrl-C (then raising
    :class:`checkpoint.Interrupted`). ``extra()`` gives what the checkpoint keeps beside the
    model and the environment."""
    callbacks = require("stable_baselines3.common.callbacks", "train", "checkpoints")
    every = config.checkpoint_period

    class Checkpoints(callbacks.BaseCallback):
        def _on_training_start(self):
            self.next = (self.num_timesteps // every + 1) * every

        def _on_rollout_start(self):
            n = self.num_timesteps
            if n > 0 and (n >= self.next or stop["requested"]):
                checkpoint.save(run_dir, self.model, env, extra())
                self.next = (n // every + 1) * every
            if stop["requested"]:
                raise checkpoint.Interrupted(run_dir, n)

        def _on_step(self):
            return True

    return Checkpoints()


def _new_run_state(start: dict) -> dict:
    """What a run's checkpoints keep beside the model before it trains: the records of its warm
    start (:func:`warm_start`) and the time they took, no resumption, no curve."""
    return {"seconds": sum(r["seconds"] for r in start.values()), "resumed_from": [], "curve": None, **start}


def _learn(config: TrainConfig, run_dir: Path, model, venv, env, verbose: bool, extra: dict) -> Path:
    """Train ``model`` to the budget (from where it stands), checkpointing, then write the rest
    of the run folder, ``train_info.json`` last (its presence marks the run complete).
    ``extra``: :func:`_new_run_state`, or the state a checkpoint kept."""
    torch = require("torch", "train", "SB3 training")
    resumed = model.num_timesteps > 0
    run = RunFolder(run_dir)
    run.write_versions({"versions": versions(), "torch_threads": torch.get_num_threads()})
    model.tensorboard_log = str(run_dir / "tb")  # read by learn()
    planned, how = trained_budget(model, config.total_timesteps)
    msg = budget_message(config.total_timesteps, planned, how)
    if verbose and msg and not resumed:
        print(msg, flush=True)
    curve = learning_curve_callback(config, env, extra["curve"]) if config.curve_points else None
    resumed_from = extra["resumed_from"] + ([int(model.num_timesteps)] if resumed else [])
    t0 = time.perf_counter()

    def state():
        return {
            **extra,
            "seconds": extra["seconds"] + time.perf_counter() - t0,
            "resumed_from": resumed_from,
            "curve": None if curve is None else curve.state(),
        }

    stop = {"requested": False}
    bar = (
        progress_callback(planned if planned is not None else config.total_timesteps, initial=int(model.num_timesteps))
        if config.progress_bar
        else None
    )
    cbs = [c for c in (curve, bar, checkpoint_callback(config, run_dir, env, state, stop)) if c is not None]
    with checkpoint.stop_on_sigint(stop):
        try:
            model.learn(
                total_timesteps=config.total_timesteps - model.num_timesteps,
                tb_log_name=config.name,
                callback=cbs,
                reset_num_timesteps=not resumed,
            )
        finally:  # also when stopped: the bar's line ends, TensorBoard's events are flushed
            if bar is not None:
                bar.pbar.close()
            if getattr(model, "_logger", None) is not None:
                model.logger.close()
    wall = state()["seconds"]
    if curve is not None:
        write_json(run_dir / "learning_curve.json", curve.points, indent=1)
    with atomic_path(run_dir / "model.zip") as tmp:
        model.save(tmp)
    if config.normalize:
        with atomic_path(run_dir / "vecnormalize.pkl") as tmp:
            env.save(tmp)
    steps = int(model.num_timesteps)
    slots = venv.num_envs
    period = venv_decision_period(venv)
    train_info = {
        "algo": config.algo,
        "seed": config.seed,
        "requested_agent_steps": config.total_timesteps,
        "agent_steps": steps,
        "env_steps": steps // slots,
        "slots": slots,
        "decision_period": period,
        "simulated_seconds_per_copy": steps / slots * period,
        "wall_seconds": round(wall, 2),
        "agent_steps_per_second": round(steps / wall, 1),
        "torch_threads": torch.get_num_threads(),
        "cpu": cpu_name(),
        "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "resumed_from": resumed_from,
        **{key: extra[key] for key in ("imitation", "critic_warmup") if key in extra},
        "probe": {
            "seed": PROBE_SEED,
            "n_copies": 2,
            "actions": probe_actions(
                config,
                model,
                ObsNormalizer(env.obs_rms, env.clip_obs, env.epsilon) if config.normalize else ObsNormalizer(),
            ),
        },
    }
    run.write_train_info(train_info)  # last: the run is complete
    checkpoint.remove_all(run_dir)
    env.close()
    return run_dir


def run_complete(path) -> bool:
    """True if ``path`` is a finished SB3 run folder: ``train_info.json``, written last, is there."""
    return RunFolder(path).complete and (Path(path) / "model.zip").is_file()


def is_sb3_run(path) -> bool:
    """True if ``path`` is an SB3 run folder (holds ``config.toml`` and ``model.zip``, or a
    checkpoint to resume from)."""
    p = Path(path)
    return (p / "model.zip").is_file() or ((p / "config.toml").is_file() and checkpoint.latest(p) is not None)


class SB3Policy(LearnedPolicy):
    """A trained model from a run folder (``model.zip`` + optional ``vecnormalize.pkl``).

    Parameters
    ----------
    run_dir : path
        A folder written by :func:`train` (trusted: it holds pickles).
    deterministic : bool
        Deterministic actions (the policy mean).
    name : str, optional
        Row label (default: the run's ``name``).
    """

    def __init__(self, run_dir, deterministic: bool = True, name: str | None = None):
        config = read_run_config(run_dir)
        RunFolder(run_dir).require_complete()
        model, normalize = load_model(run_dir)
        self._setup(config, model, normalize, deterministic, name)
        self.run_dir = Path(run_dir)

    @classmethod
    def from_model(
        cls, config: TrainConfig, model, normalize, deterministic: bool = True, name: str | None = None
    ) -> SB3Policy:
        """A policy from a model in memory (the learning curves evaluate the model in training)."""
        self = cls.__new__(cls)
        self._setup(config, model, normalize, deterministic, name)
        return self

    def _setup(self, config, model, normalize, deterministic, name):
        self.config = config
        self.algo = config.algo
        self.name = name or config.name
        self.deterministic = deterministic
        self.model, self.normalize = model, normalize
        self.recurrent = config.algo == "recurrent_ppo"
        self.env_options = self.pick_env_options(config.env_options)
        self._state = None
        self._start = None

    def make_env(self, scenario, batch_size, **options):
        return task_env(self.config, batch_size, scenario, **options)

    def describe(self) -> dict:
        return {**super().describe(), "version": self.config.version, "residual": self.config.residual}

    def reset(self, scenario, batch_size):
        n = batch_size * scenario.n_agents
        self._state = None
        self._start = np.ones(n, dtype=bool)

    def act(self, obs, meas):
        o = self.normalize(np.asarray(obs))
        if self.recurrent:
            a, self._state = self.model.predict(
                o, state=self._state, episode_start=self._start, deterministic=self.deterministic
            )
            self._start = np.zeros_like(self._start)
        else:
            a, _ = self.model.predict(o, deterministic=self.deterministic)
        return np.asarray(a, dtype=np.float64).reshape(meas["y"].shape)
