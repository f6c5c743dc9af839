"""SB3 and RLlib baselines for mas_quant_env: training, evaluation, the results run and the leaderboard.

Heavy libraries (torch, stable-baselines3, sb3-contrib, Ray) are imported inside the
functions that need them, so ``import baselines`` stays cheap (its configs, which
import the environment's kernels, load on first use); a missing one raises
:class:`~.errors.MissingExtra` naming the extra to install. Every import inside the package
is relative (it can be installed under another top-level name) and points down this stack:

==================  ===========================================================================
``errors``          ConfigError, MissingExtra, ``require`` (optional imports)
``tomlio``          TOML reading (tomllib / tomli), ``key=value`` overrides, built-in configs
``kfilter``         the K-filter controller adapter
``policies``        Policy (with ``describe``), zero input, PD, K-filter, LearnedPolicy
``metrics``         episode metrics and their aggregation
``config``          shared validators; TrainConfig, EvalConfig, ResultsConfig
``runs``            run folders (RunFolder, one layout for SB3 and RLlib), versions, JSON coercion
``scenarios``       scenario specs (presets, files, tasks) -> Scenario; the generalization split
``threads``         torch threads next to numba's
``stats``           bootstrap intervals and the interquartile mean over training seeds
``rollout``         one policy on a batch of seeds, recorded at the plant period
``residual``        ResidualVecEnv: a learned correction on top of an analytic policy
``mixture``         MixtureVecEnv: the batched VecEnvs of several tasks side by side
``imitation``       DAgger of an analytic policy into a PPO actor (the imitation warm start)
``sb3``             SB3 training (learning curves included) and SB3Policy
``rllib/``          RLlib: config, env, cluster, train, policy, cli
``report``          Markdown tables, results files, plots
``evaluate``        evaluation, policies by name
``study``           what the results run and the leaderboard share: planning runs, summaries, "beats"
``run_results``     the results run (``docs/results.md``)
``leaderboard``     the task-suite leaderboard (PD search, training, evaluation per task)
``search``          the Optuna search over PPO settings (train and score each trial)
``cli``             the train / evaluate / results / leaderboard / search commands, train then evaluate
==================  ===========================================================================

Entry points
------------
- :func:`mas_quant_baselines.sb3.train` (``mas-quant-env train``): one SB3 training run into a run folder;
  :func:`mas_quant_baselines.rllib.train` (``mas-quant-env train --backend rllib``, ``python -m
  mas_quant_baselines.rllib``) the RLlib one.
- :func:`mas_quant_baselines.evaluate.evaluate_config` (``mas-quant-env evaluate``): any set of policies
  on the same seeds and scenarios, Markdown table and plots.
- :func:`mas_quant_baselines.run_results.run_results` (``mas-quant-env results``): the documented
  results run, trains every configured algorithm and evaluates them side by side with the
  analytic controllers.
- :func:`mas_quant_baselines.leaderboard.run_leaderboard` (``mas-quant-env leaderboard``): every task of
  the v1 suite, ``docs/leaderboard.md``.
- :func:`mas_quant_baselines.search.run_search` (``mas-quant-env search``): a seeded Optuna search
  over PPO settings, ``docs/search.md``.
"""

__all__ = ["EvalConfig", "ResultsConfig", "TrainConfig", "load_config"]


def __getattr__(name: str):
    # the configs on first use (PEP 562): they import the environment's options and kernels,
    # which the command line's ``--help`` does not need
    if name in __all__:
        from . import config

        return getattr(config, name)
    if not name.startswith("_"):  # a submodule not imported yet, such as .policies
        import importlib

        try:
            return importlib.import_module(f".{name}", __name__)
        except ImportError as e:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r} ({e})") from e
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
