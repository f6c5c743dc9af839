"""Is an interrupted and resumed training run one of the uninterrupted ones?

An SB3 run resumed from its checkpoint is the uninterrupted run bit for bit (``tests/test_faults.py``).
An RLlib run is not: RLlib restores the algorithm, but its EnvRunners start new episodes with
other random numbers. This script measures what that changes: it trains a config on several
seeds without interruption, trains seed 0 once more, stops it with Ctrl-C (SIGINT) after its
checkpoint at half the iterations and resumes it with ``mas-quant-env train --resume``, then
evaluates every run on the same evaluation seeds and prints, for each metric, the uninterrupted
runs' values, their range and 95 % bootstrap interval of the mean, and the resumed run's value.

Usage (the RLlib environment of docs/ray.md; about 10 minutes on 2 cores)::

    python examples/resume_check.py --out runs/resume_check --seeds 3 iterations=40
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mas_quant_baselines.stats import seed_summary

METRICS = ("rms_error", "mean_reward")


def cli(*argv) -> list:
    return [sys.executable, "-m", "mas_quant_env", *argv]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="rllib_ppo_v1")
    p.add_argument("--out", default="runs/resume_check")
    p.add_argument("--seeds", type=int, default=3, help="uninterrupted training seeds (0, 1, ...)")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="e.g. iterations=40")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    iterations = int(next((o.split("=", 1)[1] for o in args.overrides if o.startswith("iterations=")), 244))
    half = iterations // 2
    train = ["train", "--backend", "rllib", "--config", args.config, *args.overrides, f"checkpoint_every={half}"]
    runs = []
    for s in range(args.seeds):
        d = out / f"seed{s}"
        if not (d / "train_info.json").is_file():
            subprocess.run(cli(*train, f"seed={s}", "--run-dir", str(d)), check=True, stdout=subprocess.DEVNULL)
        runs.append(d)
    cut = out / "seed0-resumed"
    if not (cut / "train_info.json").is_file():
        proc = subprocess.Popen(cli(*train, "seed=0", "--run-dir", str(cut)), stdout=subprocess.DEVNULL)
        while not (cut / "checkpoints" / f"iter_{half}").is_dir():
            if proc.poll() is not None:
                raise SystemExit(f"the run ended before its checkpoint at iteration {half}")
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        proc.wait()
        print(f"stopped with Ctrl-C after iteration {half} (exit code {proc.returncode}); resuming", flush=True)
        subprocess.run(cli("train", "--resume", str(cut)), check=True, stdout=subprocess.DEVNULL)
    info = json.loads((cut / "train_info.json").read_text())
    ev = out / "eval"
    subprocess.run(
        cli("evaluate", *map(str, runs), str(cut), "--baselines", "zero", "--out", str(ev), "--force"),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    res = json.loads((ev / "results.json").read_text())
    names = res["policies"]
    sc = res["scenarios"][0]
    print(
        f"\n{args.config} {' '.join(args.overrides)}: {args.seeds} uninterrupted seeds and seed 0 resumed "
        f"from iteration {info['resumed_from_iteration']} (scenario {sc!r}, {len(res['seeds'])} evaluation seeds)\n"
    )
    print("| metric | uninterrupted runs | range | 95 % interval of the mean | resumed seed 0 | inside the range |")
    print("|---|---|---|---|---|---|")
    for m in METRICS:
        vals = [res["summary"][n][sc][m][0] for n in names[: args.seeds]]
        resumed = res["summary"][names[args.seeds]][sc][m][0]
        s = seed_summary(vals, vals)
        inside = min(vals) <= resumed <= max(vals)
        print(
            f"| {m} | {', '.join(f'{v:.4g}' for v in vals)} | [{min(vals):.4g}, {max(vals):.4g}] | "
            f"[{s['ci'][0]:.4g}, {s['ci'][1]:.4g}] | {resumed:.4g} | {'yes' if inside else 'no'} |"
        )
    print(
        "\nmean over uninterrupted seeds: "
        + ", ".join(f"{m} {np.mean([res['summary'][n][sc][m][0] for n in names[: args.seeds]]):.4g}" for m in METRICS)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
