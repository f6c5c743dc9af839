"""The documentation's generated task cards (docs/_ext/mqe_docgen.py) agree with the code.

One card per task of the suite and one for consensus_tracking_v0, each with an observation
table whose rows and bounds are those of the real observation space, the cyclic task's refusal
of the K-filter design, valid PNG figures, and a second generation that rewrites nothing.
"""

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from mas_quant_env import consensus_tracking_v0, consensus_tracking_v1
from mas_quant_env.tasks import TASK_NAMES

ROOT = Path(__file__).resolve().parents[1]
EXT = ROOT / "docs" / "_ext" / "mqe_docgen.py"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _load_docgen():
    spec = importlib.util.spec_from_file_location("mqe_docgen_under_test", EXT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def docgen():
    return _load_docgen()


@pytest.fixture(scope="module")
def generated(docgen, tmp_path_factory):
    src = tmp_path_factory.mktemp("docs_src")
    # an errata page that defines E28's target (not E25's): only the defined one becomes a link
    (src / "errata.md").write_text("# Errata\n\n(errata-e28)=\n## E28\n\nCyclic graphs.\n", encoding="utf-8")
    paths = docgen.generate(src)
    return src, paths


def _cards():
    return [(name, consensus_tracking_v1.parallel_env(task=name)) for name in TASK_NAMES] + [
        ("v0", consensus_tracking_v0.parallel_env())
    ]


def _section(text: str, title: str) -> str:
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert m, f"no section {title!r}"
    return m.group(1)


def _table_rows(section: str) -> list:
    """Body rows of the first Markdown table of ``section``, as lists of cells."""
    lines = [l for l in section.splitlines() if l.startswith("|")]
    return [[c.strip() for c in l.strip().strip("|").split("|")] for l in lines[2:]]


def test_every_task_and_v0_has_a_card_and_a_graph(generated):
    src, paths = generated
    tasks = src / "tasks"
    for name in (*TASK_NAMES, "v0"):
        card = tasks / f"{name}.md"
        assert card in paths and card.is_file()
        text = card.read_text(encoding="utf-8")
        assert f"![communication graph of {name}]({name}_graph.png)" in text
        for ref in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text):  # every image a card names exists
            assert (card.parent / ref).resolve().is_file(), ref
    index = (tasks / "index.md").read_text(encoding="utf-8")
    toctree = re.search(r"```\{toctree\}\n(.*?)```", index, re.S).group(1)
    entries = [l for l in toctree.splitlines() if l and not l.startswith(":")]
    assert entries == [*TASK_NAMES, "v0"]


@pytest.mark.parametrize("name, env", _cards(), ids=[n for n, _ in _cards()])
def test_observation_table_matches_the_space(generated, name, env):
    src, _ = generated
    text = (src / "tasks" / f"{name}.md").read_text(encoding="utf-8")
    box = env.observation_space(env.possible_agents[0])
    rows = _table_rows(_section(text, "Observation"))
    assert len(rows) == box.shape[0]
    for k, row in enumerate(rows):
        index, entry, _, low, high = row
        assert int(index) == k
        assert entry.strip("`") == env.observation_names[k]
        assert np.float32(float(low)) == box.low[k], (k, low, box.low[k])
        assert np.float32(float(high)) == box.high[k], (k, high, box.high[k])
    assert f"| Observation shape | {box.shape}" in text
    assert f"| State shape | {env.state_space.shape}" in text
    # headings start at "#" and never skip a level (sphinx -W would warn)
    levels = [len(m.group(1)) for m in re.finditer(r"^(#+) ", text, re.M)]
    assert levels[0] == 1 and all(b - a <= 1 for a, b in zip(levels, levels[1:]))


def test_cyclic_task_refuses_the_kfilter_and_acyclic_ones_apply(generated):
    src, _ = generated
    for name in (*TASK_NAMES, "v0"):
        text = (src / "tasks" / f"{name}.md").read_text(encoding="utf-8")
        controller = _section(text, "Reference controller")
        acyclic = (
            consensus_tracking_v1.parallel_env(task=name).graph.is_acyclic()
            if name != "v0"
            else consensus_tracking_v0.parallel_env().graph.is_acyclic()
        )
        if acyclic:
            assert controller.lstrip().startswith("**Applies.**") and "practical_v1" in controller
        else:
            assert controller.lstrip().startswith("**Refused.**")
            assert "{ref}`errata E28 <errata-e28>`" in controller  # the target exists: a link
            assert "errata E25" in controller and "<errata-e25>" not in controller  # it does not: text
    assert "cyclic" in TASK_NAMES
    assert "refused" in (src / "tasks" / "index.md").read_text(encoding="utf-8")


def test_no_tracker_references_in_generated_text(generated):
    src, paths = generated
    for path in paths:
        if path.suffix == ".md":
            assert not re.search(r"\bissues?\s*#?\s*\d", path.read_text(encoding="utf-8"), re.I), path


def test_figures_are_nonempty_pngs(generated):
    src, paths = generated
    pngs = [p for p in paths if p.suffix == ".png"]
    assert src / "img" / "generated" / "quantizer_characteristic.png" in pngs
    assert len(pngs) == len(TASK_NAMES) + 2  # one graph per card and the quantizer
    for p in pngs:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 1000, p


def test_second_generation_rewrites_nothing(docgen, generated):
    src, paths = generated
    before = {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in paths}
    again = docgen.generate(src)
    assert sorted(again) == sorted(paths)
    assert {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in paths} == before


def test_command_line_errors_are_one_line(docgen, capsys, tmp_path):
    for argv in (["--out", str(tmp_path), "--bogus"], ["--out", str(tmp_path / "missing")]):
        with pytest.raises(SystemExit) as e:
            docgen.main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "error:" in err


def test_committed_cards_are_what_the_code_generates(docgen, tmp_path):
    """docs/tasks/*.md are committed (readable where the site is not built) and cannot drift:
    they equal what the generator writes from the current code and docs/leaderboard.json."""
    docs = ROOT / "docs"
    for name in ("errata.md", "leaderboard.md", "leaderboard.json"):  # what the cards link and read
        (tmp_path / name).write_bytes((docs / name).read_bytes())
    written = [p for p in docgen.generate(tmp_path) if p.suffix == ".md"]
    assert written
    for p in written:
        committed = docs / p.relative_to(tmp_path)
        assert committed.is_file(), f"{committed} is not committed: run python docs/_ext/mqe_docgen.py --out docs"
        assert committed.read_text(encoding="utf-8") == p.read_text(encoding="utf-8"), (
            f"{committed} is stale: run python docs/_ext/mqe_docgen.py --out docs"
        )
