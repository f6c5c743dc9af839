"""SB3 baselines for mas_quant_env: training, evaluation and the README results run.

Heavy libraries (torch, stable-baselines3, sb3-contrib) are imported lazily inside the
functions that need them, so ``import baselines`` stays cheap.

Entry points
------------
- :func:`baselines.train.train` (``mas-quant-env train``): one training run into one run folder.
- :func:`baselines.evaluate.evaluate` (``mas-quant-env evaluate``): any set of policies on the
  same seeds and scenarios, Markdown table and plots.
- :func:`baselines.run_results.run_results` (``mas-quant-env results``): the documented
  README run, trains every configured algorithm and evaluates them side by side with the
  analytic controllers.
"""

from .config import EvalConfig, ResultsConfig, TrainConfig, load_config

__all__ = ["EvalConfig", "ResultsConfig", "TrainConfig", "load_config"]
