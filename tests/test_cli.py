"""The core command line: every bad input gets one line on stderr and exit code 2, before any work."""

import pytest

from mas_quant_env.cli import main

CYCLIC = """
[graph]
adjacency = [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]]
pinning = [1, 0, 0, 0]
"""

FILES = {
    "bad_syntax.toml": "dt = = 1",
    "bad_key.toml": "bogus = 1",
    "bad_value.toml": "dt = -1.0",
    "list.json": "[1, 2]",
    "cyclic.toml": CYCLIC,
    "bad_controller.toml": "[controller]\nkind = 'fast'",
    "unknown_gain.toml": "[controller]\nkind = 'paper'\nwarp = 9",
    "bad_gain.toml": "[controller]\nkind = 'paper'\ntau = -2",
    "scenario.txt": "dt = 0.01",
}

BAD = (
    [
        ["simulate", "--tau", "0"],
        ["simulate", "--tau", "-1"],
        ["simulate", "--tau", "nan"],
        ["simulate", "--tau", "inf"],
        ["simulate", "--tau", "abc"],
        ["simulate", "--horizon", "0"],
        ["simulate", "--horizon", "-5"],
        ["simulate", "--horizon", "nan"],
        ["simulate", "--dt", "0"],
        ["simulate", "--tol", "0"],
        ["simulate", "--out-dt", "0"],
        ["simulate", "--dt", "1e9"],
        ["simulate", "--horizon", "1e-9"],
        ["simulate", "--controller", "fast"],
        ["simulate", "--bogus"],
        ["simulate", "--csv", "no/dir/x.csv"],
        ["simulate", "--plot", "no/dir/x.png"],
        ["simulate", "--csv", "."],
        ["open-loop", "--horizon", "-1"],
        ["open-loop", "--horizon", "nan"],
        ["open-loop", "--horizon", "0"],
        ["open-loop", "--horizon", "1e-9"],
        ["open-loop", "--scenario", "missing.toml"],
        ["simulate", "--scenario", "missing.json"],
        ["nonsense"],
        [],
    ]
    + [
        ["open-loop", "--scenario", name]
        for name in (
            "bad_syntax.toml",
            "bad_key.toml",
            "bad_value.toml",
            "list.json",
            "bad_controller.toml",
            "scenario.txt",
        )
    ]
    + [["simulate", "--scenario", name] for name in ("cyclic.toml", "unknown_gain.toml", "bad_gain.toml")]
)


@pytest.fixture
def files(tmp_path, monkeypatch):
    for name, text in FILES.items():
        (tmp_path / name).write_text(text)
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize("argv", BAD, ids=" ".join)
def test_bad_input_is_one_line_and_exit_2(argv, files, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "error:" in lines[0]


def test_bad_input_names_the_option(files, capsys):
    for argv, word in [
        (["simulate", "--tau", "0"], "--tau"),
        (["simulate", "--csv", "no/dir/x.csv"], "--csv"),
        (["open-loop", "--scenario", "bad_value.toml"], "dt"),
        (["simulate", "--scenario", "cyclic.toml"], "E28"),
    ]:
        with pytest.raises(SystemExit):
            main(argv)
        assert word in capsys.readouterr().err


def test_scenario_file_runs(capsys):
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "scenarios" / "paper_section4.toml"
    assert main(["open-loop", "--scenario", str(example), "--horizon", "0.5"]) == 0
    assert "paper_section4.toml" in capsys.readouterr().out
    assert main(["simulate", "--scenario", str(example), "--practical", "--dt", "0.01", "--horizon", "0.5"]) == 0
