"""The optional extras of ``mas_quant_env``, checked before work starts.

``import mas_quant_env`` needs only numpy, numba, gymnasium and pettingzoo; a feature that needs
more names its extra up front, in one line, before it simulates anything.
"""

from __future__ import annotations

import importlib.util

#: distribution whose extras provide the optional dependencies
DISTRIBUTION = "mas_quant_env"


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message says which extra provides it."""


def install_hint(extra: str) -> str:
    """``pip install "mas_quant_env[<extra>]"``."""
    return f'pip install "{DISTRIBUTION}[{extra}]"'


def installed(module: str) -> bool:
    """Whether ``module`` (a dotted name) can be imported, without importing it."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):  # a parent package is missing or broken
        return False


def check_extras(needs, what: str) -> None:
    """Raise :class:`MissingExtra` for the first ``(module, extra)`` of ``needs`` that is not
    installed, naming ``what`` needs it and the extra to install."""
    for module, extra in needs:
        if not installed(module):
            raise MissingExtra(
                f"{what} needs {module.split('.')[0]}, which is not installed; "
                f"install the {extra!r} extra: {install_hint(extra)}"
            )
