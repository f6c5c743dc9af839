"""The ``train``, ``evaluate``, ``results``, ``leaderboard`` and ``search`` commands, and "train, then evaluate".

:func:`add_commands` registers the five commands on an argparse subparsers object (the one
function ``mas-quant-env`` calls); :func:`rllib_main` is ``python -m mas_quant_baselines.rllib``. The
modules imported here keep torch, SB3, Ray, Optuna and the environment's kernels out until a command
runs (each handler imports what it needs; the residual VecEnv's class is built on first use,
:mod:`.residual`), so ``mas-quant-env --help`` imports none of them.

Every handler reads and checks its inputs before any work starts; a bad value, a missing
extra or an unusable file prints one ``error: ...`` line and returns exit code 2.
"""

from __future__ import annotations

import argparse
import functools
import json
import shlex
import sys
import textwrap
import time
from pathlib import Path

from mas_quant_env._argparse import HelpFormatter, OneLineParser
from mas_quant_env.catalog import TASK_NAMES
from mas_quant_env.fanout import JobFailed, ray_requested
from mas_quant_env.files import os_error_text

from .checkpoint import Interrupted
from .errors import ConfigError, require
from .runs import RunFolder, check_empty_or_absent, check_folder_path, prepare_dir
from .tomlio import apply_overrides, builtin_configs, read_toml

#: the analytic policies ``evaluate`` adds by default
DEFAULT_BASELINES = "kfilter,pd,zero"


def cli_errors(fn):
    """Decorator for CLI handlers: a ConfigError prints ``<prog>: error: ...`` (``prog`` the
    command's, e.g. ``mas-quant-env train``: the style of its usage errors) and returns exit code
    2; an OSError (full disk, unwritable folder) the same line naming the file, exit code 1;
    training stopped by Ctrl-C the line saying how to resume, exit code 130."""

    @functools.wraps(fn)
    def wrapper(args):
        try:
            return fn(args)
        except ConfigError as exc:
            print(f"{getattr(args, 'prog', 'mas-quant-env')}: error: {exc}", file=sys.stderr)
            return 2
        except Interrupted as exc:  # Ctrl-C in training, after its checkpoint was written
            print(f"{getattr(args, 'prog', 'mas-quant-env')}: {exc}", file=sys.stderr)
            return 130  # 128 + SIGINT
        except JobFailed as exc:  # a study's job that could not finish (its worker died)
            print(f"{getattr(args, 'prog', 'mas-quant-env')}: error: {exc}", file=sys.stderr)
            return 1
        except BrokenPipeError:
            raise
        except OSError as exc:  # a full disk, an unwritable folder: one line naming the file
            print(f"{getattr(args, 'prog', 'mas-quant-env')}: error: {os_error_text(exc)}", file=sys.stderr)
            return 1

    return wrapper


def add_commands(subparsers) -> None:
    """Register ``train``, ``evaluate``, ``results``, ``leaderboard`` and ``search`` on an argparse subparsers object."""
    for add in (
        add_train_command,
        add_evaluate_command,
        add_results_command,
        add_leaderboard_command,
        add_search_command,
    ):
        p = add(subparsers)
        p.set_defaults(prog=p.prog)  # errors name the command as its usage errors do


# ---------------------------------------------------------------------------- extras, up front
#: (module, extra) that each step needs; checked before any work starts
EVALUATE_NEEDS = (("torch", "train"), ("stable_baselines3", "train"), ("matplotlib", "plot"))
SB3_NEEDS = (("torch", "train"), ("stable_baselines3", "train"), ("tensorboard", "train"))
RLLIB_NEEDS = (("torch", "rllib"), ("ray.rllib", "rllib"), ("tensorboardX", "rllib"))
SEARCH_NEEDS = (*SB3_NEEDS, ("optuna", "search"))


def require_all(needs, what: str) -> None:
    """Import every (module, extra) of ``needs`` now: a missing one is a MissingExtra naming its extra."""
    for module, extra in needs:
        require(module, extra, what)


