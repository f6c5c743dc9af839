"""Scenario files: a :class:`~mas_quant_env.scenario.Scenario` (and optionally a controller) in
JSON or TOML.

The keys are those :meth:`Scenario.to_json` writes (``Scenario.to_dict``); a key left out takes
its default, so a TOML file only lists what differs. One optional table, ``controller``, chooses
the K-filter design for the command line (``kind = "paper"`` or ``"practical"`` and any gain of
:class:`~mas_quant_env.controller.KFilterBackstepping`, e.g. ``tau = 10``). A complete example
is ``examples/scenarios/paper_section4.toml``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

SUFFIXES = (".json", ".toml")
CONTROLLER_KINDS = ("paper", "practical")


def read_table(path) -> dict:
    """The top-level table of a JSON or TOML file (chosen by the suffix), as a dict.

    Raises ValueError naming the file for a missing or unreadable file, an unknown suffix,
    a syntax error or a top level that is not a table.
    """
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise ValueError(f"scenario file {str(p)!r}: the name must end in .json or .toml")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"scenario file {str(p)!r} cannot be read: "
                         f"{getattr(e, 'strerror', None) or e}") from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except ValueError as e:  # JSONDecodeError, TOMLDecodeError
        raise ValueError(f"scenario file {str(p)!r} is not valid {p.suffix[1:].upper()}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {str(p)!r} must hold one table (object) of Scenario keys, "
                         f"got {type(data).__name__}")
    return data


def load_scenario(path) -> tuple[Scenario, dict]:
    """(Scenario, controller table) from a scenario file; the table is {} when absent.

    The controller table is checked for its ``kind`` only; its gains are checked by the
    controller that receives them.
    """
    data = read_table(path)
    controller = data.pop("controller", {})
    if not isinstance(controller, dict):
        raise ValueError(f"scenario file {str(path)!r}: controller must be a table, "
                         f"got {type(controller).__name__}")
    kind = controller.get("kind", "paper")
    if kind not in CONTROLLER_KINDS:
        raise ValueError(f"scenario file {str(path)!r}: controller.kind must be one of "
                         f"{list(CONTROLLER_KINDS)}, got {kind!r}")
    try:
        scenario = Scenario.from_dict(data)
    except (TypeError, ValueError) as e:
        raise ValueError(f"scenario file {str(path)!r}: {e}") from None
    return scenario, dict(controller, kind=kind)
