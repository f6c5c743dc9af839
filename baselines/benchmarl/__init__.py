"""The v1 task suite inside BenchMARL: a task family, a batched TorchRL env, and training runs.

Needs BenchMARL in its own environment (it pins ``torchrl<0.12``; this project's TorchRL
example uses 0.15): ``pip install torch==2.13.0`` then ``pip install benchmarl==1.5.2
torch==2.13.0 torchvision==0.28.0`` and this package (docs: integrations, "BenchMARL").

Modules (each imports only those above it):

- :mod:`.env`: :class:`~.env.ConsensusTorchRLEnv`, B copies of a task as one TorchRL
  ``EnvBase`` (one group ``"agents"``, the global ``"state"``);
- :mod:`.task`: the family ``mas_quant/<task>`` (:class:`~.task.MasQuantTask`), registered
  in BenchMARL on import, and its YAML configs under ``conf/``;
- :mod:`.run`: BenchMARL's Hydra entry point with the family registered
  (``python -m mas_quant_baselines.benchmarl.run algorithm=mappo task=mas_quant/paper``);
- :mod:`.config`: :class:`~.config.BenchmarlConfig`, one run as a typed config;
- :mod:`.train`: :func:`~.train.train`, one run into a run folder with its actor exported
  for :class:`mas_quant_baselines.exported.ExportedPolicy`;
- :mod:`.cli`: ``python -m mas_quant_baselines.benchmarl``, runs over tasks and seeds.

Nothing is imported here: import the module you need (``from mas_quant_baselines.benchmarl
import task``).
"""
