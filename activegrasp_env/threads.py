"""Pinning torch's intra-op threads for a block of code: the one home of it (simulator-free, public API).

The IK runs many tiny batched ops (one thread is fastest and leaves the other core to the simulator);
the Gaussian map pins its own count for speed and bitwise reproducibility.
"""
from __future__ import annotations

import contextlib
from typing import Iterator

import torch


@contextlib.contextmanager
def torch_threads(num_threads: int, deterministic: bool | None = None) -> Iterator[None]:
    """Run the block with ``num_threads`` torch threads (and, if given, the deterministic-algorithms flag).

    Both settings are restored on exit, even when the block raises.
    """
    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(int(num_threads))
    if deterministic is not None:
        torch.use_deterministic_algorithms(bool(deterministic))
    try:
        yield
    finally:
        torch.set_num_threads(prev_threads)
        if deterministic is not None:
            torch.use_deterministic_algorithms(prev_det)
