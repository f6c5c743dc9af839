"""``python -m mas_quant_env.bench``: the benchmarks (options: :func:`mas_quant_env.bench.cli.main`)."""

import sys

from .cli import main

sys.exit(main())
