"""BLAS threads for small matrices.

The controllers' design works on many small matrices (12 + n square, n thrusters: the
zero-order-hold exponential of every command step, the Riccati recursion). OpenBLAS spreads
even those over its threads, and beside other busy processes its threads wait for each other:
a BlueROV2 tracker (2400 exponentials of 20 x 20) took 10.6 s so at load 4 on the 2-core
machine, 1.1 s on one thread (benchmarks/bench_per_second.py). :func:`single_threaded` runs
a block on one BLAS thread (threadpoolctl), leaving the caller's setting as it was after it.
"""

from __future__ import annotations

from contextlib import AbstractContextManager


def single_threaded() -> AbstractContextManager:
    """A context in which numpy's and scipy's BLAS use one thread."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")
