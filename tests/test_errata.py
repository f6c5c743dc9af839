"""The errata page docs/errata.md and the errata tags the code cites.

The code cites the paper's errata by tag where it follows a resolution ("errata E11", "(E25)",
"E16-E18"). The tags are explained on the documentation page docs/errata.md, one entry per
tag. These tests check the page's structure and that every tag cited anywhere in the sources
has an entry there, so that a new citation of an unknown tag (or a renumbered one) fails.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "errata.md"
N_TAGS = 28
LABELS = ("**The paper writes**", "**Why not as written**", "**What the code does**", "**Where**")
#: (section heading prefix, tags in it), in page order, as in the errata list
SECTIONS = (
    ("Quantizer", range(1, 3)),
    ("Filters and estimation", range(3, 5)),
    ("Step 1", range(5, 10)),
    ("Step 2", range(10, 16)),
    ("Section 4", range(16, 25)),
    ("Implementation in discrete time", range(25, 29)),
)

# ----------------------------------------------------------------------------- page parsing

HEADING_RE = re.compile(r"^(#{1,6}) (.*)$")
ENTRY_RE = re.compile(r"^### E(\d+): (\S.*) \((.+)\)$")
TARGET_RE = re.compile(r"^\((errata-e(\d+))\)=$")
ANY_TARGET_RE = re.compile(r"^\(([^()\s]+)\)=\s*$")


def page_lines() -> list[str]:
    return PAGE.read_text(encoding="utf-8").splitlines()


def page_entries(lines: list[str]) -> list[tuple[int, int, str]]:
    """(tag, first line index, body text) of every entry: from its heading to the next heading
    (the next entry's target line excluded)."""
    heads = [k for k, ln in enumerate(lines) if HEADING_RE.match(ln)]
    out = []
    for n, k in enumerate(heads):
        m = ENTRY_RE.match(lines[k])
        if not m:
            continue
        end = heads[n + 1] if n + 1 < len(heads) else len(lines)
        body = [ln for ln in lines[k + 1 : end] if not ANY_TARGET_RE.match(ln)]
        out.append((int(m.group(1)), k, "\n".join(body)))
    return out


def documented_tags() -> set[int]:
    return {tag for tag, _, _ in page_entries(page_lines())}


# ----------------------------------------------------------------------------- the scanner

#: E<digits> as a whole word, optionally a range "E16-E18" / "E1–E28" (the second E optional)
TAG_RE = re.compile(r"(?<![\w.])E(\d+)(?:[ \t]?[-\u2013][ \t]?E?(\d+))?(?!\w)")
#: linter directives (noqa) name pycodestyle codes, three digits, which are not the paper's tags
NOQA_RE = re.compile(r"noqa\b\s*:?\s*[A-Z]+\d+(?:\s*,\s*[A-Z]+\d+)*")


def _expand(m: re.Match) -> list[int]:
    a = int(m.group(1))
    if m.group(2) is None:
        return [a]
    b = int(m.group(2))
    return list(range(a, b + 1)) if a <= b else [a, b]  # a reversed range: check both ends


def _cited_in_context(line: str, m: re.Match, prev: str) -> bool:
    """Is the tag match ``m`` in ``line`` a citation (the line does not say "errata")?

    The forms the code uses without the word: inside parentheses "(E1)", "(eq. 2, E1)",
    "(cyclic: see E28)", or closing a group opened on the line before ("errata\\n  E28)");
    after a comma or slash in a list ("(20), (29), E11", "E3/E5"); opening a comment
    ("# E27: ..."); quoted in a test ("E28"); or at the start of a line whose previous line
    ends with "errata". Only tags of at most two digits: pycodestyle's codes have three."""
    if any(len(g) > 2 for g in m.groups() if g):
        return False
    before, after = line[: m.start()], line[m.end() :]
    if before.count("(") > before.count(")") or after.startswith(")"):
        return True
    if re.search(r"[,/]\s*$", before) or re.search(r"#\s*$", before):
        return True
    if before[-1:] in ("'", '"') and after[:1] in ("'", '"'):
        return True
    return bool(re.search(r"errata\W*$", prev, re.I)) and not re.search(r"[^\s#*>|]", before)


def citations(text: str) -> list[tuple[int, int]]:
    """(line number, tag) of every errata citation in ``text``, ranges expanded."""
    out = []
    prev = ""
    for no, raw in enumerate(text.splitlines(), 1):
        line = NOQA_RE.sub("", raw)
        says_errata = re.search(r"errata", line, re.I) is not None
        for m in TAG_RE.finditer(line):
            if says_errata or _cited_in_context(line, m, prev):
                out.extend((no, tag) for tag in _expand(m))
        prev = line
    return out


SOURCE_GLOBS = (
    "README.md",
    "CHANGELOG.md",
    "docs/**/*.md",
    "mas_quant_env/**/*.py",
    "baselines/**/*.py",
    "baselines/**/*.toml",
    "examples/**/*.py",
    "examples/**/*.toml",
    "tests/**/*.py",
)
SKIP_DIRS = {".git", ".venv", "venv", "__pycache__", "_build", "node_modules", "build", "dist"}


def source_files() -> list[Path]:
    """The repository's text sources that may cite a tag (not the errata page itself, nor the
    generated docs/_build and docs/tasks folders)."""
    files = set()
    for pattern in SOURCE_GLOBS:
        for p in ROOT.glob(pattern):
            rel = p.relative_to(ROOT)
            if not p.is_file() or p == PAGE or SKIP_DIRS & set(rel.parts[:-1]):
                continue
            if rel.parts[:2] == ("docs", "tasks") or any(s.endswith(".egg-info") for s in rel.parts):
                continue
            files.add(p)
    return sorted(files)


def undocumented(texts: dict[str, str], documented: set[int]) -> list[str]:
    """``path:line: E<n>`` for every citation in ``texts`` (path -> text) of a tag that has no
    entry among ``documented``."""
    return [
        f"{path}:{no}: E{tag}"
        for path, text in sorted(texts.items())
        for no, tag in citations(text)
        if tag not in documented
    ]


def repo_texts() -> dict[str, str]:
    return {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8", errors="replace") for p in source_files()}


# ----------------------------------------------------------------------------- page tests


def test_page_entries_are_e1_to_e28_once_in_order_with_targets():
    lines = page_lines()
    entries = page_entries(lines)
    assert [tag for tag, _, _ in entries] == list(range(1, N_TAGS + 1))
    for tag, k, _ in entries:
        assert k > 0 and TARGET_RE.match(lines[k - 1]), f"E{tag}: no target line right above"
        assert TARGET_RE.match(lines[k - 1]).group(2) == str(tag), f"E{tag}: target of another tag"
    targets = [m.group(1) for ln in lines if (m := ANY_TARGET_RE.match(ln))]
    assert len(targets) == len(set(targets)) == N_TAGS  # one target per entry, no duplicates
    for k, ln in enumerate(lines):  # every target sits on an entry heading
        if ANY_TARGET_RE.match(ln):
            assert k + 1 < len(lines) and ENTRY_RE.match(lines[k + 1]), f"line {k + 1}: stray target"


def test_page_headings_and_sections():
    lines = page_lines()
    heads = [(len(m.group(1)), m.group(2)) for ln in lines if (m := HEADING_RE.match(ln))]
    assert heads[0] == (1, "Errata: where the code departs from the paper")
    assert lines[0].startswith("# Errata") and [lvl for lvl, _ in heads].count(1) == 1
    prev = 1
    for lvl, text in heads:  # no level skipped; every ### is an entry
        assert lvl <= prev + 1 and lvl <= 3, f"heading level {lvl}: {text}"
        if lvl == 3:
            assert re.match(r"E\d+: ", text), text
        prev = lvl
    section, tags = None, {}
    for lvl, text in heads:
        if lvl == 2:
            section = text
            tags[section] = []
        elif lvl == 3:
            tags[section].append(int(re.match(r"E(\d+)", text).group(1)))
    assert len(tags) == len(SECTIONS)
    for (name, got), (prefix, want) in zip(tags.items(), SECTIONS):
        assert name.startswith(prefix) and got == list(want), (name, got)


def test_every_entry_has_the_four_labelled_parts():
    for tag, _, body in page_entries(page_lines()):
        pos = [body.find(label) for label in LABELS]
        assert all(p >= 0 for p in pos), f"E{tag}: missing {[l for l, p in zip(LABELS, pos) if p < 0]}"
        assert pos == sorted(pos), f"E{tag}: parts out of order"
        assert all(body.count(label) == 1 for label in LABELS), f"E{tag}: a part twice"
        nonblank = [ln for ln in body.splitlines() if ln.strip()]
        assert 4 <= len(nonblank) <= 18, f"E{tag}: {len(nonblank)} lines, keep entries short"


def test_page_links_resolve_and_page_cites_nothing_else():
    text = PAGE.read_text(encoding="utf-8")
    targets = {m.group(1) for ln in text.splitlines() if (m := ANY_TARGET_RE.match(ln))}
    for link in re.findall(r"\]\((errata-e\d+)\)", text):
        assert link in targets, link
    assert not re.search(r"\bissues?\s*#?\d", text, re.I)
    assert not re.search(r"<[a-zA-Z/][^>]*>", text)  # no raw HTML


def _defined(path: Path, dotted: str) -> bool:
    src = path.read_text(encoding="utf-8")
    return all(re.search(rf"^\s*(?:def|class) {re.escape(part)}\b", src, re.M) for part in dotted.split("."))


def test_where_parts_name_existing_files_functions_and_tests():
    test_names = set()
    for p in (ROOT / "tests").glob("**/*.py"):
        test_names |= set(re.findall(r"^def (test_\w+)", p.read_text(encoding="utf-8"), re.M))
    for tag, _, body in page_entries(page_lines()):
        where = body[body.find("**Where**") :]
        for span in re.findall(r"`([^`]+)`", where, re.S):
            span = " ".join(span.split())
            m = re.fullmatch(r"([\w./-]+\.(?:py|md|toml))(?:: (.+))?", span)
            if m:
                path = ROOT / m.group(1)
                assert path.is_file(), f"E{tag}: {m.group(1)} does not exist"
                for name in (m.group(2) or "").split(","):
                    if name.strip():
                        assert _defined(path, name.strip()), f"E{tag}: {name.strip()} not in {m.group(1)}"
            elif re.fullmatch(r"test_\w+", span):
                assert span in test_names, f"E{tag}: no test {span}"


# ----------------------------------------------------------------------------- citation tests


def test_every_tag_cited_in_the_sources_has_an_entry():
    texts = repo_texts()
    assert "README.md" in texts and "mas_quant_env/quantizer.py" in texts
    cited = {tag for text in texts.values() for _, tag in citations(text)}
    assert {1, 2, 8, 11, 20, 25, 26, 27, 28} <= cited  # the scanner sees the real citations
    assert undocumented(texts, documented_tags()) == []


@pytest.mark.parametrize(
    "text, tags",
    [
        ("    # follows errata E" + "11 and the E" + "7 form", [11, 7]),
        ("q = 0.0  # Q^- = 0 before t = 0 (E" + "1)", [1]),
        ("Q^{k-1} = qm (E" + "25), then quantized once with memory (eq. 2, E" + "1)", [25, 1]),
        ("defaults are the Section 4 values (errata E" + "16-E" + "18).", [16, 17, 18]),
        ("resolutions (E" + "1\u2013E" + "3, kept ...)", [1, 2, 3]),
        ("    # E" + "27: |u_4| reaches about 1e5", [27]),
        ("# T_ij2 = T_ij1 - ... (20), (29), E" + "11", [11]),
        ("x = A + E3/E" + "5 (errata)", [3, 5]),
        ('with pytest.raises(ValueError, match="E' + '28"):', [28]),
        ('    assert "E' + '28" in get_task("cyclic").kfilter', [28]),
        ('    """Directed ring (cyclic: see E' + '28)."""', [28]),
        ("import torch  # noqa: E" + "402,F401  (registers the id)", []),
        ("f = lambda x: x  # noqa: E" + "731", []),
        ('ignore = ["E' + '731"]', []),
        ("# eta' = A eta + E" + "2 phi Q  (eq. 3)", []),  # the matrix E_2 of eq. (3), not a tag
        ("x = 1E" + "10; y = E" + "2E; z = errata-e" + "11", []),
    ],
)
def test_scanner_on_synthetic_lines(text, tags):
    assert [tag for _, tag in citations(text)] == tags


def test_scanner_follows_a_citation_across_a_line_break():
    text = "`ring` (cyclic: the controller is ill-posed there, errata\n  E" + "28), `star`\n"
    assert citations(text) == [(2, 28)]
    text = "as listed in the errata\nE" + "12 and the rest\n"
    assert citations(text) == [(2, 12)]


def test_a_new_citation_of_an_unknown_tag_fails():
    documented = documented_tags()
    texts = repo_texts()
    texts["mas_quant_env/new_module.py"] = "x = 1\ny = 2  # errata E" + "31\n"
    texts["docs/new_page.md"] = "The loop (E" + "29) and (errata E" + "0).\n"
    # the expected messages are built from numbers so that this file cites no unknown tag itself
    assert undocumented(texts, documented) == [
        f"docs/new_page.md:1: E{29}",
        f"docs/new_page.md:1: E{0}",
        f"mas_quant_env/new_module.py:2: E{31}",
    ]
    range_text = "# errata E" + "27-E" + "30"
    assert undocumented({"a.py": range_text}, documented) == [f"a.py:1: E{n}" for n in (29, 30)]
