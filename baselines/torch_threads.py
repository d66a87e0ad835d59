"""Torch intra-op thread count for the duration of a fit (torch imported only when used)."""

from __future__ import annotations

import contextlib

__all__ = ["torch_threads"]


@contextlib.contextmanager
def torch_threads(n: int):
    """Run torch with ``n`` intra-op threads (small networks are fastest on one), then restore."""
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
