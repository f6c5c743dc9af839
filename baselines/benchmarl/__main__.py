"""``python -m mas_quant_baselines.benchmarl --config benchmarl_mappo_v1 --tasks ... --seeds ... --out-dir DIR``."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
