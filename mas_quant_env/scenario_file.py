"""Scenario files: a :class:`~mas_quant_env.scenario.Scenario` (and optionally a controller) in
JSON or TOML.

The keys are those :meth:`Scenario.to_json` writes (``Scenario.to_dict``); a key left out takes
its default, so a TOML file only lists what differs. A ``task = "<name>"`` key starts from a task
of the suite (:mod:`mas_quant_env.tasks`) instead of ``Scenario()``; the other keys apply on top
of it. One optional table, ``controller``, chooses
the K-filter design for the command line (``kind = "paper"``, ``"practical"`` or ``"practical_v1"`` and any gain of
:class:`~mas_quant_env.controller.KFilterBackstepping`, e.g. ``tau = 10``). A complete example
is ``examples/scenarios/paper_section4.toml``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from . import tasks
from ._checks import did_you_mean
from .catalog import CONTROLLER_KINDS
from .files import write_text
from .options import SCENARIO_FIELDS
from .scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

SUFFIXES = (".json", ".toml")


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
        raise ValueError(f"scenario file {str(p)!r} cannot be read: {getattr(e, 'strerror', None) or e}") from None
    try:
        data = json.loads(text) if p.suffix.lower() == ".json" else tomllib.loads(text)
    except ValueError as e:  # JSONDecodeError, TOMLDecodeError
        raise ValueError(f"scenario file {str(p)!r} is not valid {p.suffix[1:].upper()}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(
            f"scenario file {str(p)!r} must hold one table (object) of Scenario keys, got {type(data).__name__}"
        )
    return data


def scenario_toml(scenario: Scenario) -> str:
    """Every key of ``scenario.to_dict()`` as TOML text that :func:`load_scenario` reads back
    to an equal Scenario (floats written with ``repr``, so they round-trip exactly)."""
    d = scenario.to_dict()
    tables = {k: d.pop(k) for k in ("graph", "reference", "disturbance", "quantizer")}
    agents = d.pop("agents")
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items()]
    graph = tables.pop("graph")
    lines += [
        "",
        "[graph]",
        "adjacency = [",
        *[f"    {_toml_value(row)}," for row in graph["adjacency"]],
        "]",
        f"pinning = {_toml_value(graph['pinning'])}",
    ]
    for a in agents:
        lines += ["", "[[agents]]", *[f"{k} = {_toml_value(v)}" for k, v in a.items()]]
    for name, t in tables.items():
        lines += ["", f"[{name}]", *[f"{k} = {_toml_value(v)}" for k, v in t.items()]]
    return "\n".join(lines) + "\n"


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return repr(v)  # int, or a finite float (a Scenario holds no others)


def on_top(base: Scenario, keys: dict) -> Scenario:
    """``base`` with Scenario keys (in the form ``to_dict`` writes) applied on top of it: a table
    (``disturbance = {bound = 0.5}``) merges into base's table, any other value replaces the field."""
    if not keys:
        return base
    d = base.to_dict()
    d.update({k: {**d[k], **v} if isinstance(v, dict) and isinstance(d.get(k), dict) else v for k, v in keys.items()})
    return Scenario.from_dict(d)


def load_scenario(path) -> tuple[Scenario, dict]:
    """(Scenario, controller table) from a scenario file; the table is {} when absent.

    The controller table is checked for its ``kind`` only; its gains are checked by the
    controller that receives them.
    """
    data = read_table(path)
    allowed = [*SCENARIO_FIELDS, "controller", "task"]
    unknown = sorted(map(str, set(data) - set(allowed)))
    if unknown:
        raise ValueError(
            f"scenario file {str(path)!r}: unknown key(s) {unknown}{did_you_mean(unknown, allowed)}; "
            f"allowed: {sorted(allowed)} (task: a task of the suite to start from; "
            "controller: a table with the K-filter's kind and gains)"
        )
    controller = data.pop("controller", {})
    if not isinstance(controller, dict):
        raise ValueError(f"scenario file {str(path)!r}: controller must be a table, got {type(controller).__name__}")
    kind = controller.get("kind", "paper")
    if kind not in CONTROLLER_KINDS:
        raise ValueError(
            f"scenario file {str(path)!r}: controller.kind must be one of {list(CONTROLLER_KINDS)}, got {kind!r}"
        )
    try:
        if "task" in data:  # a task of the suite, the other keys on top
            scenario = on_top(tasks.get_task(data.pop("task")).scenario, data)
        else:
            scenario = Scenario.from_dict(data)
    except (TypeError, ValueError) as e:
        raise ValueError(f"scenario file {str(path)!r}: {e}") from None
    return scenario, dict(controller, kind=kind)


def task_file_text(name: str) -> str:
    """The scenario file (TOML) of a task: its purpose as a comment, then every Scenario key."""
    t = tasks.get_task(name)
    head = (
        f"# consensus_tracking_{tasks.SUITE_VERSION} task {name!r}: {t.purpose}.\n"
        f"# Written by `mas-quant-env tasks --write DIR`; frozen (a change is a new env version).\n"
        f"# K-filter: {t.kfilter}.\n"
    )
    return head + scenario_toml(t.scenario)


def write_task_files(folder) -> list:
    """Write ``<folder>/<name>.toml`` for every task; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in tasks.TASK_NAMES:
        p = folder / f"{name}.toml"
        write_text(p, task_file_text(name))
        paths.append(p)
    return paths
