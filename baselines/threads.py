"""``torch.set_num_threads`` that survives numba's threading layer (training and evaluation)."""

from __future__ import annotations

from .errors import require


def set_threads(n: int) -> None:
    """``torch.set_num_threads(n)`` that survives the environment's first step.

    numba's OpenMP threading layer, launched lazily on the first env step, resets the OpenMP
    thread count that torch reads, so torch silently went back to all cores (measured 2x-5x
    slower on 2 shared cores). Launching numba's pool first makes the torch setting stick.
    """
    import numba

    torch = require("torch", "train", "setting torch's thread count")
    numba.get_num_threads()  # launches numba's threading layer now
    torch.set_num_threads(int(n))