# ---------------------------------------------------------------------------- train, then evaluate
def evaluate_new_run(run_dir: Path, eval_table: dict):
    """``train --evaluate``: the run next to the analytic baselines into ``<run>/eval``."""
    from .evaluate import evaluate_runs

    return evaluate_runs([run_dir], eval_table, out_dir=run_dir / "eval", progress=True)


#: ``train_info.json`` fields that the end-of-train summary leaves out: the SB3 reload check
#: (``probe``, see :mod:`.sb3`), which is not a result
TRAIN_INFO_NOT_PRINTED = ("probe",)


def _print_run(run_dir: Path, evaluated: bool, seconds: float | None = None) -> None:
    """What ``train`` prints at the end (both backends): the run folder, ``train_info.json``
    without :data:`TRAIN_INFO_NOT_PRINTED`, the evaluation table (``--evaluate``) and the
    command that evaluates the run."""
    print(f"run folder: {run_dir}" + ("" if seconds is None else f"  ({seconds:.1f} s)"))
    try:
        info = json.loads((run_dir / "train_info.json").read_text())
    except (OSError, ValueError):
        info = None
    if isinstance(info, dict):
        print(json.dumps({k: v for k, v in info.items() if k not in TRAIN_INFO_NOT_PRINTED}, indent=2))
    if evaluated:
        print((run_dir / "eval" / "results.md").read_text())
        print(f"evaluation written to {run_dir / 'eval'}")
    print(f"next: mas-quant-env evaluate {shlex.quote(str(run_dir))}", flush=True)


# ---------------------------------------------------------------------------- train
def add_scenario_option(p, text: str, task_text: str) -> None:
    p.add_argument(
        "--scenario", metavar="FILE", default=None, help=f"{text}; .json (Scenario.to_json) or .toml with the same keys"
    )
    p.add_argument("--task", choices=TASK_NAMES, default=None, help=task_text)


def scenario_spec(args) -> tuple[str, dict] | None:
    """(column name, scenario spec) of ``--scenario FILE`` (``{file = "<absolute path>"}``,
    checked now, named after the file) or ``--task NAME`` (``{task = "NAME"}``); None without."""
    if getattr(args, "scenario", None) and getattr(args, "task", None):
        raise ConfigError("give either --scenario or --task, not both")
    if getattr(args, "task", None):
        return args.task, {"task": args.task}
    if not getattr(args, "scenario", None):
        return None
    path = Path(args.scenario).resolve()
    if not path.is_file():
        raise ConfigError(f"--scenario: no file {args.scenario!r}")
    return path.stem, {"file": str(path)}


def scenario_overrides(args, key: str) -> list:
    """:func:`scenario_spec` as the override ``<key>={...}`` ([] without --scenario / --task)."""
    spec = scenario_spec(args)
    if spec is None:
        return []
    ((name, value),) = spec[1].items()
    return [f"{key}={{{name} = {json.dumps(value)}}}"]


#: line width of the hand-wrapped parts of ``train --help``
HELP_WIDTH = 78
#: the built-in config ``train`` (SB3 backend) uses without ``--config``
DEFAULT_TRAIN_CONFIG = "ppo_v1"
#: how ``train --help`` introduces the configs of each task version, newest first
TRAIN_CONFIG_VERSIONS = {
    "v1": "consensus_tracking_v1, recommended",
    "v0": "consensus_tracking_v0, the baselines before 0.3.0",
}


