"""The torch thread count a loaded controller acts with (no torch here: the default and its check
are read by modules that load torch only on demand)."""

from __future__ import annotations

INFERENCE_THREADS: int = 1
"""Torch threads a loaded controller acts with (:func:`training.checkpoint.inference_threads`).
A call acts for one swarm's robots (tens of rows): one thread does it in about 1.5 ms, while
torch's default of one thread per core took 97-132 ms per call on this 2-core machine beside one
other busy process (its threads spin waiting for a core), at no gain when idle."""


def check_threads(threads: int | None) -> int | None:
    """``threads`` if it is an int >= 1 or None, else a ValueError naming it."""
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, int) or threads < 1
    ):
        raise ValueError(f"threads must be an int >= 1 or None, got {threads!r}")
    return threads
