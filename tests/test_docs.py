"""Every Python code block of README.md and the documentation pages runs.

Each ```python block is executed in a fresh namespace, in a temporary working folder. HTML
comments on the lines directly above a fence adjust it:

- ``<!-- docs-test: requires: mod1, mod2 -->``: skipped unless every module imports;
- ``<!-- docs-test: replace: OLD => NEW -->``: run with ``OLD`` replaced by ``NEW`` (a smaller
  budget for a block that would train for minutes; one line per replacement, each must match);
- ``<!-- docs-test: skip: reason -->``: not run (e.g. it needs a cluster).
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: generated or build folders of docs/ whose pages are not hand-written
SKIP_DIRS = {"_build", "tasks"}
MARKER = re.compile(r"^<!--\s*docs-test:\s*(\w+):\s*(.*?)\s*-->\s*$")
FENCE = re.compile(r"^(`{3,})(\w*)")


def doc_pages() -> list[Path]:
    pages = [ROOT / "README.md"]
    for p in sorted((ROOT / "docs").rglob("*.md")):
        if not SKIP_DIRS & set(p.relative_to(ROOT / "docs").parts[:-1]):
            pages.append(p)
    return pages


def code_blocks(text: str) -> list[dict]:
    """The fenced blocks of ``text``: language, first line number, code and the docs-test markers
    directly above the fence."""
    lines = text.splitlines()
    blocks, k = [], 0
    while k < len(lines):
        m = FENCE.match(lines[k].strip())
        if not m:
            k += 1
            continue
        fence, lang, start = m.group(1), m.group(2), k
        markers, j = [], k - 1
        while j >= 0 and MARKER.match(lines[j].strip()):
            markers.insert(0, MARKER.match(lines[j].strip()).groups())
            j -= 1
        k += 1
        body = []
        while k < len(lines) and lines[k].strip() != fence:
            body.append(lines[k])
            k += 1
        blocks.append({"lang": lang, "line": start + 1, "code": "\n".join(body) + "\n", "markers": markers})
        k += 1
    return blocks


def prepared(block: dict) -> tuple[str | None, str]:
    """The code to run with its replacements applied, or None and the reason to skip it."""
    code = block["code"]
    for kind, arg in block["markers"]:
        if kind == "skip":
            return None, arg
        if kind == "requires":
            missing = [m.strip() for m in arg.split(",") if importlib.util.find_spec(m.strip()) is None]
            if missing:
                return None, f"needs {', '.join(missing)}"
        elif kind == "replace":
            old, sep, new = arg.partition(" => ")
            if not sep or old not in code:
                raise AssertionError(f"replace marker {arg!r} does not match the block")
            code = code.replace(old, new)
        else:
            raise AssertionError(f"unknown docs-test marker {kind!r}")
    return code, ""


def python_blocks():
    for page in doc_pages():
        for b in code_blocks(page.read_text(encoding="utf-8")):
            if b["lang"] == "python":
                yield pytest.param(page, b, id=f"{page.relative_to(ROOT).as_posix()}:{b['line']}")


@pytest.mark.parametrize("page, block", list(python_blocks()))
def test_code_block_runs(page, block, tmp_path, monkeypatch, sb3_log_in_tmp_path):
    code, reason = prepared(block)
    if code is None:
        pytest.skip(reason)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace = {"__name__": "__main__"}
    exec(compile(code, f"{page.name}:{block['line']}", "exec"), namespace)


def test_every_page_has_been_collected():
    """The README and the hand-written pages are all scanned, and the README has code to run."""
    pages = {p.relative_to(ROOT).as_posix() for p in doc_pages()}
    assert {"README.md", "docs/getting_started.md", "docs/index.md"} <= pages
    assert any(b["lang"] == "python" for b in code_blocks((ROOT / "README.md").read_text(encoding="utf-8")))


def test_markers_are_parsed():
    text = (
        "<!-- docs-test: requires: no_such_module_xyz -->\n```python\nraise SystemExit\n```\n"
        "<!-- docs-test: replace: 10 => 2 -->\n<!-- docs-test: replace: a => b -->\n```python\na = 10\n```\n"
        "```bash\necho\n```\n"
    )
    first, second, third = code_blocks(text)
    assert prepared(first) == (None, "needs no_such_module_xyz")
    assert prepared(second) == ("b = 2\n", "")
    assert third["lang"] == "bash" and third["markers"] == []
    with pytest.raises(AssertionError, match="does not match"):
        prepared({"code": "x = 1\n", "markers": [("replace", "y => z")]})


def test_the_version_is_one_number_everywhere():
    """pyproject.toml, the package, CITATION.cff and the citation page name the same version."""
    import mas_quant_env

    version = mas_quant_env.__version__
    pyproject = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert re.search(rf'^version = "{re.escape(version)}"$', pyproject, re.M), "pyproject.toml"
    assert re.search(rf"^version: {re.escape(version)}$", (ROOT / "CITATION.cff").read_text(encoding="utf-8"), re.M)
    assert f"version = {{{version}}}" in (ROOT / "docs" / "citation.md").read_text(encoding="utf-8")
