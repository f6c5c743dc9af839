"""A policy network exported to plain arrays, evaluated with NumPy (no torch).

Learners outside this package's environment (BenchMARL has its own, see
:mod:`mas_quant_baselines.benchmarl`) hand their shared actor over as ``policy.npz`` in a run
folder: the layers of a multilayer perceptron and how its output becomes an action.
:class:`ExportedPolicy` evaluates it on the same seeds, scenarios and decision period as every
other row of :mod:`mas_quant_baselines.evaluate`.

``policy.npz`` holds

``weight_<k>``, ``bias_<k>``  layer k (k = 0, 1, ...): h_{k+1} = act(W_k h_k + b_k), no
                            activation after the last layer
``activation``              ``"tanh"`` or ``"relu"``
``squash``                  ``"tanh"``: the action is tanh of the output's first
                            ``action_dim`` entries (the mode of TorchRL's ``TanhNormal`` on
                            [-1, 1], the location of the Gaussian before the squash);
                            ``"clip"``: those entries clipped to [-1, 1]
``action_dim``              actions per agent (1 here)

The run folder's ``config.toml`` has an ``env`` table: the keywords of
``consensus_tracking_v1.parallel_env`` the policy was trained with (its observation, history,
``u_max``...), which the evaluation reproduces.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mas_quant_env.files import atomic_path
from mas_quant_env.options import TASK_DEFAULTS

from .policies import LearnedPolicy
from .runs import RunFolder
from .tomlio import read_toml

#: the file of the exported network in a run folder
POLICY_FILE = "policy.npz"
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}
SQUASHES = ("tanh", "clip")


def save_mlp(path, layers: list, activation: str, squash: str, action_dim: int = 1) -> None:
    """Write ``policy.npz`` (format in the module docstring); ``layers``: (weight, bias) arrays,
    weight (out, in) as ``torch.nn.Linear`` stores it."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {list(ACTIVATIONS)}, got {activation!r}")
    if squash not in SQUASHES:
        raise ValueError(f"squash must be one of {list(SQUASHES)}, got {squash!r}")
    arrays = {}
    for k, (w, b) in enumerate(layers):
        arrays[f"weight_{k}"] = np.asarray(w, dtype=np.float32)
        arrays[f"bias_{k}"] = np.asarray(b, dtype=np.float32)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, activation=activation, squash=squash, action_dim=action_dim, **arrays)


def mlp_actions(layers: list, activation: str, squash: str, obs, action_dim: int = 1) -> np.ndarray:
    """(M, action_dim) actions in [-1, 1] of the network ``layers`` ((in, out) weight, bias) for
    (M, D) observations, computed in float32 (format in the module docstring)."""
    h = np.asarray(obs, dtype=np.float32)
    act, last = ACTIVATIONS[activation], len(layers) - 1
    for k, (w, b) in enumerate(layers):
        h = h @ w + b
        if k < last:
            h = act(h)
    loc = h[:, :action_dim]
    return np.tanh(loc) if squash == "tanh" else np.clip(loc, -1.0, 1.0)


def is_exported_run(path) -> bool:
    """True if ``path`` is a run folder holding ``policy.npz``."""
    return (Path(path) / POLICY_FILE).is_file()


class ExportedPolicy(LearnedPolicy):
    """The exported shared actor of a run folder, evaluated with NumPy (deterministic).

    Parameters
    ----------
    run_dir : path
        A complete run folder with ``policy.npz`` and ``config.toml``.
    name : str, optional
        Row label (default: the config's ``name``).

    Attributes
    ----------
    config : dict
        The run's ``config.toml``.
    layers : list of (weight, bias)
        Weights (in, out), as :func:`mlp_actions` takes them.
    activation, squash : str
    """

    def __init__(self, run_dir, name: str | None = None):
        self.run_dir = Path(run_dir)
        RunFolder(self.run_dir).require_complete()
        self.config = read_toml(self.run_dir / "config.toml")
        with np.load(self.run_dir / POLICY_FILE) as f:
            n = sum(1 for k in f.files if k.startswith("weight_"))
            self.layers = [(f[f"weight_{k}"].T.copy(), f[f"bias_{k}"]) for k in range(n)]
            self.activation = str(f["activation"])
            self.squash = str(f["squash"])
            self.action_dim = int(f["action_dim"])
        self.algo = self.config.get("algorithm", "exported")
        self.name = name or self.config.get("name", self.run_dir.name)
        env = {k: v for k, v in self.config.get("env", {}).items() if k not in ("task", "max_cycles")}
        self.env_options = self.pick_env_options({**TASK_DEFAULTS["v1"], **env})
        self.deterministic = True

    @property
    def train_scenario(self) -> dict:
        """The task the run trained on, as a scenario spec."""
        return {"task": self.config.get("env", {}).get("task", "paper")}

    def describe(self) -> dict:
        return {**super().describe(), "policy_file": str(self.run_dir / POLICY_FILE)}

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """(M, action_dim) actions in [-1, 1] for (M, D) observations (:func:`mlp_actions`)."""
        return mlp_actions(self.layers, self.activation, self.squash, obs, self.action_dim)

    def act(self, obs, meas):
        """(B, N) normalized actions from the VecEnv observations (B*N, D) (evaluation interface)."""
        return self.forward(obs).astype(np.float64).reshape(np.shape(meas["y"]))
