"""Faults injected into the long jobs: kill -9 and Ctrl-C during training, a study killed and
run again, writers killed mid-write, a full disk. Each asserts that nothing finished is lost and
nothing incomplete is kept or reported as finished; a resumed training run must end with the
model an uninterrupted run makes, bit for bit.

The kill points are drawn from a seeded generator inside phases found by watching the run
folder (before the first checkpoint, after checkpoint k, while the final files are written),
so that every phase is hit on a fast or a slow machine. What each kill hit is printed
(``pytest -s`` shows it).
"""

from __future__ import annotations

import errno
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from mas_quant_env import files
from mas_quant_env.cli import main as cli_main

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from mas_quant_baselines import checkpoint  # noqa: E402

ENV = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
#: a tiny ppo_v1 run: 24 rollouts of 16 steps x 8 slots, a checkpoint every 2 rollouts
TRAIN = [
    "train",
    "--config",
    "ppo_v1",
    "total_timesteps=3072",
    "n_copies=2",
    "algo_kwargs.n_steps=16",
    "algo_kwargs.batch_size=64",
    "algo_kwargs.n_epochs=2",
    "algo_kwargs.policy_kwargs={net_arch=[16]}",
    "checkpoint_every=256",
    "progress_bar=false",
    "threads=1",
]


