"""Scale-out training with Ray RLlib: multi-agent PPO, one policy shared by every agent.

Training needs the optional extra ``rllib`` (``pip install "mas_quant_env[rllib]"``:
``ray[rllib]`` 2.61, which pins ``gymnasium==1.2.2``, and torch); the evaluation
(``--evaluate``, ``mas-quant-env evaluate``) also needs ``train`` (its batched env is an SB3
VecEnv) and ``plot`` (figures). Ray, RLlib and torch are imported lazily, so this package
imports (and its config checks run) without them.

Modules (each imports only those above it):

- :mod:`.config`: :class:`RLlibTrainConfig` on the shared validators of :mod:`mas_quant_baselines.config`;
- :mod:`.env`: the env creator registered with Ray and the shared-policy mapping;
- :mod:`.cluster`: the EnvRunner CPU check and Ray start-up;
- :mod:`.train`: :func:`train`, the run folder;
- :mod:`.policy`: :class:`RLlibPolicy`, a checkpoint as an evaluation policy;
- :mod:`.cli`: the run that parsed command-line options describe (the parsers of ``python -m
  mas_quant_baselines.rllib`` and ``mas-quant-env train --backend rllib`` are built in
  :mod:`mas_quant_baselines.cli`).

How it works
------------
- The environment is registered with :func:`ray.tune.registry.register_env` under
  :data:`.env.ENV_NAME`; the creator :func:`.env.env_creator` wraps
  ``consensus_tracking_v0.parallel_env(**env_config)`` in RLlib's
  ``ParallelPettingZooEnv``. ``env_config`` holds the environment keywords of the config's
  ``env`` table plus ``scenario_spec`` (the ``scenario`` table, built on each env runner
  with :func:`mas_quant_baselines.scenarios.build_scenario`).
- PPO runs on RLlib's new API stack (RLModule + Learner, EnvRunner + ConnectorV2). All
  agents map to one module, :data:`.env.POLICY_ID`, through
  ``multi_agent(policies=..., policy_mapping_fn=...)`` and a ``MultiRLModuleSpec``.
- ``num_env_runners = 0`` samples in the driver process; ``k > 0`` starts k EnvRunner actors
  on the Ray cluster. A local Ray instance is started unless ``RAY_ADDRESS`` (or
  ``address=``/``--address``) names an existing cluster.
- Before building the algorithm, :func:`.cluster.check_env_runner_cpus` compares the CPUs the
  EnvRunners and the driver ask for with what the cluster has free: Ray would otherwise wait
  forever for actors it cannot place, with no error.

The run folder
--------------
``<out_dir>/<name>`` (``<name>-2``, ``-3``... if it exists), with the layout of every trainer
(:class:`mas_quant_baselines.runs.RunFolder` writes it, as for the SB3 runs):

``config.toml``       the resolved :class:`RLlibTrainConfig` (feed it back with ``--config``)
``seed.txt``          the seed
``backend.txt``       ``rllib``
``versions.json``     Python, packages, platform, CPU, git commit (:func:`mas_quant_baselines.runs.versions`),
                      Ray version, address and the CPUs the cluster had and the run needed
``checkpoint/``       the final RLlib checkpoint (``Algorithm.save_to_path``; resume with
                      ``Algorithm.from_checkpoint``); the shared module is
                      ``checkpoint/learner_group/learner/rl_module/<POLICY_ID>``
``checkpoints/iter_<k>/``  intermediate checkpoints (every ``checkpoint_every`` iterations, by
                      default a tenth of them): ``mas-quant-env train --resume RUN`` continues an
                      interrupted run from the newest
``progress.csv``      one row per training iteration (:data:`.train.PROGRESS_COLUMNS`)
``result.json``       the last iteration's RLlib result
``train_info.json``   env/agent steps, setup and training wall time, seconds per iteration;
                      written last (a folder without it is an interrupted run)
``tb/``               TensorBoard scalars (``tensorboardX``, a dependency of ``ray[rllib]``)
``eval/``             evaluation results (``--evaluate``, or ``mas-quant-env evaluate RUN``)

:class:`RLlibPolicy` loads such a folder (or a bare checkpoint) for the evaluation of
:mod:`mas_quant_baselines.evaluate`, on the same seeds and scenarios as the SB3 models.

Sharp edges
-----------
- ``train_batch_size`` counts *environment* steps (RLlib's multi-agent default
  ``count_steps_by="env_steps"``): one batch of B env steps holds N * B transitions of the
  shared module. ``minibatch_size`` counts transitions of that module (agent steps).
- RLlib's ``clip_actions`` defaults to False; its ``normalize_actions`` (default True) would
  unsquash and clip bounded Box actions. This script sets both False: the raw Gaussian
  sample goes to the environment, which clips to [-1, 1] and scales by ``u_max`` as
  specified. :class:`RLlibPolicy` (evaluation) clips its actions to the action space, like
  SB3's ``predict``.
- Asking for more EnvRunner CPUs than the cluster has free hangs Ray without an error;
  :func:`.cluster.check_env_runner_cpus` refuses such a config up front.
"""

from .config import ACTIVATIONS, RLlibTrainConfig, load_rllib_config
from .env import ENV_NAME, POLICY_ID, env_creator, make_parallel_env, register, shared_policy_mapping
from .policy import RLlibPolicy, find_checkpoint, is_rllib_run
from .train import PROGRESS_COLUMNS, train

__all__ = [
    "ACTIVATIONS",
    "ENV_NAME",
    "POLICY_ID",
    "PROGRESS_COLUMNS",
    "RLlibPolicy",
    "RLlibTrainConfig",
    "env_creator",
    "find_checkpoint",
    "is_rllib_run",
    "load_rllib_config",
    "make_parallel_env",
    "register",
    "shared_policy_mapping",
    "train",
]
