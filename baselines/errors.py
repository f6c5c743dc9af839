"""Errors of the baselines, and the import of optional extras with a message naming the extra.

Every check of a configuration value raises :class:`ConfigError` (a ``ValueError``) naming
the field and its allowed range; the command line turns it into one ``error: ...`` line and
exit code 2. A missing optional dependency (stable-baselines3, torch, Ray, matplotlib) raises
:class:`MissingExtra`, a ConfigError that is also an ``ImportError``, whose message says
which extra of ``mas_quant_env`` to install.
"""

from __future__ import annotations

import importlib

from mas_quant_env.extras import install_hint


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range."""


class MissingExtra(ConfigError, ImportError):
    """An optional dependency is not installed; the message names the extra that provides it."""


def require(module: str, extra: str, what: str):
    """Import ``module`` or raise :class:`MissingExtra` naming ``extra``.

    Parameters
    ----------
    module : str
        Dotted module name (``"stable_baselines3"``, ``"ray.rllib"``).
    extra : str
        The optional extra of ``mas_quant_env`` that installs it (``"train"``, ``"rllib"``,
        ``"plot"``).
    what : str
        What needs it, for the message (``"SB3 training"``).

    Returns
    -------
    module
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtra(
            f"{what} needs {module.split('.')[0]}, which is not installed ({exc}); "
            f"install the {extra!r} extra: {install_hint(extra)}"
        ) from exc


def sb3_vec_env_getattr(name: str, mixin: type, base: str, namespace: dict):
    """A module ``__getattr__`` that builds the class ``name`` on first use and keeps it in the
    module's ``namespace``: ``mixin`` on SB3's ``stable_baselines3.common.vec_env.<base>``
    (``VecEnv`` or ``VecEnvWrapper``), so that importing the module does not import SB3 and
    torch. Without SB3 (the ``train`` extra) the class exists on ``object``; building one asks
    for the extra."""
    module = namespace["__name__"]

    def __getattr__(attr: str):
        if attr != name:
            raise AttributeError(f"module {module!r} has no attribute {attr!r}")
        try:
            parent = getattr(importlib.import_module("stable_baselines3.common.vec_env"), base)
        except ImportError:
            parent = object
        cls = namespace[name] = type(name, (mixin, parent), {"__module__": module, "__doc__": mixin.__doc__})
        return cls

    return __getattr__
