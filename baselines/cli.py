"""CLI registration for ``mas-quant-env``: ``add_commands(subparsers)`` adds train, evaluate, results.

Each ``add_*_command`` imports only argparse-level code; torch and SB3 load when a command runs.
"""

from __future__ import annotations


def add_commands(subparsers) -> None:
    """Register ``train``, ``evaluate`` and ``results`` on an argparse subparsers object."""
    from .evaluate import add_evaluate_command
    from .rllib_ppo import add_backend_options  # --backend sb3|rllib; Ray loads only when used
    from .run_results import add_results_command
    from .train import add_train_command

    add_backend_options(add_train_command(subparsers))
    add_evaluate_command(subparsers)
    add_results_command(subparsers)
