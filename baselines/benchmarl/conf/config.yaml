# BenchMARL on the mas_quant task family: python -m mas_quant_baselines.benchmarl.run
# algorithm=mappo task=mas_quant/paper (any BenchMARL option after them, e.g. seed=1
# experiment.max_n_frames=1_250_000). Algorithms, models and the experiment defaults are
# BenchMARL's own (the search path below); the experiment settings are this family's.
defaults:
  - experiment: mas_quant
  - algorithm: ???
  - task: ???
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

hydra:
  searchpath:
    - pkg://benchmarl.conf

seed: 0
