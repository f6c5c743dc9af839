"""Ray fan-out gives the local run's results. Runs where Ray is installed: the RLlib
environment of the README ("Scale-out training with Ray RLlib"), as CI does."""

import json

import pytest

ray = pytest.importorskip("ray")

from mas_quant_env.cli import main as cli_main  # noqa: E402
from mas_quant_env.closed_loop import theorem1_sweep  # noqa: E402
from mas_quant_env.fanout import fan_out  # noqa: E402
from mas_quant_env.tasks import TASK_NAMES, get_task  # noqa: E402

from test_tasks import TINY  # noqa: E402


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
