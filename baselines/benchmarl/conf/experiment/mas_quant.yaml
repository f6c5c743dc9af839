# BenchMARL's base_experiment with what this family changes (on-policy algorithms):
defaults:
  - base_experiment
  - _self_

loggers: [csv]                          # wandb is not a dependency
render: false                           # the env does not render (and torchvision is a CUDA build)
on_policy_n_envs_per_worker: 60         # batched copies: 100 decisions each per batch of 6000 frames
evaluation_interval: 120_000            # frames (a multiple of on_policy_collected_frames_per_batch)
evaluation_episodes: 10                 # copies of the evaluation env (one episode each)
max_n_frames: 1_250_000                 # frames are env steps: x N agent-steps (5M on paper)
exclude_buffer_from_checkpoint: true    # on-policy: the next batch is collected afresh on resume
