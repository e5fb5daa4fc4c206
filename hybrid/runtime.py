"""The process-wide compute settings, set once by each entry point from the config.

`torch.set_num_threads` is process-global: a library function that called it (the DL trainer, the PPO
trainer, the rollouts) silently overrode the `num_threads` key for everything that ran after it. The entry
points (`hybrid.train`, `hybrid.predict`, `hybrid.data.prepare`, `python -m benchmarks`) call
`configure_threads` once instead, and nothing below them touches the thread count.
"""

from __future__ import annotations

import torch

from hybrid.core.validation import check_range


def configure_threads(num_threads: int) -> int:
    """Use `num_threads` intra-op threads for every torch op of this process (DL and RL); returns it.

    Inter-op threads stay at torch's default: the project runs no concurrent graph branches.
    """
    check_range("num_threads", num_threads, 1, 256)
    torch.set_num_threads(num_threads)
    return num_threads