def _cli(argv, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mas_quant_env", *argv],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _final(run: Path) -> dict:
    """What a finished run folder holds that must not depend on interruptions: the model's
    tensors (weights and optimizer state), the normalization statistics, the probe actions."""
    out = {}
    with zipfile.ZipFile(run / "model.zip") as z:
        for name in z.namelist():
            if name.endswith(".pth"):
                out[name] = _flat(torch.load(io.BytesIO(z.read(name)), weights_only=False))
    import pickle

    if (run / "vecnormalize.pkl").is_file():
        with open(run / "vecnormalize.pkl", "rb") as fh:
            vn = pickle.load(fh)
        out["obs_rms"] = (vn.obs_rms.mean.tobytes(), vn.obs_rms.var.tobytes(), vn.obs_rms.count)
        out["ret_rms"] = (vn.ret_rms.mean.tobytes(), vn.ret_rms.var.tobytes(), vn.ret_rms.count)
    info = json.loads((run / "train_info.json").read_text())
    out["probe"] = info["probe"]
    out["agent_steps"] = info["agent_steps"]
    return out


def _flat(x):
    if isinstance(x, torch.Tensor):
        return x.detach().numpy().tobytes()
    if isinstance(x, dict):
        return {k: _flat(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_flat(v) for v in x]
    return x


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run (in a process of its own, as the killed ones) and its wall time."""
    run = tmp_path_factory.mktemp("faults") / "reference"
    t0 = time.perf_counter()
    p = _cli([*TRAIN, "--run-dir", str(run)])
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-3000:]
    assert not (run / checkpoint.FOLDER).exists()  # removed once the run is complete
    return run, _final(run), time.perf_counter() - t0


def _wait_for(pred, proc, timeout=300.0) -> bool:
    """Poll until ``pred()`` or the process ends; True if ``pred()`` held first."""
    t_end = time.perf_counter() + timeout
    while time.perf_counter() < t_end:
        if pred():
            return True
        if proc.poll() is not None:
            return pred()
        time.sleep(0.005)
    raise TimeoutError("the training process neither reached the point nor ended")


def _phase(run: Path) -> str:
    if (run / "train_info.json").is_file():
        return "complete"
    ck = checkpoint.latest(run)
    if ck is not None:
        return f"checkpoint {ck.name}" + (", model.zip written" if (run / "model.zip").is_file() else "")
    return "config only" if (run / "config.toml").is_file() else "no run folder"


# which phase to wait for before the random delay: a checkpoint step (agent-steps), or a file
KILL_POINTS = [
    ("start", None),
    ("file", "config.toml"),
    ("checkpoint", 256),
    ("checkpoint", 1280),
    ("checkpoint", 2560),
    ("file", "model.zip"),
]


def test_kill_9_during_training_then_resume_gives_the_uninterrupted_model(reference, tmp_path, capsys):
    ref_run, ref, ref_wall = reference
    rng = random.Random(20261220)
    outcomes = []
    for k, (what, arg) in enumerate(KILL_POINTS):
        run = tmp_path / f"run{k}"
        p = _cli([*TRAIN, "--run-dir", str(run)])
        if what == "start":
            time.sleep(rng.uniform(0.2, 3.0))
        elif what == "checkpoint":
            _wait_for(
                lambda: any(c.name == f"step-{arg}" or int(c.name[5:]) > arg for c in checkpoint.checkpoints(run)), p
            )
        else:
            _wait_for(lambda: (run / arg).is_file(), p)
        time.sleep(rng.uniform(0.0, 0.03))  # a rollout and its update take about 0.04 s here
        p.send_signal(signal.SIGKILL)
        p.communicate()
        hit = _phase(run)
        assert not files.temp_files(run / "model.zip") or hit != "complete"
        if not (run / "config.toml").is_file():  # killed before the folder was made: start it again
            assert cli_main([*TRAIN, "--run-dir", str(run)]) == 0
        else:
            assert cli_main(["train", "--resume", str(run)]) == 0
        outcomes.append((what, arg, hit))
        assert _final(run) == ref, (what, arg, hit)
        assert not (run / checkpoint.FOLDER).exists()
    with capsys.disabled():
        print("\nkill -9 outcomes (wait for, then a random delay; what the folder held when killed):")
        for what, arg, hit in outcomes:
            print(f"  {what} {arg or ''}: {hit}")
    assert sum(h.startswith("checkpoint") for _, _, h in outcomes) >= 3, outcomes


def test_ctrl_c_stops_after_a_checkpoint_and_resume_finishes_the_run(reference, tmp_path):
    _, ref, _ = reference
    run = tmp_path / "run"
    p = _cli([*TRAIN, "--run-dir", str(run)])
    _wait_for(lambda: checkpoint.latest(run) is not None, p)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-3000:]
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert f"mas-quant-env train --resume {run}" in last and "interrupted at" in last, err
    assert checkpoint.latest(run) is not None and not (run / "train_info.json").exists()
    # an interrupted run is not a policy yet: evaluating it says how to finish it
    assert cli_main(["evaluate", str(run), "--out", str(tmp_path / "ev")]) == 2
    assert cli_main(["train", "--resume", str(run)]) == 0
    assert _final(run) == ref
    # resuming a complete run changes nothing
    before = (run / "model.zip").read_bytes()
    assert cli_main(["train", "--resume", str(run)]) == 0
    assert (run / "model.zip").read_bytes() == before


def test_resume_refuses_a_config_and_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert cli_main(["train", "--resume", str(tmp_path), "total_timesteps=10"]) == 2
    assert "drop key=value" in capsys.readouterr().err
    assert cli_main(["train", "--resume", str(tmp_path)]) == 2
    assert "not a run folder (no config.toml)" in capsys.readouterr().err


@pytest.mark.parametrize(
    "config,kw",
    [
        (
            "recurrent_ppo_v1",
            [
                "algo_kwargs.n_steps=16",
                "algo_kwargs.batch_size=32",
                "algo_kwargs.n_epochs=1",
                "policy_kwargs={lstm_hidden_size=8}",
            ],
        ),
        (
            "sac_v1",
            [
                "algo_kwargs.learning_starts=64",
                "algo_kwargs.buffer_size=2000",
                "algo_kwargs.batch_size=32",
                "algo_kwargs.train_freq=4",
                "algo_kwargs.policy_kwargs={net_arch=[16]}",
            ],
        ),
        (  # the residual VecEnv in the checkpoint, and the critic warm-up's record kept
            "residual_pd_v1",
            [
                "algo_kwargs.n_steps=16",
                "algo_kwargs.batch_size=32",
                "algo_kwargs.n_epochs=1",
                "residual.zero_init=true",
                "residual.critic_warmup=64",
            ],
        ),
        (  # an imitation warm start before the first checkpoint: its records kept
            "ppo_v1",
            [
                "algo_kwargs.n_steps=16",
                "algo_kwargs.batch_size=32",
                "algo_kwargs.n_epochs=1",
                'imitation={expert = "pd", rounds = 2, steps_per_round = 8, epochs = 1, critic_warmup = 64}',
            ],
        ),
        (  # a mixture of tasks in the checkpoint
            "ppo_mixture_v1",
            [
                "algo_kwargs.n_steps=8",
                "algo_kwargs.batch_size=16",
                "algo_kwargs.n_epochs=1",
                'mixture={tasks = ["paper", "cyclic"], slots = 8}',
            ],
        ),
    ],
)
def test_resume_is_exact_for_recurrent_off_policy_residual_imitation_and_mixture_runs(
    tmp_path, config, kw, monkeypatch
):
    """In process: the run stops right after its second checkpoint (as a kill there would)."""
    from mas_quant_baselines import sb3
    from mas_quant_baselines.config import TrainConfig, load_config

    kw = [k if not k.startswith("policy_kwargs") else "algo_kwargs." + k for k in kw]
    cfg = load_config(
        TrainConfig, config, ["total_timesteps=640", "n_copies=2", "checkpoint_every=128", "progress_bar=false", *kw]
    )
    ref = sb3.train(cfg, run_dir=tmp_path / "ref", verbose=False)
    real, saved = checkpoint.save, []

    def save_then_die(*a, **k):
        saved.append(real(*a, **k))
        if len(saved) == 2:
            raise SystemExit("killed")
        return saved[-1]

    monkeypatch.setattr(checkpoint, "save", save_then_die)
    with pytest.raises(SystemExit):
        sb3.train(cfg, run_dir=tmp_path / "cut", verbose=False)
    monkeypatch.setattr(checkpoint, "save", real)
    assert checkpoint.latest(tmp_path / "cut") == saved[-1]
    sb3.resume(tmp_path / "cut", verbose=False)
    assert _final(tmp_path / "cut") == _final(ref)
    infos = [json.loads((d / "train_info.json").read_text()) for d in (ref, tmp_path / "cut")]
    for key in ("critic_warmup", "imitation"):
        assert (key in infos[0]) == (key in infos[1])
        if key in infos[0]:
            assert infos[1][key] == infos[0][key] | {"seconds": infos[1][key]["seconds"]}
    if cfg.residual or cfg.imitation:
        assert infos[0]["critic_warmup"]["agent_steps"] == 128  # one rollout of 16 steps x 8 slots


def test_an_imitation_run_killed_in_its_warm_start_resumes_from_the_start(tmp_path, monkeypatch):
    """Killed after DAgger, before the critic warm-up and any checkpoint: resuming trains the
    run from the start, to the uninterrupted run's model and records."""
    from mas_quant_baselines import sb3
    from mas_quant_baselines.config import TrainConfig, load_config

    cfg = load_config(
        TrainConfig,
        "ppo_v1",
        [
            "total_timesteps=256",
            "n_copies=2",
            "checkpoint_every=128",
            "progress_bar=false",
            "algo_kwargs.n_steps=16",
            "algo_kwargs.batch_size=32",
            "algo_kwargs.n_epochs=1",
            'imitation={expert = "pd", rounds = 2, steps_per_round = 8, epochs = 1, critic_warmup = 64}',
        ],
    )
    ref = sb3.train(cfg, run_dir=tmp_path / "ref", verbose=False)

    def killed(*a, **k):
        raise SystemExit("killed")

    with monkeypatch.context() as m:
        m.setattr(sb3, "critic_warmup_record", killed)
        with pytest.raises(SystemExit):
            sb3.train(cfg, run_dir=tmp_path / "cut", verbose=False)
    assert checkpoint.latest(tmp_path / "cut") is None and not sb3.run_complete(tmp_path / "cut")
    sb3.resume(tmp_path / "cut", verbose=False)
    assert _final(tmp_path / "cut") == _final(ref)
    infos = [json.loads((d / "train_info.json").read_text()) for d in (ref, tmp_path / "cut")]
    for key in ("critic_warmup", "imitation"):
        assert infos[1][key] == infos[0][key] | {"seconds": infos[1][key]["seconds"]}


def test_killed_between_the_model_and_train_info_the_run_is_unfinished_and_resumes(reference, tmp_path, monkeypatch):
    """The window a kill rarely hits (the model is saved, ``train_info.json`` not yet): the
    folder is not a finished run, and resuming redoes the rollouts after the last checkpoint."""
    from mas_quant_baselines import runs, sb3

    _, ref, _ = reference
    real = runs.write_json

    def die_at_train_info(path, *a, **k):
        if Path(path).name == "train_info.json":
            raise SystemExit("killed")
        return real(path, *a, **k)

    monkeypatch.setattr(runs, "write_json", die_at_train_info)
    run = tmp_path / "run"
    with pytest.raises(SystemExit):
        cli_main([*TRAIN, "--run-dir", str(run)])
    monkeypatch.setattr(runs, "write_json", real)
    assert (run / "model.zip").is_file() and not sb3.run_complete(run)
    assert checkpoint.latest(run).name == "step-2816"
    assert cli_main(["train", "--resume", str(run)]) == 0
    assert _final(run) == ref


# ---------------------------------------------------------------- a study killed and run again
TINY_STUDY = [
    'tasks=["paper"]',
    "learned.seeds=[0,1]",
    "learned.total_timesteps=2048",
    "learned.slots=8",
    "learned.overrides={algo_kwargs={n_steps=16, batch_size=64, n_epochs=1}, progress_bar=false, checkpoint_every=256}",
    "pd_search.kp=[20.0]",
    "pd_search.kd=[5.0]",
    "pd_search.n_seeds=1",
    "pd_search.widen=0",
    "heldout=[]",
    "eval.n_seeds=2",
    "eval.horizon=1.0",
    "eval.settle=0.5",
    "kfilter_search.samples=0",
    "kfilter_search.refine=0",
    "stats.reps=200",
    'readme=""',
    'ship=""',
    "imported=[]",  # the shipped rows are evaluated by the full leaderboard, not by this fault test
    "jobs=1",
]


def test_a_killed_leaderboard_run_again_keeps_finished_runs_and_resumes_the_interrupted_one(tmp_path, capsys):
    ref_out = tmp_path / "ref"
    assert cli_main(["leaderboard", f"out_dir={ref_out}", 'docs=""', *TINY_STUDY]) == 0
    ref = json.loads((ref_out / "leaderboard.json").read_text())
    assert not (ref_out / "in_progress.json").exists()
    capsys.readouterr()

    out = tmp_path / "cut"
    seed0, seed1 = out / "train" / "paper" / "seed0", out / "train" / "paper" / "seed1"
    p = _cli(["leaderboard", f"out_dir={out}", 'docs=""', *TINY_STUDY])
    # killed while the second run trains: the first is complete, the second has a checkpoint
    _wait_for(lambda: (seed0 / "train_info.json").is_file() and checkpoint.latest(seed1) is not None, p)
    time.sleep(random.Random(7).uniform(0.0, 0.2))
    p.send_signal(signal.SIGKILL)
    p.communicate()
    assert (out / "in_progress.json").is_file() and not (out / "leaderboard.json").exists()
    assert _phase(seed1).startswith("checkpoint"), _phase(seed1)
    finished = (seed0 / "model.zip").read_bytes()

    assert cli_main(["leaderboard", f"out_dir={out}", 'docs=""', *TINY_STUDY]) == 0
    log = capsys.readouterr().out
    assert "continuing the interrupted invocation" in log
    assert "reusing trained paper seed 0" in log and "paper seed 1 resumes from" in log
    assert (seed0 / "model.zip").read_bytes() == finished  # not trained again
    got = json.loads((out / "leaderboard.json").read_text())
    assert json.dumps(got["tasks"], sort_keys=True) == json.dumps(ref["tasks"], sort_keys=True)
    assert not (out / "in_progress.json").exists()

    # a finished study run again with reuse_trained = false trains anew (the marker is gone)
    assert cli_main(["leaderboard", f"out_dir={out}", 'docs=""', *TINY_STUDY]) == 0
    assert "reusing trained" not in capsys.readouterr().out


# ---------------------------------------------------------------- writers killed mid-write
WRITER = r"""
import os
import sys
from pathlib import Path
from mas_quant_env import files
target, k = Path(sys.argv[1]), 0
while True:  # alternate two large contents, each written whole or not at all
    k += 1
    data = (b"a" if k % 2 else b"b") * 3_000_000
    files.write_bytes(target, data)
    files.write_json(target.with_suffix(".json"), {"k": k, "pad": "x" * 500_000})
    with files.atomic_dir(target.parent / f"ck-{os.getpid()}-{k}") as d:
        (d / "one").write_bytes(data[:1000])
        (d / "two").write_bytes(data[:2000])
    sys.stdout.write(f"{k}\n"); sys.stdout.flush()
"""


def test_writers_killed_at_random_points_leave_old_or_complete_files(tmp_path):
    rng = random.Random(5)
    target = tmp_path / "big.bin"
    target.write_bytes(b"old")
    for _ in range(12):
        p = subprocess.Popen([sys.executable, "-c", WRITER, str(target)], env=ENV, stdout=subprocess.PIPE)
        time.sleep(rng.uniform(0.3, 1.5))
        p.send_signal(signal.SIGKILL)
        p.communicate()
        data = target.read_bytes()
        assert data in (b"old", b"a" * 3_000_000, b"b" * 3_000_000)
        if target.with_suffix(".json").exists():
            json.loads(target.with_suffix(".json").read_text())  # complete JSON
        for d in tmp_path.glob("ck-*"):
            assert sorted(f.name for f in d.iterdir()) == ["one", "two"]
    # a killed writer's temporary file is removed by the next write of the same target
    files.write_bytes(target, b"new")
    assert target.read_bytes() == b"new" and files.temp_files(target) == []


# ---------------------------------------------------------------- a full disk
def _disk_full(monkeypatch, name: str):
    """Make flushing any temporary file of ``name`` fail as a full disk does."""
    real = files._fsync

    def fsync(path):
        if path.name.startswith(f".{Path(name).stem}.tmp-"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        real(path)

    monkeypatch.setattr(files, "_fsync", fsync)


def test_a_full_disk_gives_one_line_and_keeps_the_previous_output(tmp_path, monkeypatch, capsys):
    csv = tmp_path / "sim.csv"
    csv.write_text("previous\n")
    _disk_full(monkeypatch, "sim.csv")
    assert cli_main(["simulate", "--horizon", "0.2", "--csv", str(csv)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"mas-quant-env simulate: error: '{csv}': No space left on device"]
    assert csv.read_text() == "previous\n" and files.temp_files(csv) == []


def test_a_full_disk_during_training_names_the_file_and_leaves_no_finished_run(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    _disk_full(monkeypatch, "model.zip")
    assert cli_main([*TRAIN, "total_timesteps=256", "--run-dir", str(run)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"'{run / 'model.zip'}': No space left on device"), err
    assert not (run / "model.zip").exists() and not (run / "train_info.json").exists()


def test_documents_survive_a_failed_rewrite(tmp_path, monkeypatch, capsys):
    """``leaderboard --from-json`` rewriting the documents on a full disk: each document is the
    previous one or the new one, never a truncated file."""
    root = Path(__file__).resolve().parents[1]
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "leaderboard.md").write_text("previous page\n")
    _disk_full(monkeypatch, "leaderboard.md")
    rc = cli_main(
        [
            "leaderboard",
            "--from-json",
            str(root / "docs" / "leaderboard.json"),
            f"out_dir={tmp_path / 'out'}",
            f"docs={docs / 'leaderboard.md'}",
            'readme=""',
        ]
    )
    assert rc == 1
    assert "No space left on device" in capsys.readouterr().err
    assert (docs / "leaderboard.md").read_text() == "previous page\n"


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True)
    return r.returncode == 0


@pytest.mark.parametrize("fault,message", [("full", "No space left on device"), ("read-only", "Read-only file system")])
def test_a_really_full_or_read_only_disk(tmp_path, capsys, fault, message):
    """The same on a real 64 KiB tmpfs, full or remounted read-only, where this machine lets a
    test mount one (root in a container, as CI's); skipped elsewhere. (Root writes to a folder
    whatever its permission bits, so a read-only mount is what refuses it.)"""
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "64k"):
        pytest.skip("cannot mount a tmpfs here")
    try:
        csv = disk / "sim.csv"
        csv.write_text("previous\n")
        if fault == "read-only":
            assert subprocess.run(["mount", "-o", "remount,ro", str(disk)]).returncode == 0
        assert cli_main(["simulate", "--horizon", "5", "--csv", str(csv)]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mas-quant-env simulate: error: ") and message in err[0], err
        assert str(csv.parent) in err[0]
        assert csv.read_text() == "previous\n" and files.temp_files(csv) == []
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_atomic_path_removes_its_temporary_file_on_error(tmp_path):
    target = tmp_path / "f.txt"
    with pytest.raises(ZeroDivisionError):
        with files.atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise ZeroDivisionError
    assert not target.exists() and files.temp_files(target) == []
    with pytest.raises(FileNotFoundError, match="nothing was written"):
        with files.atomic_path(target):
            pass


# ---------------------------------------------------------------- no writer outside files.py
ROOT = Path(__file__).resolve().parents[1]
#: writes that need not be atomic: the append-only log of RLlib iterations
NOT_ATOMIC = {("baselines/rllib/train.py", "open(run_dir / 'progress.csv', 'a', newline='')")}


def _writes(tree):
    """(call source, target source) of each file write in a module: ``open`` for writing,
    ``X.write_text`` / ``X.write_bytes``, ``savefig(X)``, ``save(X)``, ``savetxt(X)``."""
    import ast

    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
        if name == "open" and isinstance(f, ast.Name):
            mode = (
                node.args[1] if len(node.args) > 1 else next((k.value for k in node.keywords if k.arg == "mode"), None)
            )
            if isinstance(mode, ast.Constant) and any(c in str(mode.value) for c in "wax"):
                yield ast.unparse(node), ast.unparse(node.args[0])
        elif name in ("write_text", "write_bytes") and isinstance(f, ast.Attribute):
            yield ast.unparse(node), ast.unparse(f.value)
        elif (
            name in ("savefig", "save", "savetxt", "save_replay_buffer")
            and node.args
            and ast.unparse(f) != "checkpoint.save"
        ):  # writes through atomic_dir
            yield ast.unparse(node), ast.unparse(node.args[0])


def test_every_file_is_written_through_the_atomic_helpers():
    """Outside mas_quant_env/files.py, a file is written only to a temporary path that one of its
    helpers gave (a name starting ``tmp``, or ``self._tmp``), or into an in-memory buffer."""
    import ast

    bad = []
    for folder in ("mas_quant_env", "baselines", "examples", "docs/_ext"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel == "mas_quant_env/files.py":
                continue
            for call, target in _writes(ast.parse(path.read_text())):
                root = target.lstrip("(").split("/")[0].strip()
                if root.startswith(("tmp", "self._tmp", "buf")) or (rel, call) in NOT_ATOMIC:
                    continue
                bad.append(f"{rel}: {call}")
    assert not bad, "write through mas_quant_env.files (atomic_path, write_text, ...):\n" + "\n".join(bad)


def test_an_interrupted_results_run_invoked_again_resumes(tmp_path, monkeypatch, capsys):
    """The results route: stopped while its second run trains (in process, right after that
    run's first checkpoint), invoked again it finishes that run from the checkpoint and gives
    the numbers of an uninterrupted invocation."""
    from mas_quant_baselines import sb3

    def results(out):
        cfg = tmp_path / f"{out}.toml"
        cfg.write_text(f'''out_dir = "{tmp_path / out}"
docs_dir = ""
baselines = ["zero"]
[eval]
n_seeds = 2
horizon = 0.6
settle = 0.3
[train.ppo]
config = "ppo_v1"
seeds = [0, 1]
total_timesteps = 1024
n_copies = 2
progress_bar = false
checkpoint_every = 256
algo_kwargs = {{n_steps = 16, batch_size = 64, n_epochs = 1, policy_kwargs = {{net_arch = [8]}}}}
''')
        return cli_main(["results", "--config", str(cfg)])

    assert results("ref") == 0
    ref = json.loads((tmp_path / "ref" / "eval" / "results.json").read_text())
    real = checkpoint.save

    def die_in_seed1(run_dir, *a, **k):
        out = real(run_dir, *a, **k)
        if Path(run_dir).name == "seed1":
            raise SystemExit("killed")
        return out

    monkeypatch.setattr(checkpoint, "save", die_in_seed1)
    with pytest.raises(SystemExit):
        results("cut")
    monkeypatch.setattr(checkpoint, "save", real)
    runs = tmp_path / "cut" / "train" / "ppo"
    assert sb3.run_complete(runs / "seed0") and not sb3.run_complete(runs / "seed1")
    capsys.readouterr()
    assert results("cut") == 0
    log = capsys.readouterr().out
    assert "continuing the interrupted invocation" in log and "reusing trained ppo seed 0" in log
    assert "ppo seed 1 resumes from" in log
    got = json.loads((tmp_path / "cut" / "eval" / "results.json").read_text())
    assert json.dumps(got["per_seed"], sort_keys=True) == json.dumps(ref["per_seed"], sort_keys=True)


def test_runs_of_one_config_on_several_seeds_are_told_apart_by_their_folder(tmp_path, capsys):
    """``evaluate RUN RUN2`` of two runs of one config: the rows are named after their folders
    (not a traceback about names that repeat)."""
    runs = []
    for seed in (0, 1):
        run = tmp_path / f"seed{seed}"
        assert cli_main([*TRAIN, "total_timesteps=128", f"seed={seed}", "--run-dir", str(run)]) == 0
        runs.append(str(run))
    out = tmp_path / "ev"
    assert (
        cli_main(
            [
                "evaluate",
                *runs,
                "--baselines",
                "zero",
                "--out",
                str(out),
                "--set",
                "n_seeds=1",
                "--set",
                "horizon=0.5",
                "--set",
                "settle=0.25",
            ]
        )
        == 0
    )
    assert json.loads((out / "results.json").read_text())["policies"] == [
        "ppo_v1 (seed0)",
        "ppo_v1 (seed1)",
        "zero input",
    ]


def test_a_job_that_failed_for_good_ends_a_study_with_one_line(capsys):
    import argparse

    from mas_quant_baselines.cli import cli_errors

    from mas_quant_env.fanout import JobFailed

    @cli_errors
    def study(args):
        raise JobFailed(
            "job 3 of 8 (train_job({'task': 'paper', ...})) failed for good: its worker died 4 times "
            "(WorkerCrashedError)"
        )

    assert study(argparse.Namespace(prog="mas-quant-env leaderboard")) == 1
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "mas-quant-env leaderboard: error: job 3 of 8 (train_job({'task': 'paper', ...})) failed for "
        "good: its worker died 4 times (WorkerCrashedError)"
    ]
