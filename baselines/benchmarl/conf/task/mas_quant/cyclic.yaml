# consensus_tracking_v1, task "cyclic": the keywords of consensus_tracking_v1.parallel_env, as
# the leaderboard's learned rows train (baselines/configs/ppo_v1.toml, [env])
task: cyclic
max_cycles: 200       # decisions per episode: 10 s at 0.05 s per decision
u_max: 10.0           # the input bound the learned rows act within
observation: state
