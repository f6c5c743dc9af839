"""The project's modules form a one-way stack: no import cycle inside mas_quant_env/ or baselines/.

Every import statement counts, also those inside functions (a function-local import is how a
cycle hides). ``from package import name`` is an edge to ``package.name`` when that is a module,
else to the package's ``__init__``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mas_quant_env", "baselines")
#: installed name -> folder (baselines/ installs as mas_quant_baselines): absolute imports count too
INSTALLED_AS = {"mas_quant_baselines": "baselines"}


def _folder_name(module: str) -> str:
    top, dot, rest = module.partition(".")
    return INSTALLED_AS.get(top, top) + dot + rest


def _modules() -> dict:
    mods = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            if is_pkg:
                parts = parts[:-1]
            mods[".".join(parts)] = (path, is_pkg)
    return mods


def _edges(mods: dict) -> dict:
    graph = {}
    for name, (path, is_pkg) in mods.items():
        package = name if is_pkg else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets.update(_folder_name(a.name) for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = _folder_name(node.module or "")
                for a in node.names:
                    sub = f"{src}.{a.name}"
                    targets.add(sub if sub in mods else src)
        graph[name] = sorted(t for t in targets if t in mods and t != name)
    return graph


def _find_cycle(graph: dict):
    state = {}  # 1: on the stack, 2: done

    def visit(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt, stack)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def test_import_graph_has_no_cycle():
    graph = _edges(_modules())
    assert len(graph) > 20  # the walk found the packages
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_core_does_not_import_baselines():
    graph = _edges(_modules())
    offenders = sorted(
        m for m, deps in graph.items() if m.startswith("mas_quant_env") and any(d.startswith("baselines") for d in deps)
    )
    assert not offenders, f"mas_quant_env modules importing baselines: {offenders}"


@pytest.mark.parametrize(
    "graph, cycle",
    [
        ({"a": ["b"], "b": ["c"], "c": ["a"]}, ["a", "b", "c", "a"]),
        ({"a": ["b"], "b": [], "c": ["c2"], "c2": ["c"]}, ["c", "c2", "c"]),
        ({"a": ["b", "c"], "b": ["c"], "c": []}, None),
    ],
)
def test_cycle_finder(graph, cycle):
    assert _find_cycle(graph) == cycle


def test_every_package_folder_is_installed():
    """pyproject lists packages explicitly (baselines/ installs as mas_quant_baselines): each
    folder with an ``__init__.py`` must be in the list, or a wheel would miss it."""
    import sys

    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    folder_of = {name: folder for name, folder in setup["package-dir"].items()}
    installed = set()
    for pkg in setup["packages"]:
        top, _, rest = pkg.partition(".")
        installed.add(Path(folder_of[top], *rest.split(".")) if rest else Path(folder_of[top]))
    found = {p.parent.relative_to(ROOT) for pkg in PACKAGES for p in (ROOT / pkg).rglob("__init__.py")}
    assert found <= installed, sorted(map(str, found - installed))
    for extra in installed - found:  # data-only folders (the built-in configs)
        assert (ROOT / extra).is_dir() and not list((ROOT / extra).glob("*.py")), extra


def test_studies_share_one_module_and_not_each_other():
    """The results study and the leaderboard share :mod:`baselines.study`; neither imports the
    other (what they share lives there)."""
    graph = _edges(_modules())
    pair = ("baselines.run_results", "baselines.leaderboard")
    for a, b in (pair, pair[::-1]):
        assert b not in graph[a], f"{a} imports {b}: move what they share to baselines.study"
        assert "baselines.study" in graph[a]
