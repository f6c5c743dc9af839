"""TOML files of the baselines: reading (``tomllib``, ``tomli`` on Python 3.10), ``key=value``
overrides, writing, and the built-in configs shipped in the package.

Every config field can be overridden from the command line with ``key=value``; dotted keys
reach into tables (``algo_kwargs.learning_rate=1e-3``, ``scenario.theta_spread=0.3``) and
values are read as TOML values (``seeds=[1,2,3]``, ``normalize=false``), falling back to a
plain string.

Built-in configs are the package data ``configs/*.toml``, read through
:mod:`importlib.resources`, so they are found in an installed (non-editable, even zipped)
package whatever name it is installed under; :func:`resolve_config_path` accepts a path or a bare
name such as ``ppo``.
"""

from __future__ import annotations

import copy
import json
import math
from importlib import resources
from pathlib import Path

from .errors import ConfigError

try:
    import tomllib
except ImportError:  # Python 3.10: the same parser as the tomli distribution
    import tomli as tomllib


def config_dir():
    """The built-in configs folder (a :class:`importlib.resources.abc.Traversable`)."""
    return resources.files(__package__).joinpath("configs")


def builtin_configs() -> list[str]:
    """Names of the built-in configs (``ppo``, ``sac``...)."""
    return sorted(f.name[:-5] for f in config_dir().iterdir() if f.name.endswith(".toml"))


def resolve_config_path(name_or_path):
    """A config file: an existing path, or a built-in name (``"ppo"`` or ``"ppo.toml"``).

    Returns
    -------
    pathlib.Path or importlib.resources.abc.Traversable
        Something with ``read_bytes()``.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    builtin = config_dir().joinpath(p.name if p.suffix == ".toml" else f"{p.name}.toml")
    if builtin.is_file():
        return builtin
    if p.exists():
        raise ConfigError(f"config {str(name_or_path)!r} is a folder, not a TOML file")
    raise ConfigError(
        f"config {str(name_or_path)!r} is neither a file nor a built-in config; built-in: {builtin_configs()}"
    )


def read_toml(path) -> dict:
    """The table of a TOML file or built-in config (see :func:`resolve_config_path`)."""
    src = resolve_config_path(path)
    try:
        return tomllib.loads(src.read_bytes().decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from exc
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from exc


def parse_value(text: str):
    """A TOML value (``3``, ``1e-3``, ``true``, ``[1, 2]``, ``"x"``), else the raw string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides) -> dict:
    """Return a copy of ``data`` with ``key=value`` strings applied (dotted keys nest)."""
    out = copy.deepcopy(data)
    for item in overrides or ():
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like key=value (e.g. seed=3)")
        key, value = item.split("=", 1)
        parts = [k.strip() for k in key.strip().split(".")]
        if not all(parts):
            raise ConfigError(f"override {item!r}: empty key component")
        node = out
        for k in parts[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise ConfigError(f"override {item!r}: {k!r} is not a table")
            node = nxt
        node[parts[-1]] = parse_value(value.strip())
    return out


def deep_merge(a: dict, b: dict) -> dict:
    """``a`` updated by ``b``, tables merged recursively (copies, inputs unchanged)."""
    out = copy.deepcopy(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def dump_toml(data: dict) -> str:
    """Serialize nested dicts of str/int/float/bool/lists (the config subset) to TOML."""
    lines: list[str] = []

    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if math.isnan(v):
                return "nan"
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{_key(k)} = {scalar(x)}" for k, x in v.items()) + "}"
        if v is None:
            raise ConfigError("TOML has no null: leave the key out instead of None")
        raise ConfigError(f"cannot write {type(v).__name__} to TOML")

    def table(prefix, d):
        plain = {k: v for k, v in d.items() if not isinstance(v, dict)}
        sub = {k: v for k, v in d.items() if isinstance(v, dict)}
        if prefix and (plain or not sub):
            lines.append(f"[{prefix}]")
        for k, v in plain.items():
            lines.append(f"{_key(k)} = {scalar(v)}")
        if plain:
            lines.append("")
        for k, v in sub.items():
            table(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    table("", _drop_none(data))
    return "\n".join(lines).rstrip() + "\n"


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def _drop_none(d):
    if isinstance(d, dict):
        return {k: _drop_none(v) for k, v in d.items() if v is not None}
    return d
