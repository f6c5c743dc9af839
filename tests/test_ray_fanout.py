"""Ray fan-out gives the local run's results. Runs where Ray is installed: the RLlib
environment of the README ("Scale-out training with Ray RLlib"), as CI does."""

import json
import os
import time

import pytest

ray = pytest.importorskip("ray")

from test_tasks import TINY  # noqa: E402

from mas_quant_env.cli import main as cli_main  # noqa: E402
from mas_quant_env.closed_loop import theorem1_sweep  # noqa: E402
from mas_quant_env.fanout import fan_out  # noqa: E402
from mas_quant_env.tasks import TASK_NAMES, get_task  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    yield
    if ray.is_initialized():
        ray.shutdown()


def test_fan_out_over_ray_keeps_order():
    # a function the workers can import (this test module is not on their path)
    assert fan_out(get_task, TASK_NAMES, use_ray=True) == [get_task(n) for n in TASK_NAMES]


def test_theorem1_sweep_over_ray_equals_local():
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall"} for r in rows]  # noqa: E731
    local = theorem1_sweep(2, seed=5, tau=2.0, horizon=1.0, use_ray=False)
    assert drop(theorem1_sweep(2, seed=5, tau=2.0, horizon=1.0, use_ray=True)) == drop(local)


def test_leaderboard_over_ray_equals_local(tmp_path):
    pytest.importorskip("stable_baselines3")
    runs = {}
    for name, flag in (("local", []), ("ray", ["--ray"])):
        out = tmp_path / name
        assert cli_main(["leaderboard", *flag, f"out_dir={out}", 'docs=""', "jobs=1", *TINY]) == 0
        runs[name] = json.loads((out / "leaderboard.json").read_text())
    assert runs["ray"]["backend"] == "Ray" and runs["local"]["backend"] == "1 local process"
    assert runs["ray"]["pd_search"] == runs["local"]["pd_search"]
    for task in runs["local"]["tasks"]:
        assert runs["ray"]["tasks"][task]["per_seed"] == runs["local"]["tasks"][task]["per_seed"]
    assert runs["ray"]["generalization"] == runs["local"]["generalization"]


def _ray_up():
    if not ray.is_initialized():  # in this (the main) thread: the sweep below runs in another one
        import logging

        ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)


def test_a_killed_worker_is_retried_and_the_sweep_is_unchanged(tmp_path):
    """kill -9 the worker process running one job of a sweep: Ray runs that job again and the
    results are those of an undisturbed sweep."""
    import signal
    import threading
    from pathlib import Path

    marks = str(tmp_path)

    def job(x):  # pickled by value (a closure): records each attempt, then works a while
        import os
        import time

        Path(marks, f"{x}-{os.getpid()}").touch()
        time.sleep(1.0)
        return x * x

    _ray_up()
    items = list(range(4))
    out = {}
    sweep = threading.Thread(target=lambda: out.setdefault("r", fan_out(job, items, use_ray=True)))
    sweep.start()
    victim = None
    for _ in range(3000):
        started = [p for p in tmp_path.iterdir() if p.name.startswith("1-")]
        if started:
            victim = int(started[0].name.split("-")[1])
            break
        time.sleep(0.01)
    assert victim is not None
    os.kill(victim, signal.SIGKILL)
    sweep.join(timeout=300)
    assert out["r"] == [x * x for x in items]
    attempts = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("1-"))
    assert len(attempts) == 2, attempts  # killed once, run again in another worker


def test_a_job_whose_worker_always_dies_is_named_in_one_line(monkeypatch):
    import mas_quant_env.fanout as fanout

    def job(x):
        import os
        import signal

        if x == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        return x

    _ray_up()
    monkeypatch.setattr(fanout, "RAY_RETRIES", 1)
    with pytest.raises(fanout.JobFailed) as e:
        fan_out(job, [0, 1, 2], use_ray=True)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("job 2 of 3 (job(1)) failed for good") and "died 2 times" in msg, msg