def builtin_train_configs() -> dict:
    """``{"sb3": {version: [names]}, "rllib": {version: [names]}}``: the built-in training
    configs (``baselines/configs/*.toml`` with an ``algo``, or RLlib's ``iterations``; the
    results, leaderboard and ablation configs are not), by task version (SB3: its
    ``version``, v0 when absent; RLlib: a ``_v1`` name is v1), v1 first, the default first."""
    out = {"sb3": {v: [] for v in TRAIN_CONFIG_VERSIONS}, "rllib": {v: [] for v in TRAIN_CONFIG_VERSIONS}}
    for name in builtin_configs():
        try:
            data = read_toml(name)
        except ConfigError:
            continue
        if "algo" in data and "train" not in data:
            backend, version = "sb3", str(data.get("version", "v0"))
        elif "iterations" in data:
            backend, version = "rllib", "v1" if name.endswith("_v1") else "v0"
        else:
            continue
        out[backend].setdefault(version, []).append(name)
    for by_version in out.values():
        for names in by_version.values():
            names.sort(key=lambda n: (n != DEFAULT_TRAIN_CONFIG, n))
    return out


def _train_configs_epilog() -> str:
    """The list of built-in configs at the end of ``train --help``."""
    configs = builtin_train_configs()
    lines = ["built-in configs (--config NAME; v1 first):"]
    for backend, title in (("sb3", "SB3 (--backend sb3, the default)"), ("rllib", "RLlib (--backend rllib)")):
        lines.append(f"  {title}:")
        for version, names in configs[backend].items():
            if not names:
                continue
            what = TRAIN_CONFIG_VERSIONS.get(version, version)
            shown = ", ".join(f"{n} (default)" if backend == "sb3" and n == DEFAULT_TRAIN_CONFIG else n for n in names)
            lines.append(
                textwrap.fill(
                    shown, width=HELP_WIDTH, initial_indent=f"    {version} ({what}): ", subsequent_indent="        "
                )
            )
    return "\n".join(lines)


def add_train_command(subparsers):
    """Register ``train``: ``mas-quant-env train [--backend sb3|rllib] [--config ppo_v1] [key=value ...]``."""
    description = (
        "Train a PPO / SAC / TD3 / RecurrentPPO policy shared by all agents into a run "
        "folder. Config: a TOML file or a built-in name (listed below; default "
        f"{DEFAULT_TRAIN_CONFIG}), overridden by key=value arguments (dotted keys nest: "
        "algo_kwargs.learning_rate=1e-3). total_timesteps is rounded up to whole SB3 "
        "rollouts (a line says so when it is). At the end: the run folder and the "
        "command that evaluates it."
    )
    p = subparsers.add_parser(
        "train",
        help="train an SB3 (or RLlib) baseline into a run folder",
        description=textwrap.fill(description, width=HELP_WIDTH),
        epilog=_train_configs_epilog(),
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--config",
        default=None,
        help=f"TOML file or built-in config name (default: {DEFAULT_TRAIN_CONFIG}; with "
        "--backend rllib the RLlibTrainConfig defaults, or rllib_ppo_v1 with --task)",
    )
    p.add_argument("--run-dir", default=None, help="write into this folder instead of <out_dir>/<name>")
    p.add_argument(
        "--resume",
        metavar="RUN",
        default=None,
        help="continue the interrupted run in folder RUN from its last checkpoint, with the "
        "configuration it was started with (no --config or key=value)",
    )
    p.add_argument(
        "--evaluate", action="store_true", help="evaluate the trained model with the analytic baselines afterwards"
    )
    p.add_argument(
        "--backend",
        choices=("sb3", "rllib"),
        default="sb3",
        help="sb3 (default): Stable-Baselines3 on one machine; rllib: Ray RLlib PPO, local "
        "or on a Ray cluster (needs the rllib extra)",
    )
    add_ray_options(p)
    add_scenario_option(
        p,
        "train on the system of this scenario file (sets scenario.file)",
        "train on a task of the v1 suite (sets scenario.task)",
    )
    p.add_argument("overrides", nargs="*", metavar="key=value")
    p.set_defaults(func=_cmd_train)
    return p


@cli_errors
def _cmd_train(args) -> int:
    from .config import TrainConfig, load_config
    from .sb3 import train as train_sb3

    if args.resume is not None:
        return _resume(args)
    if getattr(args, "backend", "sb3") == "rllib":
        return _train_rllib(args)
    used = [k for k, d in RLLIB_ONLY_OPTIONS.items() if getattr(args, k, d) != d]
    if used:
        raise ConfigError(", ".join("--" + k.replace("_", "-") for k in used) + " only apply to --backend rllib")
    # --scenario / --task first, so that scenario.<field>=... overrides apply on top of them
    cfg = load_config(
        TrainConfig, args.config or DEFAULT_TRAIN_CONFIG, scenario_overrides(args, "scenario") + args.overrides
    )
    if args.run_dir is not None:
        check_empty_or_absent(args.run_dir, "--run-dir")
    else:
        check_folder_path(cfg.out_dir, "train.out_dir")
    require_all(
        SB3_NEEDS + ((("sb3_contrib", "train"),) if cfg.algo == "recurrent_ppo" else ()),
        f"mas-quant-env train ({cfg.algo})",
    )
    if args.evaluate:
        require_all(EVALUATE_NEEDS, "train --evaluate")
    run_dir = train_sb3(cfg, run_dir=args.run_dir)
    if args.evaluate:
        evaluate_new_run(run_dir, cfg.eval)
    _print_run(run_dir, args.evaluate)
    return 0


def _resume(args) -> int:
    """``train --resume RUN``: the run's own configuration, from its newest checkpoint."""
    from .rllib.cli import resume_from_args
    from .sb3 import read_run_config
    from .sb3 import resume as resume_sb3

    given = [
        o
        for o, v in (
            ("--config", args.config),
            ("--run-dir", args.run_dir),
            ("--scenario", args.scenario),
            ("--task", args.task),
            ("key=value", args.overrides),
        )
        if v
    ]
    if given:
        raise ConfigError(f"--resume continues a run with the configuration in its folder; drop {', '.join(given)}")
    run = Path(args.resume)
    if not (run / "config.toml").is_file():
        raise ConfigError(f"--resume {str(run)!r}: not a run folder (no config.toml)")
    if RunFolder(run).backend == "rllib":
        require_all(RLLIB_NEEDS, "RLlib training")
        t0 = time.perf_counter()
        run_dir = resume_from_args(args, run)
        seconds = time.perf_counter() - t0
    else:
        cfg = read_run_config(run)
        require_all(
            SB3_NEEDS + ((("sb3_contrib", "train"),) if cfg.algo == "recurrent_ppo" else ()),
            f"mas-quant-env train --resume ({cfg.algo})",
        )
        run_dir, seconds = resume_sb3(run), None
    if args.evaluate:
        require_all(EVALUATE_NEEDS, "train --evaluate")
        evaluate_new_run(run_dir, read_toml(run_dir / "config.toml").get("eval", {}))
    _print_run(run_dir, args.evaluate, seconds)
    return 0


def _train_rllib(args) -> int:
    from .rllib.cli import config_from_args, train_from_args

    args.overrides = scenario_overrides(args, "scenario") + list(getattr(args, "overrides", None) or [])
    if getattr(args, "task", None) and not getattr(args, "config", None):
        args.config = "rllib_ppo_v1"  # the suite is v1's
    cfg = config_from_args(args)
    if getattr(args, "run_dir", None) is not None:
        check_empty_or_absent(args.run_dir, "--run-dir")
    else:
        check_folder_path(cfg.out_dir, "rllib.out_dir")
    require_all(RLLIB_NEEDS, "RLlib training")
    evaluate = getattr(args, "evaluate", False)
    if evaluate:
        require_all(EVALUATE_NEEDS, "--evaluate")
    t0 = time.perf_counter()
    run_dir = train_from_args(args, cfg)
    seconds = time.perf_counter() - t0
    if evaluate:
        evaluate_new_run(run_dir, cfg.eval)
    _print_run(run_dir, evaluate, seconds)
    return 0


# ---------------------------------------------------------------------------- RLlib options
#: dest -> default of the options only the RLlib backend has (refused with ``--backend sb3``)
RLLIB_ONLY_OPTIONS = {"num_env_runners": None, "address": None, "ray_tmp_dir": None, "num_cpus": None, "verbose": False}


def add_ray_options(p: argparse.ArgumentParser) -> None:
    """``--num-env-runners``, ``--address``, ``--ray-tmp-dir``, ``--num-cpus``, ``--verbose``."""
    p.add_argument(
        "--num-env-runners",
        type=int,
        default=None,
        help="remote EnvRunner actors (0: sample in the driver); overrides the config",
    )
    p.add_argument(
        "--address",
        default=None,
        help="existing Ray cluster to join, e.g. <head-ip>:6379 or auto (default: "
        "$RAY_ADDRESS; neither set: start a local Ray instance)",
    )
    p.add_argument(
        "--ray-tmp-dir", default=None, help="temp/session/log folder of a local Ray instance (Ray's default /tmp/ray)"
    )
    p.add_argument(
        "--num-cpus", type=int, default=None, help="logical CPUs of a local Ray instance (default: detected)"
    )
    p.add_argument("--verbose", action="store_true", help="show Ray's INFO logs and EnvRunner output")


def add_rllib_train_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add every option of ``python -m mas_quant_baselines.rllib`` to ``p`` (a standalone command)."""
    p.add_argument(
        "--config", default=None, help="TOML file with RLlibTrainConfig fields (default: the built-in defaults)"
    )
    p.add_argument(
        "overrides",
        nargs="*",
        metavar="key=value",
        help="config overrides, e.g. iterations=20 env.max_cycles=500 scenario.theta_spread=0.2",
    )
    p.add_argument("--iterations", type=int, default=None, help="training iterations; overrides the config")
    p.add_argument("--seed", type=int, default=None, help="overrides the config")
    p.add_argument("--name", default=None, help="run name; overrides the config")
    p.add_argument("--out-dir", default=None, help="parent folder of the run folder; overrides the config")
    p.add_argument("--run-dir", default=None, help="write into this folder instead of <out_dir>/<name>")
    p.add_argument(
        "--evaluate",
        action="store_true",
        help="evaluate the final checkpoint with the analytic baselines into <run>/eval",
    )
    add_ray_options(p)
    return p


def rllib_main(argv=None) -> int:
    """``python -m mas_quant_baselines.rllib [--config FILE] [key=value ...] [--num-env-runners K] ...``."""
    p = OneLineParser(
        prog=f"python -m {__package__}.rllib",
        description="Scale-out training with Ray RLlib: multi-agent PPO, one policy shared by every agent.",
    )
    add_rllib_train_args(p)
    p.set_defaults(func=cli_errors(_train_rllib), prog=p.prog)
    args = p.parse_args(argv)
    return args.func(args)


# ---------------------------------------------------------------------------- evaluate
def add_evaluate_command(subparsers):
    """Register ``evaluate``: ``mas-quant-env evaluate RUN_DIR ... [--baselines ...] [key=value]``."""
    p = subparsers.add_parser(
        "evaluate",
        help="evaluate trained models and analytic controllers on the same seeds",
        description="Evaluate any set of policies (training run folders and the built-in "
        "kfilter, pd, zero controllers) on the same seeds and scenarios; writes a "
        "Markdown table, a JSON file and plots to --out. Run folders hold pickles: "
        "evaluate only run folders you trust.",
    )
    p.add_argument(
        "runs",
        nargs="*",
        metavar="RUN_DIR_OR_POLICY",
        help="training run folders (SB3 with model.zip, RLlib with checkpoint/), policy names, or "
        "zoo:<config>/<task>/seed<k>, a leaderboard policy shipped with the package (e.g. zoo:ppo_v1/paper/seed0)",
    )
    p.add_argument("--config", default=None, help="TOML file with an [eval] table (or a bare EvalConfig table)")
    p.add_argument(
        "--baselines",
        default=DEFAULT_BASELINES,
        help="comma-separated analytic policies to add (kfilter, kfilter:<tuning>, pd, zero; '' for none)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output folder, new or empty (default: <first run>/eval, or eval-2, eval-3... "
        "if that exists; runs/eval without a run folder)",
    )
    p.add_argument("--force", action="store_true", help="replace the contents of an existing output folder")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="key=value",
        help="override an eval setting (repeatable), e.g. --set horizon=20",
    )
    add_scenario_option(
        p,
        "evaluate on this scenario file only (one column named after the file)",
        "evaluate on a task of the v1 suite only (one column named after the task)",
    )
    p.add_argument(
        "--video",
        metavar="FILE",
        default=None,
        help="also record one episode of the first policy (first scenario, first seed) to "
        "this .mp4/.mov/.mkv/.m4v (ffmpeg) or .gif file, played in simulated time",
    )
    p.add_argument(
        "--video-every",
        type=int,
        default=None,
        metavar="K",
        help="control steps per video frame (default: 25 frames per simulated second)",
    )
    p.set_defaults(func=_cmd_evaluate)
    return p


def eval_out_dir(out, runs, force: bool) -> Path:
    """The folder ``evaluate`` writes to, checked before any work (created only at the end).

    An explicit ``out`` must be new or empty (``force``: replaced). The default is
    ``<first run>/eval`` (``runs/eval`` without a run folder); when it exists, ``eval-2``,
    ``eval-3``... unless ``force`` replaces it, so an evaluation never silently destroys an
    earlier one.
    """
    if out is not None:
        if not force:
            check_empty_or_absent(out, "--out", "choose another folder or pass --force to replace it")
        else:
            check_folder_path(out, "--out")
        return Path(out)
    base = Path(runs[0]) / "eval" if runs and Path(runs[0]).is_dir() else Path("runs") / "eval"
    if force or not base.exists():
        return base
    k = 2
    while (base.parent / f"{base.name}-{k}").exists():
        k += 1
    return base.parent / f"{base.name}-{k}"


@cli_errors
def _cmd_evaluate(args) -> int:
    from .config import EvalConfig
    from .evaluate import build_policy, evaluate_config, record_video
    from .report import write_results
    from .scenarios import build_scenario

    data = read_toml(args.config) if args.config else {}
    data = data.get("eval", data)
    column = scenario_spec(args)
    if column is not None:  # that scenario only, in a column named after it
        data = {**data, "scenarios": {column[0]: column[1]}}
    cfg = EvalConfig.from_dict(apply_overrides(data, args.overrides))
    specs = list(args.runs) + [s.strip() for s in args.baselines.split(",") if s.strip()]
    if not specs:
        raise ConfigError("nothing to evaluate: give run folders or --baselines")
    out = eval_out_dir(args.out, args.runs, args.force)
    require_all(EVALUATE_NEEDS, "mas-quant-env evaluate")
    if args.video is not None:
        check_video_args(args.video, args.video_every)
    policies = [build_policy(s, cfg) for s in specs]  # unknown names, bad folders: refused here
    res = evaluate_config(cfg, policies, progress=True)
    write_results(res, prepare_dir(out, force=args.force, what="--out"), "Evaluation", cfg.plot_scenario, cfg.plot_seed)
    print((out / "results.md").read_text())
    print(f"written to {out}")
    if args.video is not None:
        sc_name = res.scenarios[0]
        scenario = build_scenario(res.settings["scenario_specs"][sc_name])
        v = record_video(policies[0], scenario, args.video, cfg.seeds[0], cfg.horizon, args.video_every)
        print(
            f"video of {policies[0].name} on {sc_name} (seed {cfg.seeds[0]}): {v['frames']} frames at "
            f"{v['fps']:g} fps, {v['sim_seconds']:g} s simulated, written to {args.video}"
        )
    return 0


def check_video_args(path, every) -> None:
    """``--video`` and ``--video-every`` checked before the evaluation starts."""
    from mas_quant_env.video import FFMPEG_SUFFIXES, VIDEO_SUFFIXES, ffmpeg_path

    p = Path(path)
    if p.suffix.lower() not in VIDEO_SUFFIXES:
        raise ConfigError(f"--video must end in one of {list(VIDEO_SUFFIXES)}, got {path!r}")
    if p.is_dir() or not p.parent.is_dir():
        raise ConfigError(
            f"--video: folder {str(p.parent)!r} does not exist"
            if not p.parent.is_dir()
            else f"--video: {path!r} is a folder"
        )
    if every is not None and every < 1:
        raise ConfigError(f"--video-every must be an integer >= 1, got {every}")
    if p.suffix.lower() in FFMPEG_SUFFIXES:
        try:
            ffmpeg_path()
        except RuntimeError as exc:
            raise ConfigError(f"--video: {exc}") from None


def add_config_arguments(p, default: str, example: str) -> None:
    """A study command's ``--config`` (a TOML file or built-in name, ``default``) and its
    ``key=value`` overrides (``example`` as their help)."""
    p.add_argument("--config", default=default, help=f"TOML file or built-in name (default {default})")
    p.add_argument("overrides", nargs="*", metavar="key=value", help=example)


# ---------------------------------------------------------------------------- results
def add_results_command(subparsers):
    """Register ``results``: ``mas-quant-env results [--config results] [key=value ...]``."""
    p = subparsers.add_parser(
        "results",
        help="regenerate docs/results.md (train all baselines, evaluate, write tables/plots)",
        description="Train every [train.*] row of the results config, evaluate them with the "
        "K-filter, PD and zero-input baselines on the same seeds, and write the "
        "results section (docs/results.md), tables and plots.",
    )
    add_config_arguments(p, "results", "e.g. train.ppo.total_timesteps=50000 eval.n_seeds=3")
    p.set_defaults(func=_cmd_results)
    return p


@cli_errors
def _cmd_results(args) -> int:
    from .config import ResultsConfig, load_config
    from .run_results import run_results

    cfg = load_config(ResultsConfig, args.config, args.overrides)
    rows = cfg.train_configs()  # every row resolves (files, keys, ranges) before the first training starts
    check_folder_path(cfg.out_dir, "results.out_dir")
    if cfg.docs_dir:
        check_folder_path(cfg.docs_dir, "results.docs_dir")
    recurrent = any(tc.algo == "recurrent_ppo" for tcs in rows.values() for tc in tcs)
    require_all(
        SB3_NEEDS + EVALUATE_NEEDS + ((("sb3_contrib", "train"),) if recurrent else ()), "mas-quant-env results"
    )
    run_results(cfg, config_name=args.config)
    return 0


# ---------------------------------------------------------------------------- leaderboard
def add_leaderboard_command(subparsers):
    """Register ``leaderboard``: ``mas-quant-env leaderboard [--config leaderboard] [--ray] [key=value ...]``."""
    p = subparsers.add_parser(
        "leaderboard",
        help="regenerate docs/leaderboard.md (every task: PD search, training, evaluation)",
        description="For every task of the v1 suite: tune the PD gains, train the learned baseline on "
        "every seed, evaluate zero input, PD, the K-filter and every task's learned runs "
        "on every task, and write the leaderboard.",
    )
    add_config_arguments(p, "leaderboard", 'e.g. learned.total_timesteps=50000 tasks=["paper","cyclic"]')
    p.add_argument(
        "--ray",
        action="store_true",
        help="fan the jobs out over Ray (also when RAY_ADDRESS is set; needs the rllib extra)",
    )
    p.add_argument(
        "--from-json",
        metavar="FILE",
        default=None,
        help="rewrite leaderboard.md, its docs copy and the README block from a recorded "
        "leaderboard.json, without training or evaluating (default: run the leaderboard); with "
        "--only, the recording to compare with (default: the docs copy's leaderboard.json)",
    )
    p.add_argument(
        "--only",
        metavar="TASK:ROW",
        default=None,
        help="re-run one row of one task with the recording's config (its search, or its training on "
        "every seed) in <out_dir>/only and compare its numbers with the recording; exit 1 if they "
        'differ (e.g. --only "paper:PPO (state)")',
    )
    p.set_defaults(func=_cmd_leaderboard)
    return p


@cli_errors
def _cmd_leaderboard(args) -> int:
    from .config import load_config
    from .leaderboard import LeaderboardConfig, reproduce_row, run_leaderboard
    from .leaderboard_doc import publish, render_recorded

    cfg = load_config(LeaderboardConfig, args.config, args.overrides)
    check_folder_path(cfg.out_dir, "leaderboard.out_dir")
    if cfg.docs:
        check_folder_path(str(Path(cfg.docs).parent), "leaderboard.docs (its folder)")
    if args.only is not None:
        task, sep, row = args.only.partition(":")
        if not sep or not task or not row:
            raise ConfigError(f"--only must look like TASK:ROW (e.g. 'paper:PPO (state)'), got {args.only!r}")
        recorded = args.from_json or (str(Path(cfg.docs).with_suffix(".json")) if cfg.docs else "")
        if not recorded:
            raise ConfigError("--only needs the recording to compare with: --from-json FILE (docs is '')")
        require_all(SB3_NEEDS + EVALUATE_NEEDS, "mas-quant-env leaderboard")
        return 0 if reproduce_row(recorded, task, row, Path(cfg.out_dir) / "only") else 1
    if args.from_json is not None:
        render_recorded(cfg, args.from_json)
        return 0
    if args.ray:
        cfg.ray = True
    cfg.train_configs()  # every run resolves (config file, keys, ranges) before any job starts
    require_all(
        SB3_NEEDS + EVALUATE_NEEDS + ((("ray", "rllib"),) if ray_requested(cfg.ray or None) else ()),
        "mas-quant-env leaderboard",
    )
    publish(cfg, run_leaderboard(cfg, config_name=args.config))
    return 0


# ---------------------------------------------------------------------------- search
def add_search_command(subparsers):
    """Register ``search``: ``mas-quant-env search [--config ppo_search_v1] [key=value ...]``."""
    description = (
        "Search PPO settings with Optuna (a seeded TPE sampler, as the SB3 RL Zoo): every trial "
        "trains the base config with a sampled setting on each tuning training seed and is scored "
        "by the RMS tracking error of its deterministic policy on the tuning episodes. Writes "
        "<out_dir>/search.json (every trial) and <out_dir>/best_config.toml (the base config with "
        "the best setting). Run again with the same settings, a stopped search continues where it "
        "stopped (only n_trials and out_dir may change)."
    )
    p = subparsers.add_parser(
        "search",
        help="search PPO settings with Optuna (docs/search.md)",
        description=textwrap.fill(description, width=HELP_WIDTH),
        formatter_class=HelpFormatter,
    )
    add_config_arguments(
        p, "ppo_search_v1", "e.g. n_trials=20 out_dir=/tmp/search overrides.n_copies=64 space.n_epochs={choices=[5,10]}"
    )
    p.set_defaults(func=_cmd_search)
    return p


@cli_errors
def _cmd_search(args) -> int:
    from .config import load_config
    from .search import BEST_FILE, RESULTS_FILE, SearchConfig, command_line, results_table, run_search

    cfg = load_config(SearchConfig, args.config, args.overrides)
    check_folder_path(cfg.out_dir, "search.out_dir")
    require_all(SEARCH_NEEDS, "mas-quant-env search")
    res = run_search(cfg, command=command_line(args.config, args.overrides))
    out = Path(cfg.out_dir)
    print(results_table(res))
    best = res["best"]
    print(f"best: trial {best['number']}, objective {best['objective']:.4g}; written to {out / RESULTS_FILE}")
    print(
        f"next: mas-quant-env train --config {shlex.quote(str(out / BEST_FILE))} --task {cfg.task}",
        flush=True,
    )
    return 0
